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
from texgraph.kernels.lowlevel import lut, stack_array
from texgraph.kernels.octave_fade import aa_weight, fade_top

MAX_ROWS = 64
_TINY = 1e-12
_BIG = 1e15  # coordinates and widths are clamped here (NaN -> 0) so results stay finite


@njit(forceinline=True, nogil=True)
def _c(v):
    v = v if v == v else 0.0
    return min(max(v, -_BIG), _BIG)


@njit(forceinline=True, nogil=True)
def _tri(t):
    """Antiderivative of the square wave s(t) = (-1)**floor(t): period 2, 0 at even integers,
    1 at odd ones, linear in between."""
    t = t - 2.0 * np.floor(t * 0.5)
    return t if t < 1.0 else 2.0 - t


@njit(forceinline=True, nogil=True)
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


@njit(forceinline=True, nogil=True)
def _pulse_int(t, a):
    """Antiderivative of the pulse train that is 1 where frac(t) is in [a/2, 1 - a/2]."""
    k = np.floor(t)
    return k * (1.0 - a) + min(max(t - k - 0.5 * a, 0.0), 1.0 - a)


@njit(forceinline=True, nogil=True)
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


@njit(forceinline=True, nogil=True)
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


@njit(forceinline=True, nogil=True, error_model="numpy")
def _axis(m, lin, i, t0, t1, duv):
    """The screen-axis step v = du t0[i] + dv t1[i], (du, dv) = duv[i] (object space;
    clamped, NaN -> 0): returns (lin . v, |M v|^2), its length across the veins and its
    squared pattern-space length. t0, t1, duv are flattened (N * 3,) and (N * 2,): ``lut``
    reads them with affine 32-bit offsets, which LLVM vectorises (2-D indexing there has
    runtime strides)."""
    a, b = np.float64(lut(duv, 2 * i)), np.float64(lut(duv, 2 * i + 1))
    vx = _c(a * lut(t0, 3 * i) + b * lut(t1, 3 * i))
    vy = _c(a * lut(t0, 3 * i + 1) + b * lut(t1, 3 * i + 1))
    vz = _c(a * lut(t0, 3 * i + 2) + b * lut(t1, 3 * i + 2))
    mx = m[0, 0] * vx + m[0, 1] * vy + m[0, 2] * vz
    my = m[1, 0] * vx + m[1, 1] * vy + m[1, 2] * vz
    mz = m[2, 0] * vx + m[2, 1] * vy + m[2, 2] * vz
    return lin[0] * vx + lin[1] * vy + lin[2] * vz, mx * mx + my * my + mz * mz


@njit(forceinline=True, nogil=True, error_model="numpy")
def _vein_inputs(i, m, lin, fw, duv_dx, duv_dy, dpdu, dpdv):
    """(d, ax, ay, len2) of sample i for ``_vein_k``; branch-free."""
    a, la = _axis(m, lin, i, dpdu, dpdv, duv_dx)
    b, lb = _axis(m, lin, i, dpdu, dpdv, duv_dy)
    d = np.float64(lut(fw, i))
    d = min(d, 1e30) if d > 0.0 else 0.0  # NaN -> 0: no footprint
    t = la + lb > 0.0  # no tangents: the isotropic footprint stands in for both axes
    return d, (a if t else d), (b if t else 0.0), (la + lb if t else d * d)


