"""Gradient-noise kernels: Ken Perlin's improved noise (3-D), a 4-D extension of it, and the
fractal sums built on them (fBm, turbulence, ridged multifractal).

Tables: ``noise_tables`` (Ken Perlin's permutation for seed 0, the gradient codes). Block
loads and stores: ``noise_blocks``.

Hashing and gradients
---------------------
3-D: ``h = p[p[p[X] + Y] + Z]`` (sums mod 256) and Perlin's 12 edge gradients selected by
``h & 15``, exactly as the reference. The last lookup reads the gradient *code* of h instead
of h: the gradient packed as three 2-bit two's-complement fields (gx, gy, gz in {-1, 0, 1},
bits 7-6, 5-4, 3-2), so a corner is a dot product (shift, convert, multiply-add) instead of a
chain of selects. 4-D: ``h4 = q[(p[h] + T[W]) & 255]``; the gradient is Perlin's ``h4 & 15``
in xyz plus +-1 in w (bit 4 of ``h4``; field bits 1-0): 24 of the 32 edges of the 4-cube
(those with a w part). Because ``T[0] = 0`` gives ``h4 = h``, the slice w = 0 of the 4-D
noise *is* the 3-D noise, so an animation with speed 0 equals the static pattern and ramping
the speed up is smooth.

Precision
---------
Coordinates are float64. Per axis and octave the lattice cell is ``floor`` in float64, wrapped
to 0..255 (or modulo ``period``) as an integer, and the fraction ``x - floor(x)`` is taken in
float64 and then rounded to ``F`` (float32 for the fast path, float64 for the exact path);
everything after that runs in ``F``. Inputs beyond +-1e280 or NaN are clamped / zeroed first,
lattice indices beyond +-2**62 (where no fraction is left) are clamped, so outputs are finite.

Layout
------
Kernels work on blocks of ``BLOCK`` samples held in stack arrays (``stack_array``), one octave
at a time over the whole block: the lattice split per axis (float64, into byte cell indices
and F fractions), then every hash lookup of the block as byte-table passes (``hash3``,
``hash4``: ``lowlevel.blut``, 64 lookups per call, ``vpermi2b`` where the CPU has AVX-512
VBMI), then the gradients, fades and lerps as one loop LLVM vectorises over the block. Why
bytes: every value the hash handles is a byte, and a byte permute does 64 lookups in a few
instructions where a dword gather does 16 one by one (the gathers were 2/3 of the kernel's
time). Helpers are LLVM-inlined (``lowlevel.INLINE``); the intrinsics live in ``lowlevel``.
``octave_noise``, the one large body each fractal kernel calls, is inlined at numba's level
instead (``inline="always"``): an LLVM-inlined helper is also optimised and compiled to
machine code on its own, once per signature. Small helpers stay LLVM-inlined: inlined at
numba's level, each of their call sites is typed again, and converting all of them made the
cold compilation twice as slow. One kernel serves 3-D and 4-D (``fractal``, and
``fractal_taps.fractal_taps``), with ``four`` a run-time flag. Together, cold compilation
of every kernel measured 59.3 -> 32.8 s and 72.7 -> 45.8 s in two interleaved rounds
(bench/compile.py ``--trees``), at the same speed and bits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import INLINE, LANES, blut, gfield8, readonly, stack_array
from texgraph.kernels.noise_blocks import BLOCK, load_points, pad_points, store_block
from texgraph.kernels.noise_tables import (  # noqa: F401  (re-exported: kn.tables ...)
    KEN_PERM,
    T_CODE3,
    T_CODE4,
    T_PERM,
    T_SLICE,
    tables,
)
from texgraph.kernels.octave_fade import (  # noqa: F401  (the modes: kn.FBM ...)
    _FM,
    FBM,
    RIDGED,
    TURBULENCE,
    add_octave,
    combine,
    prepare,
    signal,
)

MAX_OCTAVES = 16
# E|n| and E[n^2] over uniformly random points (measured, 2**22 samples for each of seeds
# 0..3, spread +-1%): what a band-limited octave fades to in turbulence and ridged sums.
ABS_MEAN3, SQ_MEAN3 = 0.2186, 0.0719
ABS_MEAN4, SQ_MEAN4 = 0.2373, 0.0856
_ILIM = 2.0**62  # lattice indices are clamped here before the integer conversion

# Octave i samples noise(p * lacunarity**i + i * _STEP): the fractional shifts keep the lattice
# zeros of different octaves apart (octave 0 is unshifted; w is never shifted, see above).
_STEP = np.array([0.6180339887498949, 0.4142135623730950, 0.7320508075688772])
OCTAVE_SHIFT = tuple(float(v) for v in _STEP)  # public: the documented per-octave shift


@njit(**INLINE, fastmath=_FM)
def split(v, m, f, o, per, i0, i1, fr, F):
    """Lattice split of v * f + o: cell index (wrapped to 0..255, or mod ``per`` when per > 0)
    into i0, the next cell into i1, the fraction (as F) into fr."""
    if per <= 0:
        for j in range(m):
            x = v[j] * f + o
            c = np.floor(x)
            fr[j] = F(x - c)
            k = np.int64(min(max(c, -_ILIM), _ILIM)) & 255
            i0[j] = k
            i1[j] = (k + 1) & 255
    else:
        pf = float(per)
        ip = 1.0 / pf
        for j in range(m):
            x = v[j] * f + o
            c = np.floor(x)
            fr[j] = F(x - c)
            r = min(max(c - pf * np.floor(c * ip), 0.0), pf - 1.0)
            k = np.int64(r)
            k1 = k + 1
            k1 = 0 if k1 >= per else k1
            i0[j] = k & 255
            i1[j] = k1 & 255


@njit(**INLINE, fastmath=_FM)
def fade(t, F):
    return t * t * t * (t * (t * F(6.0) - F(15.0)) + F(10.0))


@njit(**INLINE, fastmath=_FM)
def dot3(c, x, y, z, F):
    return gfield8(c, 0, F) * x + gfield8(c, 1, F) * y + gfield8(c, 2, F) * z


@njit(**INLINE, fastmath=_FM)
def dot4(c, x, y, z, w, F):
    return dot3(c, x, y, z, F) + gfield8(c, 3, F) * w


@njit(**INLINE)
def hash3(tab, m, x0, x1, y0, y1, z0, z1, last, s, h):
    """The 8 corner lookups of a block, ``table[last][P[P[P[X] + Y] + Z]]`` (last = T_PERM:
    the hash itself, T_CODE3: its gradient code) into the byte arrays h[0..7] (corner c at
    x bit c & 1, y bit c & 2, z bit c & 4); s: six scratch byte arrays."""
    a0, a1, b00, b10, b01, b11 = s
    for k in range(0, m, LANES):
        blut(tab, T_PERM, x0, 0, a0, k)
        blut(tab, T_PERM, x1, 0, a1, k)
        blut(tab, T_PERM, a0, y0, b00, k)
        blut(tab, T_PERM, a1, y0, b10, k)
        blut(tab, T_PERM, a0, y1, b01, k)
        blut(tab, T_PERM, a1, y1, b11, k)
        blut(tab, last, b00, z0, h[0], k)
        blut(tab, last, b10, z0, h[1], k)
        blut(tab, last, b01, z0, h[2], k)
        blut(tab, last, b11, z0, h[3], k)
        blut(tab, last, b00, z1, h[4], k)
        blut(tab, last, b10, z1, h[5], k)
        blut(tab, last, b01, z1, h[6], k)
        blut(tab, last, b11, z1, h[7], k)


@njit(**INLINE)
def hash4(tab, m, w0, w1, h, t0, t1, q0, q1):
    """The 4-D gradient codes of a block from its 3-D hashes h (overwritten with p[h]):
    q0[c] = q[(p[h_c] + T[W]) & 255] for the w-slice W = w0, q1[c] for w1."""
    for k in range(0, m, LANES):
        blut(tab, T_SLICE, w0, 0, t0, k)
        blut(tab, T_SLICE, w1, 0, t1, k)
        for c in range(8):
            blut(tab, T_PERM, h[c], 0, h[c], k)
            blut(tab, T_CODE4, h[c], t0, q0[c], k)
            blut(tab, T_CODE4, h[c], t1, q1[c], k)


@njit(**INLINE, fastmath=_FM)
def lerp8(u, v, w, n0, n1, n2, n3, n4, n5, n6, n7):
    a = n0 + u * (n1 - n0)
    b = n2 + u * (n3 - n2)
    c = n4 + u * (n5 - n4)
    d = n6 + u * (n7 - n6)
    e = a + v * (b - a)
    g = c + v * (d - c)
    return e + w * (g - e)


@njit(**INLINE, fastmath=_FM)
def noise3(h, j, fx, fy, fz, F):
    """Noise at sample j of a block from its corner codes h (``hash3`` with T_CODE3)."""
    gx, gy, gz = fx - F(1.0), fy - F(1.0), fz - F(1.0)
    return lerp8(fade(fx, F), fade(fy, F), fade(fz, F),
                 dot3(h[0][j], fx, fy, fz, F), dot3(h[1][j], gx, fy, fz, F),
                 dot3(h[2][j], fx, gy, fz, F), dot3(h[3][j], gx, gy, fz, F),
                 dot3(h[4][j], fx, fy, gz, F), dot3(h[5][j], gx, fy, gz, F),
                 dot3(h[6][j], fx, gy, gz, F), dot3(h[7][j], gx, gy, gz, F))


@njit(**INLINE, fastmath=_FM)
def _slice4(q, j, fx, fy, fz, gx, gy, gz, u, v, w, fq, F):
    """The xyz cube of one w-slice from its corner codes q (``hash4``)."""
    return lerp8(u, v, w,
                 dot4(q[0][j], fx, fy, fz, fq, F), dot4(q[1][j], gx, fy, fz, fq, F),
                 dot4(q[2][j], fx, gy, fz, fq, F), dot4(q[3][j], gx, gy, fz, fq, F),
                 dot4(q[4][j], fx, fy, gz, fq, F), dot4(q[5][j], gx, fy, gz, fq, F),
                 dot4(q[6][j], fx, gy, gz, fq, F), dot4(q[7][j], gx, gy, gz, fq, F))


@njit(**INLINE, fastmath=_FM)
def noise4(q0, q1, j, fx, fy, fz, fq, F):
    gx, gy, gz, gq = fx - F(1.0), fy - F(1.0), fz - F(1.0), fq - F(1.0)
    u, v, w = fade(fx, F), fade(fy, F), fade(fz, F)
    s0 = _slice4(q0, j, fx, fy, fz, gx, gy, gz, u, v, w, fq, F)
    s1 = _slice4(q1, j, fx, fy, fz, gx, gy, gz, u, v, w, gq, F)
    return s0 + fade(fq, F) * (s1 - s0)


@njit(inline="always")  # numba-level: the stack arrays must live in the caller's frame
def _scratch(F):
    """One octave's per-block work arrays: lattice cells, hash passes, fractions."""
    u8 = np.uint8
    cells = (stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
             stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
             stack_array(BLOCK, u8), stack_array(BLOCK, u8))
    s = (stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
         stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8))
    h = (stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
         stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
         stack_array(BLOCK, u8), stack_array(BLOCK, u8))
    q0 = (stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
          stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
          stack_array(BLOCK, u8), stack_array(BLOCK, u8))
    q1 = (stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
          stack_array(BLOCK, u8), stack_array(BLOCK, u8), stack_array(BLOCK, u8),
          stack_array(BLOCK, u8), stack_array(BLOCK, u8))
    fr = (stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F),
          stack_array(BLOCK, F))
    return cells, s, h, (stack_array(BLOCK, u8), stack_array(BLOCK, u8)), q0, q1, fr


