"""Footprint band-limiting of fractal sums: how much of each octave a sample keeps, and where
it is evaluated. Two rules, both for the fractal kernels (``gradient_noise``):

Isotropic fade (``prepare``, ``fade_weights``, ``combine``): texgraph.noise's ``footprint``
---------------------------------------------------------------------------------------------
Convention: d (noise units, > 0) is the footprint, f = lacunarity**o the lattice frequency
of octave o and x = log2(f d). Octave o is weighted by ``fade_of(x)``, the RMS that a box
filter of side d leaves of a Perlin octave (measured: bench/filtering.py ``measure_curve``,
random plane orientations), in the closed form 1 / sqrt(1 + (f d / FADE_A)**2), taken to 1
below x = X_FULL and to 0 at x = X_TOP (smoothsteps one unit wide). A faded octave's
remainder goes to its mean. Lattice frequencies up to f = 2**X_TOP / d are computed.
In the kernels the weight is tabulated in octave units, t = na - o with
na = (X_TOP - log2 d) / log2 lacunarity (``prepare``): t = X_TOP - x for lacunarity 2; for
other lacunarities the same table spans WIDTH octaves instead of WIDTH units of x. ``prepare``
returns the block's lowest na minus (WIDTH - 1), so the fractal loop's shortcut
``low >= o + 1`` (weight 1 for the whole block) holds exactly where t >= WIDTH.

Taps (``footprint_axes``, ``allocate``, ``tap_weight``): the nodes' ``antialias: auto``
---------------------------------------------------------------------------------------
The pixel is the parallelogram c + s L + t S (s, t in [-1/2, 1/2]) of its two screen-axis
steps mapped into noise space, L the longer; a = |L|, b = |S| in noise units, so octave o
sees f a x f b lattice cells. Octave o is evaluated at K taps, the centroids of a split of
the parallelogram into K equal cells (``TAPS``): 1 (the centre), 2 (+-L/4), or 4 (+-L/8,
+-3L/8 along L; the 2 x 2 grid +-L/4 +-S/4 when b / a > ISO). Its taps' mean is weighted by
H(f a / na) H(f b / nb) T(f a), na x nb the split, H(x) = 1 / (1 + W_C x**2) the regression
of a box mean on its centre sample (fit to bench/filtering.py ``measure_taps``; per mode,
since |n| and the ridges carry more detail than n), T a smoothstep in (f a)**2 from 1 at
f a = 2**0.5 to 0 at 2**TAP_TOP; the remainder goes to the octave's mean, and octaves that
no sample of a block keeps are not computed. The octaves so skipped are spent on taps: a
block computes at most ceil(octaves) noise evaluations per sample, as point sampling does.
``allocate`` hands them out greedily by the modelled squared error each buys, amplitude**2
(E(s) - E(s') / K') per extra evaluation, E(s) = s**p / (1 + (s / s0)**(p + q)) the error
of one weighted tap on a box of RMS side s (``E_MODEL``, fit to the same measurement).
Slots: ridged (whose feedback is not linear) and marble (whose sine is not) keep 4 sums per
sample, one per cell of the finest split, fed by the tap whose cell contains it (slot i of
ns chains: chain (i ns) // 4, kernels/fractal_taps.py).

``_FM`` is the fastmath flag set every noise kernel compiles with (never nnan/ninf: inputs may
be NaN).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels import fastmath
from texgraph.kernels.lowlevel import INLINE

_FM = {"nsz", "arcp", "contract", "afn"}  # never nnan/ninf
FBM, TURBULENCE, RIDGED = 0, 1, 2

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


@njit(**INLINE, fastmath=_FM)
def aa_weight(t, F):
    """Band-limit weight of an octave t octaves below the top of the fade (t = na - o):
    0 for t <= 0, 1 for t >= WIDTH, the tabulated ``fade_of(X_TOP - t)`` between."""
    u = min(max(np.float64(t), 0.0), WIDTH) * (1.0 / _STEP)
    k = min(int(u), _KMAX)
    a = _TABLE[k]
    return F(a + (u - k) * (_TABLE[k + 1] - a))

@njit(**INLINE, fastmath=_FM)
def octave_count(d, inv_log_lac):
    """How many whole octaves a footprint d > 0 keeps at full weight under the old
    smoothstep rule, fractional and unclamped: (1 - log2 d) / log2 lacunarity (the octave
    with f d = 1). The caller clamps and handles d <= 0 (no limit)."""
    return (1.0 - fastmath.log2(min(max(d, 1e-300), 1e300))) * inv_log_lac

@njit(**INLINE, fastmath=_FM)
def fade_top(d, inv_log_lac):
    """na of footprint d > 0: (X_TOP - log2 d) / log2 lacunarity, the octave index where
    the weight reaches 0; octave o has weight aa_weight(na - o)."""
    return octave_count(d, inv_log_lac) + (X_TOP - 1.0) * inv_log_lac

@njit(**INLINE, fastmath=_FM)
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

@njit(**INLINE, fastmath=_FM)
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


@njit(**INLINE, fastmath=_FM)
def accumulate(mode, m, o, n, amp, aa, acc, prev, offset, feedback, mean_abs, mean_r, F):
    """Add octave o (noise n, fades aa) to acc; a faded octave contributes its mean instead.
    Ridged keeps its feedback signal in prev."""
    if mode == FBM:
        for j in range(m):
            acc[j] += amp * aa[j] * n[j]
    elif mode == TURBULENCE:
        for j in range(m):
            acc[j] += amp * (aa[j] * abs(n[j]) + (F(1.0) - aa[j]) * mean_abs)
    else:
        for j in range(m):
            wgt = F(1.0) if o == 0 else min(max(prev[j] * feedback, F(0.0)), F(1.0))
            s = offset - abs(n[j])
            s = wgt * (aa[j] * s * s + (F(1.0) - aa[j]) * mean_r)
            acc[j] += amp * s
            prev[j] = s


@njit(**INLINE, fastmath=_FM)
def combine(mode, m, o, ncomp, low, n, amp, na, aa, acc, prev, offset, feedback, mean_abs,
            mean_r, F):
    """Octave o of the isotropic rule into acc."""
    if mode == FBM and low >= o + 1.0:  # the common case: no footprint fade at all
        for j in range(m):
            acc[j] += amp * n[j]
    elif mode == TURBULENCE and o >= ncomp:  # faded out for the whole block: its mean
        c = amp * mean_abs
        for j in range(m):
            acc[j] += c
    elif mode != FBM or o < ncomp:
        fade_weights(m, o, ncomp, low, na, aa, F)
        accumulate(mode, m, o, n, amp, aa, acc, prev, offset, feedback, mean_abs, mean_r, F)


# --- taps ----------------------------------------------------------------------------------

TAP_TOP = 1.5  # log2(f a) at which an octave's weight reaches 0
_X_TOP, _X_FADE = 2.0**TAP_TOP, 2.0**(TAP_TOP - 1.0)
ISO = 2.0**-1.5  # b / a above which 4 taps form a 2 x 2 grid instead of a line along L
W_C = (0.321, 0.600, 0.636)  # H's constant: fbm, turbulence, ridged (filtering.py --taps)
E_MODEL = ((5.15, 0.660, 0.80), (3.15, 0.637, 1.40), (2.90, 0.637, 1.50))  # (p, s0, q)
SINGLE, PAIR, LINE, GRID = 0, 1, 2, 3  # tap patterns: 1, 2 along L, 4 along L, 2 x 2
_BIG = 1e30  # squared footprint steps (and fw) beyond this (or NaN): no footprint
W_ONE = 2.0**-10  # tap weights within this of 1 are 1 (``tap_weight``)


def err_model(s, mode):
    """E_MODEL's squared error of one weighted tap on a box of RMS side s (lattice cells),
    in units of the octave's variance (NumPy)."""
    p, s0, q = E_MODEL[mode]
    s = np.asarray(s, np.float64)
    return s**p / (1.0 + (s / s0) ** (p + q))


