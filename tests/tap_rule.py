"""A float64 NumPy statement of the fractal nodes' ``antialias: auto`` rule
(kernels/octave_fade.py, section Taps; kernels/fractal_taps.py), written from the docstrings,
for tests to check the kernels against: per block of BLOCK samples, the octaves some sample
keeps, each at the taps ``octave_fade.allocate`` gives it (allocate itself is checked on its
own against ``err_model``), their mean weighted per sample by H H T towards the octave's
mean. Noise from texgraph.noise.perlin3 in double precision. fbm and turbulence (ridged's
and marble's chains are checked against supersampled references instead), and marble in
the blocks without taps."""

from __future__ import annotations

import math

import numpy as np

from texgraph import noise
from texgraph.kernels import fractal_taps as kt
from texgraph.kernels import gradient_noise as kn
from texgraph.kernels import octave_fade as of

F32 = np.float32
STEP = np.array(kn.OCTAVE_SHIFT)
NO_SLOTS = (np.zeros(0, F32), np.zeros(0, F32), np.zeros(0, np.uint8))
TAPS = {of.SINGLE: [(0.0, 0.0)], of.PAIR: [(-0.25, 0.0), (0.25, 0.0)],
        of.LINE: [(-0.375, 0.0), (-0.125, 0.0), (0.125, 0.0), (0.375, 0.0)],
        of.GRID: [(-0.25, -0.25), (-0.25, 0.25), (0.25, -0.25), (0.25, 0.25)]}
SPLIT = {of.SINGLE: (1, 1), of.PAIR: (2, 1), of.LINE: (4, 1), of.GRID: (2, 2)}


def axes64(mx, duv_dx, duv_dy, dpdu, dpdv, dw, scale):
    """float64 (L, S, a2, b2) per sample, as octave_fade.footprint_axes states them."""
    def step(duv):
        v = duv[:, :1] * dpdu + duv[:, 1:] * dpdv
        return v @ mx.T
    x, y = step(duv_dx), step(duv_dy)
    lx, ly = (x * x).sum(1), (y * y).sum(1)
    sw = (ly > lx)[:, None]
    L, S = np.where(sw, y, x), np.where(sw, x, y)
    a2, b2 = np.maximum(lx, ly), np.minimum(lx, ly)
    ok = a2 <= 1e30
    d = np.where(np.isnan(dw * scale), 0.0, np.minimum(dw * scale, 1e30))
    iso = ok & (a2 == 0) & (d > 0)
    keep = (ok & ~iso)[:, None]
    L = np.where(iso[:, None], np.c_[d, 0 * d, 0 * d], np.where(keep, L, 0.0))
    S = np.where(iso[:, None], np.c_[0 * d, d, 0 * d], np.where(keep, S, 0.0))
    a2 = np.where(iso, d * d, np.where(keep[:, 0], a2, 0.0))
    b2 = np.where(iso, d * d, np.where(keep[:, 0], b2, 0.0))
    return L, S, a2, b2