@njit(inline="always", fastmath=_FM)  # one body per kernel: see the module doc (Layout)
def octave_noise(bx, by, bz, bw, m, f, o, per, tab, sc, F, n, four):
    """n[:m] = the noise of octave o (lattice frequency f, period per) at the block's points
    (bw read only when ``four``); sc: ``_scratch``."""
    (ix0, ix1, iy0, iy1, iz0, iz1, iw0, iw1), s, h, (t0, t1), q0, q1, (fx, fy, fz, fq) = sc
    split(bx, m, f, o * _STEP[0], per, ix0, ix1, fx, F)
    split(by, m, f, o * _STEP[1], per, iy0, iy1, fy, F)
    split(bz, m, f, o * _STEP[2], per, iz0, iz1, fz, F)
    if four:
        split(bw, m, f, 0.0, per, iw0, iw1, fq, F)
        hash3(tab, m, ix0, ix1, iy0, iy1, iz0, iz1, np.int64(T_PERM), s, h)  # not literal:
        hash4(tab, m, iw0, iw1, h, t0, t1, q0, q1)
        for j in range(m):
            n[j] = noise4(q0, q1, j, fx[j], fy[j], fz[j], fq[j], F)
    else:
        hash3(tab, m, ix0, ix1, iy0, iy1, iz0, iz1, np.int64(T_CODE3), s, h)  # one signature
        for j in range(m):
            n[j] = noise3(h, j, fx[j], fy[j], fz[j], F)


