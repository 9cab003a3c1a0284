"""Footprint band-limiting of fractal sums: how much of each octave a sample's footprint
keeps.

Convention: d (noise units, > 0) is the footprint, f = lacunarity**o the lattice frequency
of octave o and x = log2(f d). Octave o is weighted by ``fade_of(x)``, the RMS that a box
filter of side d leaves of a Perlin octave (measured: bench/filtering.py ``measure_curve``,
random plane orientations), in the closed form 1 / sqrt(1 + (f d / FADE_A)**2), taken to 1
below x = X_FULL and to 0 at x = X_TOP (smoothsteps one unit wide). A faded octave's
remainder goes to its mean (gradient_noise). Lattice frequencies up to f = 2**X_TOP / d are
computed: one octave more than the old smoothstep rule (1 at f d <= 1, 0 at f d >= 2), and
still never more than the point-sampled sum.

In the kernels the weight is tabulated in octave units, t = na - o with
na = (X_TOP - log2 d) / log2 lacunarity (``prepare``): t = X_TOP - x for lacunarity 2; for
other lacunarities the same table spans WIDTH octaves instead of WIDTH units of x (the loop
does not pass the lacunarity to ``fade_weights``). ``prepare`` returns the block's lowest na
minus (WIDTH - 1), so the fractal loop's shortcut ``low >= o + 1`` (weight 1 for the whole
block) holds exactly where t >= WIDTH. One rule for the fractal kernels (``gradient_noise``)
and marble's filter (``pattern``). ``_FM`` is the fastmath flag set every noise kernel
compiles with (never nnan/ninf: inputs may be NaN).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels import fastmath

_FM = {"nsz", "arcp", "contract", "afn"}  # never nnan/ninf

FADE_A = 0.837  # f d at which the box keeps 1/sqrt(2) of an octave's RMS (fit at x = 0)
X_FULL, X_TOP = -3.0, 2.0
WIDTH = X_TOP - X_FULL  # octaves (lacunarity 2) over which the weight goes from 1 to 0
_STEP = 0.0625  # table spacing in t; linear interpolation, within 1e-3 of fade_of


def _smooth01(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def fade_of(x):
    """The weight of an octave at x = log2(f d) (NumPy, float64): the reference the kernel
    table interpolates."""
    x = np.asarray(x, np.float64)
    rms = 1.0 / np.sqrt(1.0 + (np.exp2(np.minimum(x, 60.0)) / FADE_A) ** 2)
    w = 1.0 - (1.0 - rms) * _smooth01(x - X_FULL)
    return w * _smooth01(X_TOP - x)


_TABLE = fade_of(X_TOP - np.arange(int(WIDTH / _STEP) + 1) * _STEP)  # _TABLE[k]: t = k _STEP
_TABLE[0], _TABLE[-1] = 0.0, 1.0
_TABLE.flags.writeable = False
_KMAX = len(_TABLE) - 2


@njit(forceinline=True, nogil=True, fastmath=_FM)
def aa_weight(t, F):
    """Band-limit weight of an octave t octaves below the top of the fade (t = na - o):
    0 for t <= 0, 1 for t >= WIDTH, the tabulated ``fade_of(X_TOP - t)`` between."""
    u = min(max(np.float64(t), 0.0), WIDTH) * (1.0 / _STEP)
    k = min(int(u), _KMAX)
    a = _TABLE[k]
    return F(a + (u - k) * (_TABLE[k + 1] - a))

@njit(forceinline=True, nogil=True, fastmath=_FM)
def octave_count(d, inv_log_lac):
    """How many whole octaves a footprint d > 0 keeps at full weight under the old
    smoothstep rule, fractional and unclamped: (1 - log2 d) / log2 lacunarity (the octave
    with f d = 1). The caller clamps and handles d <= 0 (no limit)."""
    return (1.0 - fastmath.log2(min(max(d, 1e-300), 1e300))) * inv_log_lac

@njit(forceinline=True, nogil=True, fastmath=_FM)
def fade_top(d, inv_log_lac):
    """na of footprint d > 0: (X_TOP - log2 d) / log2 lacunarity, the octave index where
    the weight reaches 0; octave o has weight aa_weight(na - o)."""
    return octave_count(d, inv_log_lac) + (X_TOP - 1.0) * inv_log_lac

@njit(forceinline=True, nogil=True, fastmath=_FM)
def prepare(fw, b0, m, inv_log_lac, na, F):
    """na[j] = the top of sample j's fade (``fade_top``; 99 = no limit), from fw (N,) or
    (1,); returns (the block's lowest na - (WIDTH - 1), its highest na): octaves from
    ceil(highest) on are 0 for every sample, those below lowest + 1 are 1."""
    if fw.shape[0] == 1:
        d = np.float64(fw[0])
        c = min(max(fade_top(d, inv_log_lac) if d > 0 else 99.0, -1.0), 99.0)
        for j in range(m):
            na[j] = F(c)
        return c - (WIDTH - 1.0), c
    fwb = fw[b0:b0 + m]  # indexed from 0: no wrap-around selects, so the loop vectorises
    for j in range(m):
        d = np.float64(fwb[j])
        c = fade_top(d, inv_log_lac)
        na[j] = F(min(max(c if d > 0 else 99.0, -1.0), 99.0))
    low, top = F(99.0), F(-1.0)
    for j in range(m):
        low = min(low, na[j])
        top = max(top, na[j])
    return np.float64(low) - (WIDTH - 1.0), np.float64(top)

@njit(forceinline=True, nogil=True, fastmath=_FM)
def fade_weights(m, o, ncomp, low, na, aa, F):
    """aa[j] = the footprint weight of octave o (0 from ncomp on: not computed)."""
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