@njit(cache=True, nogil=True, error_model="numpy")
def marble(lo, hi, p, lin, turb, freq, amp, filt, fw, duv_dx, duv_dy, dpdu, dpdv, uniform, m,
           inv_log_lac, octaves, g2, r2, var_abs, grad2, out):
    """Marble 0.5 + 0.5 sin(phase) K with phase = freq (lin[:3] . p + lin[3]) + amp turb
    (lin = d^T M, d . offset: the pattern-space coordinate across the veins).

    K = 1 point-samples (``filt`` False). Otherwise K is the box filter of the sine over the
    pixel, whose pattern-space edges are qx, qy = M dp/dx, M dp/dy (from the uv
    differentials and tangents): the phase is taken as linear across the pixel, so the base
    term gives sinc(freq (d . qx) / 2) sinc(freq (d . qy) / 2) -- anisotropic, unlike the
    isotropic footprint, so veins across a receding plane's long axis stay sharp. The
    turbulence inside the pixel differs from the value sampled at its centre by a random
    phase, taken as Gaussian: its variance is amp^2 Var|n| sum_o a_o^2 (1 - 2 w_o R_o +
    w_o^2), where a_o = gain^o min(1, octaves - o) is octave o's amplitude, w_o the weight
    the turbulence gave it (``octave_fade.aa_weight`` of the footprint fw: 1 kept, 0 replaced
    by its mean) and R_o = 1 / (1 + (f_o s / TURB_R_B)^2) the regression of |noise| over the
    pixel on its centre value (f_o = lac^o, s = sqrt((|qx|^2 + |qy|^2) / 2) the pixel's RMS
    side; measured, bench/filtering.py). A Gaussian phase spread s2 averages the sine to
    sin(phase) exp(-s2 / 2). Without tangents (qx = qy = 0) the footprint fw stands in for
    both axes. fw (N,) float32: the footprint in pattern units (0 = none); duv_dx, duv_dy
    (N * 2,) and dpdu, dpdv (N * 3,) float32, flattened; with ``uniform`` they hold one
    sample's values for all (a bake). r2 and grad2 are not read (the slope of the kept
    octaves is in R_o)."""
    lac2 = fm.exp2_coarse(2.0 / max(inv_log_lac, 1e-9))
    ph, res = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64)
    ax, ay = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64)
    l2, dd = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64)
    kk = stack_array(BLOCK, np.float64)
    args = (freq, amp, inv_log_lac, octaves, var_abs, g2, lac2)
    per_sample = filt and not uniform
    k0 = 1.0
    if filt and uniform:  # one footprint for all samples (a bake): one filter factor
        # int64, not literal, sample index and count: the per-sample path's specialisation
        dd[0], ax[0], ay[0], l2[0] = _vein_inputs(np.int64(0), m, lin, fw, duv_dx, duv_dy,
                                                  dpdu, dpdv)
        _vein_k(np.int64(1), dd, ax, ay, l2, kk, args)
        k0 = kk[0]
    if not per_sample:
        for j in range(BLOCK):
            kk[j] = k0
    for b0 in range(lo, hi, BLOCK):
        nb = min(BLOCK, hi - b0)
        # gather the strided (N, k) inputs into contiguous stack arrays, then run the
        # transcendental part as straight loops over them, which LLVM vectorises
        for j in range(nb):
            i = b0 + j
            x, y, z = _c(p[i, 0]), _c(p[i, 1]), _c(p[i, 2])
            ph[j] = freq * (lin[0] * x + lin[1] * y + lin[2] * z + lin[3]) + amp * turb[i]
        if per_sample:
            for j in range(nb):
                dd[j], ax[j], ay[j], l2[j] = _vein_inputs(b0 + j, m, lin, fw, duv_dx, duv_dy,
                                                          dpdu, dpdv)
            _vein_k(nb, dd, ax, ay, l2, kk, args)
        big = 0
        for j in range(nb):
            res[j] = fm.sin(ph[j]) * kk[j]
            big += not abs(ph[j]) <= fm.SIN_LIMIT
        # beyond the fast sine's range: libm. Only in blocks that need it: a loop this small
        # gets if-converted, which would call np.sin (scalar libm) for every sample
        if big:
            for j in range(nb):
                if not abs(ph[j]) <= fm.SIN_LIMIT:
                    res[j] = np.sin(ph[j]) * kk[j]
        for j in range(nb):
            out[b0 + j] = np.float32(min(max(0.5 + 0.5 * res[j], 0.0), 1.0))


# R_o's scale (``marble``): |noise| of lattice frequency f box-filtered over a square of side
# s keeps a regression of 1 / (1 + (f s / TURB_R_B)^2) on its centre value (fit at f s = 1,
# measured 0.33; within 0.05 of the measured curve for f s in [1/8, 4], bench/filtering.py).
TURB_R_B = 0.704


@njit(forceinline=True, nogil=True, error_model="numpy")
def _vein_k(nb, dd, ax, ay, l2, kk, args):
    """kk[j] = the filter factor K of sample j < nb (see ``marble``) from its footprint
    dd[j] (finite, >= 0), the screen axes' lengths across the veins ax[j], ay[j] and their
    squared pattern-space lengths summed, l2[j]. Octaves outside, samples inside, so the
    sample loops vectorise; dd, ax, ay, l2 are overwritten."""
    freq, amp, inv_log_lac, octaves, var_abs, g2, lac2 = args
    for j in range(nb):
        kk[j] = fm.sinc2(0.5 * abs(freq * ax[j]), 0.5 * abs(freq * ay[j]))
        d = dd[j]
        ax[j] = fade_top(d, inv_log_lac) if d > 0.0 else 99.0  # na: the turbulence's fade
        ay[j] = l2[j] * (0.5 / (TURB_R_B * TURB_R_B))  # (f_o s / TURB_R_B)^2 at o = 0
        dd[j] = 0.0
    a2 = 1.0
    for o in range(int(np.ceil(octaves))):
        fr = min(1.0, octaves - o)
        c = a2 * fr * fr
        for j in range(nb):
            w = aa_weight(ax[j] - o, np.float64)
            r = 1.0 / (1.0 + min(ay[j], 1e300))
            dd[j] += c * (1.0 - 2.0 * w * r + w * w)
            ay[j] *= lac2
        a2 *= g2
    for j in range(nb):
        s2 = amp * amp * var_abs * dd[j]
        kk[j] *= fm.exp2_coarse(-0.5 / fm._LN2 * min(s2, 1e4))
