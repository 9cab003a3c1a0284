"""Footprint band-limiting of fractal sums: how many octaves a sample's footprint allows and
how each octave fades out near that count.

A footprint d (noise units, > 0) allows ``(1 - log2 d) / log2 lacunarity`` octaves
(fractional, ``octave_count``); octave o is weighted by ``aa_weight(count - o)``. One rule for
the fractal kernels (``gradient_noise``) and marble's filter (``pattern``). ``_FM`` is the
fastmath flag set every noise kernel compiles with (never nnan/ninf: inputs may be NaN).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels import fastmath

_FM = {"nsz", "arcp", "contract", "afn"}  # never nnan/ninf


@njit(forceinline=True, nogil=True, fastmath=_FM)
def aa_weight(t, F):
    """Band-limit fade of an octave: smoothstep of its distance below the Nyquist count."""
    t = min(max(t, F(0.0)), F(1.0))
    return t * t * (F(3.0) - F(2.0) * t)

@njit(forceinline=True, nogil=True, fastmath=_FM)
def octave_count(d, inv_log_lac):
    """How many octaves a footprint d > 0 allows, fractional and unclamped:
    (1 - log2 d) / log2 lacunarity (texgraph.noise, ``footprint``). The one rule for the
    fractal kernels and marble's filter; the caller clamps and handles d <= 0 (no limit)."""
    return (1.0 - fastmath.log2(min(max(d, 1e-300), 1e300))) * inv_log_lac

@njit(forceinline=True, nogil=True, fastmath=_FM)
def prepare(fw, b0, m, inv_log_lac, na, F):
    """na[j] = how many octaves the footprint allows (fractional; 99 = no limit), from fw
    (N,) or (1,); returns the block's (lowest, highest) count."""
    if fw.shape[0] == 1:
        d = np.float64(fw[0])
        c = min(max(octave_count(d, inv_log_lac) if d > 0 else 99.0, -1.0), 99.0)
        for j in range(m):
            na[j] = F(c)
        return c, c
    fwb = fw[b0:b0 + m]  # indexed from 0: no wrap-around selects, so the loop vectorises
    for j in range(m):
        d = np.float64(fwb[j])
        c = octave_count(d, inv_log_lac)
        na[j] = F(min(max(c if d > 0 else 99.0, -1.0), 99.0))
    low, top = F(99.0), F(-1.0)
    for j in range(m):
        low = min(low, na[j])
        top = max(top, na[j])
    return np.float64(low), np.float64(top)

@njit(forceinline=True, nogil=True, fastmath=_FM)
def fade_weights(m, o, ncomp, low, na, aa, F):
    """aa[j] = the footprint fade of octave o (0 from ncomp on: not computed)."""
    if o >= ncomp:
        for j in range(m):
            aa[j] = F(0.0)
    elif low >= o + 1.0:
        for j in range(m):
            aa[j] = F(1.0)
    else:
        fo = F(o)
        for j in range(m):
            aa[j] = aa_weight(na[j] - fo, F)