@njit(**INLINE)
def _means(offset, four):
    """(E|n|, E(offset - |n|)**2): what a faded octave contributes to turbulence, ridged."""
    a_mean, s_mean = (ABS_MEAN4, SQ_MEAN4) if four else (ABS_MEAN3, SQ_MEAN3)
    return a_mean, offset * offset - 2.0 * offset * a_mean + s_mean


@njit(**INLINE)
def mode_mean(mode, offset, four, F):
    """What a faded octave contributes to the mode's sum, as F: 0 (fbm), E|n| (turbulence),
    E(offset - |n|)**2 (ridged)."""
    a_mean, r_mean = _means(offset, four)
    return F(0.0) if mode == FBM else F(a_mean) if mode == TURBULENCE else F(r_mean)


@njit(cache=True, nogil=True, fastmath=_FM)
def fractal(lo, hi, p, w, xf, fw, tab, octaves, lac, gain, offset, feedback, mode, period, F,
            out, four, kinds, weights):
    """Fractal sum of 3-D (``four`` False; w is not read) or 4-D noise over rows [lo, hi) of
    p (N, >= 3) float64 into out (N,) F. ``fractal3`` / ``fractal4`` call it.

    Octave i (0 <= i < ceil(octaves)) is noise(xf(p) * lac**i + i * _STEP) with amplitude
    gain**i, times min(1, octaves - i) (fractional octaves), times its footprint fade.
    ``fw`` (N,) or (1,) float32: footprint in noise units (0 = none; octave_fade's isotropic
    rule). ``period`` > 0 tiles octave i with period round(period * lac**i). mode: FBM,
    TURBULENCE or RIDGED. One kernel for both: ``four`` is a run-time flag tested once per
    block and octave, outside the loops over samples, and a kernel compiled once instead of
    per dimension saves seconds of cold compilation.

    kinds (MAX_OCTAVES,) int64 and weights (MAX_OCTAVES,) float32, or both (0,): per-octave
    weights instead of fw's fade (``fractal_taps.plan_uniform``: a bake's ``antialias: auto``),
    applied with fractal_taps' arithmetic (``octave_fade.signal``, ``add_octave``) over whole
    vectors (``pad_points``), so the values are fractal_taps', bit for bit.
    """
    bx, by, bz = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64), \
        stack_array(BLOCK, np.float64)
    bw = stack_array(BLOCK, np.float64)
    sc = _scratch(F)
    na, aa, n = stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F)
    acc, prev = stack_array(BLOCK, F), stack_array(BLOCK, F)
    octaves = min(max(octaves, 0.0), float(MAX_OCTAVES))
    nmax = int(np.ceil(octaves))
    inv_log_lac = 1.0 / max(math.log2(lac), 1e-9)
    ws = 1 if w.shape[0] > 1 else 0
    a_mean, r_mean = _means(offset, four)
    mean_abs, mean_r = F(a_mean), F(r_mean)
    off, fb = F(offset), F(feedback)
    planned = kinds.shape[0] > 0
    mean = mode_mean(mode, offset, four, F)
    nplan = 0  # the octaves the plan computes (those of kind 2 come last)
    for o in range(nmax if planned else 0):
        nplan += 1 if kinds[o] != 2 else 0
    for b0 in range(lo, hi, BLOCK):
        m = min(BLOCK, hi - b0)
        load_points(p, w, ws, xf, b0, m, bx, by, bz, bw, four)
        if planned:
            ncomp, mm = nplan, pad_points(m, bx, by, bz, bw)
        else:
            mm = m
            low, top = prepare(fw, b0, m, inv_log_lac, na, F)
            ncomp = min(nmax, int(np.ceil(top)))
        for j in range(mm):
            acc[j] = F(0.0)
            prev[j] = F(1.0)
            n[j] = F(0.0)  # read (times a zero fade) for octaves past the footprint limit
        f, amp = 1.0, 1.0
        for o in range(nmax):
            if o < ncomp:
                per = max(1, int(round(period * f))) if period > 0 else 0
                octave_noise(bx, by, bz, bw, mm, f, o, per, tab, sc, F, n, four)
            if not planned:
                combine(mode, m, o, ncomp, low, n, F(amp * min(1.0, octaves - o)), na, aa,
                        acc, prev, off, fb, mean_abs, mean_r, F)
            elif mode != FBM or kinds[o] != 2:
                if o < ncomp:
                    signal(mode, mm, off, n)
                if kinds[o] == 1:
                    for j in range(mm):
                        aa[j] = F(weights[o])
                add_octave(acc, prev, n, aa, mm, kinds[o], mean,
                           F(amp * min(1.0, octaves - o)), o > 0, fb, mode == RIDGED, F)
            f *= lac
            amp *= gain
        store_block(out, b0, m, acc)