def reference(q, L, S, a2, b2, mode, octaves, lac=2.0, gain=0.5, details=False):
    """float64 fractal sum of the noise-space points q (N, 3) under the tap rule; with
    ``details`` also (spread, pattern) per sample: sum_o amplitude_o**2 (1 - weight_o**2)
    and its block's finest tap pattern."""
    n = q.shape[0]
    nmax = math.ceil(octaves)
    c = of.W_C[mode]
    mean = {kn.FBM: 0.0, kn.TURBULENCE: kn.ABS_MEAN3}[mode]
    log_lac = math.log2(lac)
    out, spread, pats = np.zeros(n), np.zeros(n), np.zeros(n, np.int64)
    for b0 in range(0, n, kn.BLOCK):
        sl = slice(b0, min(n, b0 + kn.BLOCK))
        qa, La, Sa, A2, B2 = q[sl], L[sl], S[sl], a2[sl], b2[sl]
        ncomp = 99
        if A2.min() > 0:
            top = (of.TAP_TOP - 0.5 * math.log2(A2.min())) / log_lac
            ncomp = math.ceil(min(max(top, -1.0), 99.0))
        ncomp = min(ncomp, nmax)
        sub = slice(0, None, 16)
        cnt = (A2[sub] > 0).sum()
        sa, sb = A2[sub].sum(), c * B2[sub].sum()
        if cnt == 0:
            cnt, sa, sb = (A2 > 0).sum(), A2.sum(), c * B2.sum()
        kk = np.ones(kn.MAX_OCTAVES, np.int64)
        pattern = of.SINGLE
        if cnt > 0 and ncomp > 0 and nmax - ncomp > kt.RESERVE:
            lam = 0.5 * math.log2(sa / cnt)
            lbm = 0.5 * math.log2(max(sb / c, sa * 1e-12) / cnt)
            pattern = of.allocate(kk, np.zeros(32), ncomp, nmax - ncomp - kt.RESERVE, lam, lbm,
                                  log_lac, gain, octaves, mode)
        acc, sp = np.zeros(len(A2)), np.zeros(len(A2))
        pats[sl] = pattern
        f, amp = 1.0, 1.0
        for o in range(nmax):
            ampo = amp * min(1.0, octaves - o)
            if o >= ncomp:
                acc += ampo * mean
                sp += ampo * ampo
            else:
                pat = pattern if kk[o] == 4 else of.PAIR if kk[o] == 2 else of.SINGLE
                na, nb = SPLIT[pat]
                sig = 0.0
                for u, v in TAPS[pat]:
                    t = (qa + u * La + v * Sa) * f + o * STEP
                    nz = noise.perlin3(t, precision="double")
                    sig = sig + (np.abs(nz) if mode == kn.TURBULENCE else nz)
                sig = sig / len(TAPS[pat])
                xa2, u2, v2 = A2 * f * f, c * A2 * f * f / na**2, c * B2 * f * f / nb**2
                tt = np.clip((2.0**(2 * of.TAP_TOP) - xa2)
                             / (2.0**(2 * of.TAP_TOP) - 2.0**(2 * of.TAP_TOP - 2)), 0, 1)
                w = np.where(u2 + v2 < of.W_ONE, 1.0, tt * tt * (3 - 2 * tt) / (1 + u2) / (1 + v2))
                if 2.0 * c * A2.max() * f * f < of.W_ONE:
                    w = np.ones_like(w)
                acc += ampo * (w * sig + (1 - w) * mean)
                sp += ampo * ampo * (1 - w * w)
            f *= lac
            amp *= gain
        out[sl], spread[sl] = acc, sp
    return (out, spread, pats) if details else out


def marble(q, L, S, a2, b2, octaves, freq=5.0, amp=4.0, direction=(1.0, 0.0, 0.0)):
    """kernels/pattern.py ``marble`` (lacunarity 2, gain 0.5, 3-D) for samples whose block
    has no taps: 0.5 + 0.5 sin(freq d . q + amp turbulence) K, K the box filter of the
    linear phase over the pixel (sinc(freq d . L / 2) sinc(freq d . S / 2)) times
    exp(-amp**2 Var|n| spread / 2). Returns (value, whether the sample's block had no
    taps)."""
    d = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    t, spread, pats = reference(q, L, S, a2, b2, kn.TURBULENCE, octaves, details=True)
    var_abs = kn.SQ_MEAN3 - kn.ABS_MEAN3 ** 2
    k = np.sinc(freq * (L @ d) / 2 / np.pi) * np.sinc(freq * (S @ d) / 2 / np.pi)
    k = k * np.exp(-0.5 * amp * amp * var_abs * spread)
    v = np.clip(0.5 + 0.5 * np.sin(freq * (q @ d) + amp * t) * k, 0.0, 1.0)
    return v, pats == of.SINGLE