_E_LO, _E_STEP = -16.0, 0.125  # the kernels' table of err_model over log2 s
_ETAB = np.stack([err_model(np.exp2(_E_LO + np.arange(257) * _E_STEP), k) for k in range(3)])
_ETAB.flags.writeable = False


@njit(**INLINE)
def tap_pattern(pattern):
    """(taps, cells along L, cells along S) of a pattern."""
    if pattern == SINGLE:
        return 1, 1, 1
    if pattern == PAIR:
        return 2, 2, 1
    return (4, 4, 1) if pattern == LINE else (4, 2, 2)


@njit(**INLINE)
def tap_offset(pattern, t):
    """(s, t) of tap t of a pattern: the centre of its cell, in units of (L, S)."""
    if pattern == SINGLE:
        return 0.0, 0.0
    if pattern == PAIR:
        return 0.5 * t - 0.25, 0.0
    if pattern == LINE:
        return 0.25 * t - 0.375, 0.0
    return 0.5 * (t // 2) - 0.25, 0.5 * (t % 2) - 0.25


@njit(**INLINE, fastmath=_FM, error_model="numpy")
def _step(mx, duv, dpdu, dpdv, i):
    """The screen-axis step duv[i] through the tangents and mx into noise space (float32)."""
    a, b = duv[2 * i], duv[2 * i + 1]
    vx = a * dpdu[3 * i] + b * dpdv[3 * i]
    vy = a * dpdu[3 * i + 1] + b * dpdv[3 * i + 1]
    vz = a * dpdu[3 * i + 2] + b * dpdv[3 * i + 2]
    return (mx[0] * vx + mx[1] * vy + mx[2] * vz, mx[3] * vx + mx[4] * vy + mx[5] * vz,
            mx[6] * vx + mx[7] * vy + mx[8] * vz)


@njit(**INLINE, fastmath=_FM, error_model="numpy")
def footprint_axes(i, mx, fields):
    """(Lx, Ly, Lz, Sx, Sy, Sz, a**2, b**2) of sample i, float32: its screen-axis steps
    (flattened (N, 2) float32 uv differentials through the flattened (N, 3) float32
    tangents) mapped by mx (9,) float32 (a row-major 3 x 3) into noise space, the longer
    first, and their squared lengths. fields: ``block_fields``. Without tangents (both steps
    0) the isotropic footprint dp_width[i] * scale (noise units; formed in float64, capped at
    1e30 as texgraph.nodes.noise_nodes.scaled_footprint) stands in along noise x and y; a
    non-finite or huge step, or then a footprint <= 0 or NaN, means none (a = b = 0).
    Branch-free (selects, no square root), so a loop over samples vectorises -- when the
    arrays are sliced to the block and i is the loop index (``block_fields``): the strided
    loads then become shuffles, where an offset index makes them gathers (3x slower here)."""
    dw, duv_dx, duv_dy, dpdu, dpdv, scale = fields
    x0, x1, x2 = _step(mx, duv_dx, dpdu, dpdv, i)
    y0, y1, y2 = _step(mx, duv_dy, dpdu, dpdv, i)
    lx, ly = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2
    sw = ly > lx
    l0, l1, l2 = (y0 if sw else x0), (y1 if sw else x1), (y2 if sw else x2)
    s0, s1, s2 = (x0 if sw else y0), (x1 if sw else y1), (x2 if sw else y2)
    a2, b2 = max(lx, ly), min(lx, ly)
    ok = (lx <= np.float32(_BIG)) & (ly <= np.float32(_BIG))  # False for NaN and inf, each
    x = np.float64(dw[i]) * scale
    d = np.float32(x if x < 1e30 else 1e30 if x >= 1e30 else 0.0)  # NaN -> 0: none
    iso = ok and a2 == 0 and d > 0 and d <= np.float32(_BIG)
    keep = ok and not iso
    z = np.float32(0.0)
    return ((d if iso else l0 if keep else z), (l1 if keep else z), (l2 if keep else z),
            (s0 if keep else z), (d if iso else s1 if keep else z), (s2 if keep else z),
            (d * d if iso else a2 if keep else z), (d * d if iso else b2 if keep else z))


@njit(**INLINE)
def block_fields(geo, b0, m, uniform):
    """The fields of geo = (dp_width, duv_dx, duv_dy, dpdu, dpdv, scale) (flattened float32
    context fields; scale: the footprint's, float64) for samples [b0, b0 + m), indexed from
    0; uniform: all of one sample (index 0)."""
    dw, duv_dx, duv_dy, dpdu, dpdv, scale = geo
    if uniform:
        return dw[:1], duv_dx[:2], duv_dy[:2], dpdu[:3], dpdv[:3], scale
    return (dw[b0:b0 + m], duv_dx[2 * b0:2 * (b0 + m)], duv_dy[2 * b0:2 * (b0 + m)],
            dpdu[3 * b0:3 * (b0 + m)], dpdv[3 * b0:3 * (b0 + m)], scale)


@njit(**INLINE, fastmath=_FM, error_model="numpy")
def tap_weight(xa2, u2, v2, F):
    """The weight of an octave on a footprint of (f a)**2 = xa2 lattice cells squared whose
    taps' cells measure u2 = W_C (f a / na)**2 by v2 = W_C (f b / nb)**2: H H T, with T's
    smoothstep taken over xa2 (from 1 at _X_FADE**2 to 0 at _X_TOP**2); 1 where u2 + v2 <
    W_ONE (where it would be above 1 - W_ONE: so blocks whose samples are all there skip
    the weights), and so without a footprint."""
    t = min(max((F(_X_TOP**2) - xa2) * F(1.0 / (_X_TOP**2 - _X_FADE**2)), F(0.0)), F(1.0))
    w = t * t * (F(3.0) - F(2.0) * t) / ((F(1.0) + u2) * (F(1.0) + v2))
    return F(1.0) if u2 + v2 < F(W_ONE) else w


@njit(**INLINE, fastmath=_FM)
def octave_kind(o, ncomp, c, amax2, f):
    """How a block weights octave o (lattice frequency f): 0 all 1 (W_C (f a)**2 (1 + b**2 /
    a**2) < W_ONE for every sample, see ``tap_weight``; amax2: the block's largest a**2,
    c: W_C), 1 per sample, 2 all 0 (from ncomp on: not computed)."""
    return 2 if o >= ncomp else 0 if 2.0 * c * amax2 * f * f < W_ONE else 1


@njit(**INLINE, fastmath=_FM)
def signal(mode, m, off, n):
    """What the mode sums of a noise value, in place: n, |n| or (offset - |n|)**2."""
    if mode == TURBULENCE:
        for j in range(m):
            n[j] = abs(n[j])
    elif mode == RIDGED:
        for j in range(m):
            n[j] = (off - abs(n[j])) * (off - abs(n[j]))


@njit(**INLINE, fastmath=_FM)
def add_octave(acc, prev, x, wt, m, kind, mean, amp, fed, fb, ridged, F):
    """acc += amp g for one chain, g = x weighted by wt towards mean (kind, ``octave_kind``:
    0 x, 1 by wt, 2 mean); ridged: g times the feedback clamp(prev fb, 0, 1) when ``fed``,
    and prev = g. The loop-invariant choices stay outside the loops, so each loop
    vectorises."""
    if kind == 0 and not ridged:
        for j in range(m):
            acc[j] += amp * x[j]
        return
    if kind != 1:
        for j in range(m):
            wt[j] = F(1.0) if kind == 0 else F(0.0)
    if ridged:
        for j in range(m):
            g = wt[j] * x[j] + (F(1.0) - wt[j]) * mean
            g *= min(max(prev[j] * fb, F(0.0)), F(1.0)) if fed else F(1.0)
            prev[j] = g
            acc[j] += amp * g
    else:
        for j in range(m):
            acc[j] += amp * (wt[j] * x[j] + (F(1.0) - wt[j]) * mean)


@njit(**INLINE, fastmath=_FM, error_model="numpy")
def _err(mode, ls):
    """err_model at log2 s = ls, interpolated from _ETAB (0 below its range)."""
    u = min(max((ls - _E_LO) * (1.0 / _E_STEP), 0.0), 255.0)
    k = int(u)
    a = _ETAB[mode, k]
    return a + (u - k) * (_ETAB[mode, k + 1] - a)


# INLINE without the wrappers would do, but tests/tap_rule.py calls it from Python
@njit(forceinline=True, nogil=True, fastmath=_FM, error_model="numpy")
def allocate(kk, gains, ncomp, spare, la, lb, log_lac, gain, octaves, mode):
    """Taps per octave into kk[:ncomp] (1, 2 or 4) for a block whose typical footprint is
    2**la x 2**lb (noise units, la >= lb), spending at most ``spare`` extra evaluations;
    gains: scratch (2 MAX_OCTAVES,). Returns the block's finest pattern."""
    grid = lb - la > math.log2(ISO)
    r2 = fastmath.exp2_coarse(2.0 * (lb - la))  # (b / a)**2
    # log2 of the RMS sides of one tap's cell, relative to log2 f a
    c1 = 0.5 * fastmath.log2(0.5 * (1.0 + r2))
    c2 = 0.5 * fastmath.log2(0.5 * (0.25 + r2))
    c4 = 0.5 * fastmath.log2(0.125 * (1.0 + r2) if grid else 0.5 * (0.0625 + r2))
    for o in range(ncomp):
        kk[o] = 1
        x = la + o * log_lac
        amp = gain**o * min(1.0, octaves - o)
        e2 = 0.5 * _err(mode, x + c2)
        gains[2 * o] = amp * amp * (_err(mode, x + c1) - e2)
        gains[2 * o + 1] = 0.5 * amp * amp * (e2 - 0.25 * _err(mode, x + c4))
    while spare >= 1:
        best, at, cost = 0.0, -1, 0
        for o in range(ncomp):
            if kk[o] == 1 and gains[2 * o] > best:
                best, at, cost = gains[2 * o], o, 1
            elif kk[o] == 2 and spare >= 2 and gains[2 * o + 1] > best:
                best, at, cost = gains[2 * o + 1], o, 2
        if at < 0:
            break
        kk[at] += cost
        spare -= cost
    finest = 1
    for o in range(ncomp):
        finest = max(finest, kk[o])
    return SINGLE if finest == 1 else PAIR if finest == 2 else GRID if grid else LINE