_UNPLANNED = (readonly(np.zeros(0, np.int64)), readonly(np.zeros(0, np.float32)))


def fractal3(lo, hi, p, xf, fw, tab, octaves, lac, gain, offset, feedback, mode, period, F, out,
             kinds=_UNPLANNED[0], weights=_UNPLANNED[1]):
    """``fractal`` in 3-D (a kernel for ``parallel.run``)."""
    fractal(lo, hi, p, xf[0], xf, fw, tab, octaves, lac, gain, offset, feedback, mode, period,
            F, out, False, kinds, weights)  # xf[0] stands in for the unread w


def fractal4(lo, hi, p, w, xf, fw, tab, octaves, lac, gain, offset, feedback, mode, period, F,
             out, kinds=_UNPLANNED[0], weights=_UNPLANNED[1]):
    """``fractal`` in 4-D: w (N,) or (1,) float64 is the fourth coordinate (time * speed),
    scaled by each octave's frequency but never shifted. w = 0 reproduces fractal3 where no
    octave is faded (no footprint, or fbm, whose faded octaves add 0): turbulence and ridged
    fade octaves to the 4-D means ABS_MEAN4 / SQ_MEAN4 instead of the 3-D ones."""
    fractal(lo, hi, p, w, xf, fw, tab, octaves, lac, gain, offset, feedback, mode, period, F,
            out, True, kinds, weights)
