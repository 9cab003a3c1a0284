"""Regular patterns with box-filtered closed forms: checker, bricks, gradient; and marble's
filtered sine (see ``marble``).

Each kernel takes pattern-space points q (N, 3) float64 and per-sample box widths in the same
units -- (N, 3) float64 for checker/bricks (one width per axis; (1, 3): one box for all
samples), (N,) for gradient (along t).
A width of 0 point-samples the pattern exactly; a width w > 0 returns the mean of the pattern
over [q - w/2, q + w/2] (per axis), computed from the antiderivative of the pattern, so the
result is exact for the box however many cells it covers (bricks: up to MAX_ROWS rows, beyond
that the mean brick coverage). Differences of antiderivatives are taken relative to an integer
cell near the box, so large coordinates do not cancel catastrophically.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels import fastmath as fm
from texgraph.kernels.cells import M32, cell_hash
from texgraph.kernels.gradient_noise import BLOCK
from texgraph.kernels.lowlevel import INLINE, rows, stack_array
from texgraph.kernels.octave_fade import (
    PAIR,
    SINGLE,
    block_fields,
    footprint_axes,
    tap_offset,
    tap_pattern,
)

MAX_ROWS = 64
_TINY = 1e-12
_BIG = 1e15  # coordinates and widths are clamped here (NaN -> 0) so results stay finite


@njit(**INLINE)
def _c(v):
    v = v if v == v else 0.0
    return min(max(v, -_BIG), _BIG)


@njit(**INLINE)
def _tri(t):
    """Antiderivative of the square wave s(t) = (-1)**floor(t): period 2, 0 at even integers,
    1 at odd ones, linear in between."""
    t = t - 2.0 * np.floor(t * 0.5)
    return t if t < 1.0 else 2.0 - t


@njit(**INLINE)
def _square_mean(t, w):
    """Mean of s over [t - w/2, t + w/2] (s(t) itself when w is ~0)."""
    t = t - 2.0 * np.floor(t * 0.5)  # only t mod 2 matters; keeps the difference well-conditioned
    if w <= _TINY:
        return 1.0 if t < 1.0 else -1.0
    return (_tri(t + 0.5 * w) - _tri(t - 0.5 * w)) / w


@njit(cache=True, nogil=True)
def checker3(lo, hi, q, w, out):
    """1 on cells whose floor(x) + floor(y) + floor(z) is even, 0 on the others (box mean
    0.5 + 0.5 * prod of the per-axis square-wave means)."""
    ws = 1 if w.shape[0] > 1 else 0
    for i in range(lo, hi):
        k = i * ws
        s = (_square_mean(_c(q[i, 0]), abs(_c(w[k, 0])))
             * _square_mean(_c(q[i, 1]), abs(_c(w[k, 1])))
             * _square_mean(_c(q[i, 2]), abs(_c(w[k, 2]))))
        out[i] = np.float32(min(max(0.5 + 0.5 * s, 0.0), 1.0))


@njit(**INLINE)
def _pulse_int(t, a):
    """Antiderivative of the pulse train that is 1 where frac(t) is in [a/2, 1 - a/2]."""
    k = np.floor(t)
    return k * (1.0 - a) + min(max(t - k - 0.5 * a, 0.0), 1.0 - a)


@njit(**INLINE)
def _pulse_mean(t0, t1, a):
    """Mean of the pulse train over [t0, t1] (its value at t0 when the interval is ~0)."""
    k = np.floor(t0)
    t0 -= k
    t1 -= k
    if t1 - t0 <= _TINY:
        return 1.0 if 0.5 * a <= t0 <= 1.0 - 0.5 * a else 0.0
    return (_pulse_int(t1, a) - _pulse_int(t0, a)) / (t1 - t0)


@njit(cache=True, nogil=True)
def bricks(lo, hi, q, w, bw, bh, mortar, shift, seed, mask, bid):
    """Running-bond bricks in the xy plane of q: bricks bw x bh separated by mortar lines of
    width ``mortar`` (all in pattern units); row r (= floor(y / bh)) is shifted by r * shift
    brick widths. mask: box mean of 1-in-brick / 0-in-mortar; bid: the id in [0, 1) of the
    brick under the box centre (point sampled; ``cells.cell_hash(row, column, 0, key)``)."""
    au = min(mortar / bw, 1.0)
    av = min(mortar / bh, 1.0)
    key = (seed * 0x9E3779B9) & M32
    ws = 1 if w.shape[0] > 1 else 0
    for i in range(lo, hi):
        u = _c(q[i, 0]) / bw
        v = _c(q[i, 1]) / bh
        wu = abs(_c(w[i * ws, 0])) / bw
        wv = abs(_c(w[i * ws, 1])) / bh
        r = np.floor(v)
        ri = np.int64(min(max(r, -2.0**62), 2.0**62))
        c = np.floor(u + r * shift)
        ci = np.int64(min(max(c, -2.0**62), 2.0**62))
        bid[i] = np.float32(cell_hash(ri, ci, np.int64(0), key) >> 8) * np.float32(1.0 / 16777216.0)
        if wv <= _TINY:
            val = _pulse_mean(v, v, av) * _pulse_mean(u - 0.5 * wu + r * shift,
                                                      u + 0.5 * wu + r * shift, au)
        else:
            v0 = v - 0.5 * wv
            v1 = v + 0.5 * wv
            r0 = np.floor(v0)
            nrows = np.floor(v1) - r0 + 1.0
            if nrows > MAX_ROWS:
                val = (1.0 - au) * (1.0 - av)
            else:
                acc = 0.0
                for k in range(int(nrows)):
                    rr = r0 + k
                    a = max(v0, rr) - rr  # row-local, so rows far from 0 keep precision
                    b = min(v1, rr + 1.0) - rr
                    if b > a:
                        cover = _pulse_int(b, av) - _pulse_int(a, av)
                        acc += cover * _pulse_mean(u - 0.5 * wu + rr * shift,
                                                   u + 0.5 * wu + rr * shift, au)
                val = acc / wv
        mask[i] = np.float32(min(max(val, 0.0), 1.0))


@njit(**INLINE)
def _saw_int(t):
    """Antiderivative of frac(t)."""
    k = np.floor(t)
    f = t - k
    return 0.5 * k + 0.5 * f * f


@njit(cache=True, nogil=True)
def gradient(lo, hi, q, w, kind, repeat, out):
    """kind 0 linear (t = x), 1 radial (t = |xy|), 2 spherical (t = |xyz|), 3 angular
    (t = atan2(y, x) / 2pi + 0.5, a seam at -x); repeat 0 clamp, 1 repeat (sawtooth, box
    filtered with width w * |grad t|), 2 mirror (triangle). out in [0, 1]."""
    for i in range(lo, hi):
        x, y, z = _c(q[i, 0]), _c(q[i, 1]), _c(q[i, 2])
        g = 1.0
        if kind == 0:
            t = x
        elif kind == 1:
            t = np.sqrt(x * x + y * y)
        elif kind == 2:
            t = np.sqrt(x * x + y * y + z * z)
        else:
            rr = np.sqrt(x * x + y * y)
            t = np.arctan2(y, x) / (2.0 * np.pi) + 0.5
            g = 1.0 / (2.0 * np.pi * max(rr, 1e-300))
        wt = min(abs(_c(w[i])) * g, 1e300)
        if kind == 3 or repeat == 1:
            if wt <= _TINY:
                v = t - np.floor(t)
            elif wt >= 1e6:
                v = 0.5
            else:
                k = np.floor(t)
                v = (_saw_int(t - k + 0.5 * wt) - _saw_int(t - k - 0.5 * wt)) / wt
        elif repeat == 2:
            m = t - 2.0 * np.floor(t * 0.5)
            v = 1.0 - abs(1.0 - m)
        else:
            v = t
        out[i] = np.float32(min(max(v, 0.0), 1.0))


@njit(**INLINE, error_model="numpy")
def _slot_pos(code, i):
    """(s, t) of slot i's cell centre under the tap pattern ``code`` (units of L, S)."""
    return tap_offset(code, i // 2 if code == PAIR else 0 if code == SINGLE else i)


@njit(**INLINE, error_model="numpy")
def _vein_filter(i, j, mx, d, freq, amp2v, fields, codes, spread):
    """(freq d . L, freq d . S, K) of sample i (row j of the block's ``fields``): the phase
    steps across the pixel's two axes (``octave_fade.footprint_axes``) and the filter
    factor of a slot's sine: the box filter of the linear phase over the slot's cell, times
    exp(-amp^2 Var|n| spread / 2)."""
    l0, l1, l2, s0, s1, s2, a, b = footprint_axes(j, mx, fields)
    dl = freq * (d[0] * l0 + d[1] * l1 + d[2] * l2)
    ds = freq * (d[0] * s0 + d[1] * s1 + d[2] * s2)
    _, na, nb = tap_pattern(codes[i])
    k = fm.sinc2(0.5 * abs(dl) / na, 0.5 * abs(ds) / nb)
    return dl, ds, k * fm.exp2_coarse(-0.5 / fm._LN2 * min(amp2v * spread[i], 1e4))


@njit(**INLINE, error_model="numpy")
def _slot_sines(b0, nb, nsl, ph, dl, ds, amp, slots, codes, res, libm):
    """res[j] = the sum over nsl of the 4 slots (evenly spread: 1, 2 or all 4) of sample
    b0 + j's vein sine; returns how many phases were beyond the fast sine's range (the sums
    are then to be taken again with ``libm``, which those phases then use). Slots outside,
    samples inside: the sample loop vectorises."""
    big = 0
    for j in range(nb):
        res[j] = 0.0
    for s in range(nsl):
        si = (s * 4) // nsl
        for j in range(nb):
            i = b0 + j
            u, v = _slot_pos(codes[i], si)
            q = ph[j] + u * dl[j] + v * ds[j] + amp * slots[4 * i + si]
            if libm:  # only the phases that need it: the others' bits stay the fast sine's
                res[j] += np.sin(q) if not abs(q) <= fm.SIN_LIMIT else fm.sin(q)
            else:
                res[j] += fm.sin(q)
                big += not abs(q) <= fm.SIN_LIMIT
    return big


@njit(cache=True, nogil=True, error_model="numpy")
def marble(lo, hi, p, lin, turb, freq, amp, filt, geo, uniform, mx, d, var_abs, slots, spread,
           codes, out):
    """Marble 0.5 + 0.5 sin(phase) with phase = freq (lin[:3] . p + lin[3]) + amp turb
    (p (N, 3) C-contiguous; lin = d^T M, d . offset: the pattern-space coordinate across the
    veins; d the unit direction, M = mx the transform).

    ``filt`` False point-samples (turb (N,): the turbulence at p). Otherwise turb is not
    read: the turbulence comes as the 4 slot sums of ``fractal_taps`` (slots (N * 4,), codes,
    spread), slot s's sum the turbulence over one cell of the pixel's split, centred at
    (u_s, v_s) in units of the pixel's noise-space axes L, S, and the value is the mean over
    the slots of sin(freq (lin . p + lin[3] + u_s d . L + v_s d . S) + amp slot_s) K: the
    sine box-filtered over each cell with the phase taken as linear across it (a sinc per
    axis of the cell: anisotropic), and the turbulence the taps leave out (octave o's share
    1 - w_o^2 of its variance, w_o its weight) a Gaussian phase spread of variance
    amp^2 Var|n| spread, which averages the sine by exp(-variance / 2). geo, uniform, mx:
    as ``fractal_taps.fractal3t``; var_abs: Var|n|."""
    ph, res = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64)
    dl, ds, kk = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64), \
        stack_array(BLOCK, np.float64)
    amp2v = amp * amp * var_abs
    for b0 in range(lo, hi, BLOCK):
        nb = min(BLOCK, hi - b0)
        # gather the strided (N, k) inputs into contiguous stack arrays, then run the
        # transcendental part as straight loops over them, which LLVM vectorises
        pb = rows(p, b0, b0 + nb)
        for j in range(nb):
            x, y, z = _c(pb[3 * j]), _c(pb[3 * j + 1]), _c(pb[3 * j + 2])
            ph[j] = freq * (lin[0] * x + lin[1] * y + lin[2] * z + lin[3])
        if filt:
            fields = block_fields(geo, b0, nb, uniform)
            c_lo, c_hi = codes[b0], codes[b0]
            for j in range(nb):
                c_lo, c_hi = min(c_lo, codes[b0 + j]), max(c_hi, codes[b0 + j])
            # one tap pattern for the block (fractal_taps writes one per block; over the same
            # chunks, its blocks are these): only its distinct slots
            nsl = 4 if c_lo != c_hi or c_lo > PAIR else 1 if c_lo == SINGLE else 2
            for j in range(nb):
                dl[j], ds[j], kk[j] = _vein_filter(b0 + j, 0 if uniform else j, mx, d, freq,
                                                   amp2v, fields, codes, spread)
            big = _slot_sines(b0, nb, nsl, ph, dl, ds, amp, slots, codes, res, False)
            if big:  # as below, libm only in blocks that need it
                _slot_sines(b0, nb, nsl, ph, dl, ds, amp, slots, codes, res, True)
            inv = 1.0 / nsl
            for j in range(nb):
                res[j] *= inv * kk[j]
        else:
            big = 0
            tb = turb[b0:b0 + nb]
            for j in range(nb):
                ph[j] += amp * tb[j]
                res[j] = fm.sin(ph[j])
                big += not abs(ph[j]) <= fm.SIN_LIMIT
            # beyond the fast sine's range: libm. Only in blocks that need it: a loop this
            # small gets if-converted, which would call np.sin (scalar libm) for every sample
            if big:
                for j in range(nb):
                    if not abs(ph[j]) <= fm.SIN_LIMIT:
                        res[j] = np.sin(ph[j])
        ob = out[b0:b0 + nb]
        for j in range(nb):
            ob[j] = np.float32(min(max(0.5 + 0.5 * res[j], 0.0), 1.0))
