"""Per-sample glue of the nodes as kernels: pattern-space points, footprint boxes and scales,
float math, levels, colour ramps, and the engine's finite check.

Each replaces a chain of NumPy whole-array statements (one temporary array per operation, in
float64) by one pass over the samples, split over the thread pool by ``parallel.run``: at a
512^2 preview with a 3N bump stack these chains cost 5-100 ms per node. Every kernel computes
in float64 what the NumPy statement computed in float64 and rounds once to float32, so the
results are those of the statements they replace (the docstrings of the calling functions in
texgraph/nodes state the edge cases; ``tests/test_pointwise.py`` holds each kernel to its
NumPy statement).

Each loops over its rows' slices from index 0 (``lowlevel`` module doc, Slices).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels import fastmath as fm
from texgraph.kernels.lowlevel import INLINE, rows
from texgraph.kernels.pattern import _BIG as QLIM
from texgraph.kernels.pattern import _c

BIG = 1e30  # the nodes' float bound (texgraph.nodes.utility.BIG)
MATH_CODES = ("add", "subtract", "multiply", "divide", "power", "minimum", "maximum", "abs",
              "negate", "sin", "cos", "floor", "fract", "modulo", "sqrt", "exp", "log", "step",
              "smoothstep")


@njit(**INLINE)
def _fin(r):
    """NaN -> 0, clamp to +-BIG (np.nan_to_num then np.clip)."""
    if r != r:
        return 0.0
    return min(max(r, -BIG), BIG)


@njit(**INLINE)
def _nanmax(a, b):
    """np.maximum: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True, nogil=True)
def pattern_points(lo, hi, p, xf, out):
    """out[j] = clip(M c(p[j]) + offset, +-QLIM), xf = [M | offset] (3, 4); c is the pattern
    kernels' own clamp (kernels/pattern ``_c``: NaN -> 0, +-QLIM) (rows [lo, hi))."""
    pf, of = rows(p, lo, hi), rows(out, lo, hi)
    for j in range(hi - lo):
        x, y, z = _c(pf[3 * j]), _c(pf[3 * j + 1]), _c(pf[3 * j + 2])
        for a in range(3):
            v = xf[a, 0] * x + xf[a, 1] * y + xf[a, 2] * z + xf[a, 3]
            of[3 * j + a] = min(max(v, -QLIM), QLIM)


@njit(cache=True, nogil=True)
def footprint_box(lo, hi, dx, dy, du, dv, m, out):
    """Per-axis box widths out[j] = min(max(|M dp/dx|, |M dp/dy|), 1e30) with dp/dx = dpdu
    du/dx + dpdv dv/dx (float32 inputs taken to float64; NaN propagates)."""
    fx, fy, fu, fv = rows(dx, lo, hi), rows(dy, lo, hi), rows(du, lo, hi), rows(dv, lo, hi)
    fo = rows(out, lo, hi)
    for j in range(hi - lo):
        x0, x1 = np.float64(fx[2 * j]), np.float64(fx[2 * j + 1])
        y0, y1 = np.float64(fy[2 * j]), np.float64(fy[2 * j + 1])
        u0, u1, u2 = fu[3 * j], fu[3 * j + 1], fu[3 * j + 2]
        v0, v1, v2 = fv[3 * j], fv[3 * j + 1], fv[3 * j + 2]
        ax0, ax1, ax2 = u0 * x0 + v0 * x1, u1 * x0 + v1 * x1, u2 * x0 + v2 * x1
        ay0, ay1, ay2 = u0 * y0 + v0 * y1, u1 * y0 + v1 * y1, u2 * y0 + v2 * y1
        for a in range(3):
            px = abs(m[a, 0] * ax0 + m[a, 1] * ax1 + m[a, 2] * ax2)
            py = abs(m[a, 0] * ay0 + m[a, 1] * ay1 + m[a, 2] * ay2)
            w = _nanmax(px, py)
            fo[3 * j + a] = w if (w != w or w <= 1e30) else 1e30


@njit(cache=True, nogil=True)
def scale_footprint(lo, hi, dw, s, out):
    """out = float32(min(float64(dw) * s, 1e30)), NaN kept (the fractal kernels read NaN as
    no footprint)."""
    d, o = dw[lo:hi], out[lo:hi]
    for j in range(hi - lo):
        v = np.float64(d[j]) * s
        o[j] = np.float32(v if (v != v or v <= 1e30) else 1e30)


COUNT_CHUNK = 1 << 16


@njit(cache=True, nogil=True)
def count_bad(lo, hi, a, limit, counts):
    """counts[c] = how many of chunk c of a (COUNT_CHUNK samples each; chunks [lo, hi)) are
    NaN, infinite or beyond +-limit."""
    for c in range(lo, hi):
        s = a[c * COUNT_CHUNK:min(a.shape[0], (c + 1) * COUNT_CHUNK)]
        k = 0
        for j in range(s.shape[0]):
            k += 0 if abs(s[j]) <= limit else 1  # False for NaN too
        counts[c] = k


@njit(cache=True, nogil=True)
def copy_flat(lo, hi, src, dst):
    """dst[lo:hi] = src[lo:hi] (float32): a copy split over threads, for the arrays handed
    to users, whose fresh pages cost more than the copy itself."""
    s, d = src[lo:hi], dst[lo:hi]
    for i in range(s.shape[0]):
        d[i] = s[i]


@njit(**INLINE)
def _math1(op, a, b):
    if op == 0:
        return a + b
    if op == 1:
        return a - b
    if op == 2:
        return a * b
    if op == 3:
        return a / b if b != 0 else 0.0
    if op == 4:
        base = abs(a)
        return 0.0 if (base == 0 and b < 0) else base ** b
    if op == 5:
        return b if (b < a or b != b) and a == a else a
    if op == 6:
        return b if (b > a or b != b) and a == a else a
    if op == 7:
        return abs(a)
    if op == 8:
        return -a
    if op == 9:
        return math.sin(a)
    if op == 10:
        return math.cos(a)
    if op == 11:
        return np.floor(a)
    if op == 12:
        return a - np.floor(a)
    if op == 13:
        return np.fmod(a, b) if b != 0 else 0.0
    if op == 14:
        return math.sqrt(max(a, 0.0)) if a == a else a
    if op == 15:
        return math.exp(min(a, 80.0)) if a == a else a
    if op == 16:
        return math.log(a) if a > 0 else 0.0
    if op == 17:
        return 1.0 if b >= a else 0.0
    if a > 0:
        x = b / a
        if x != x:
            return x
        x = min(max(x, 0.0), 1.0)
        return x * x * (3.0 - 2.0 * x)
    return 1.0 if b >= 0 else 0.0


@njit(cache=True, nogil=True)
def math_op(lo, hi, op, a, b, out):
    """out = float32(fin(a op b)) in float64, op an index into MATH_CODES (the semantics of
    texgraph.nodes.utility.math_op); the op is tested once per chunk, not per sample."""
    sa, sb, so = a[lo:hi], b[lo:hi], out[lo:hi]
    for k in range(len(MATH_CODES)):
        if k == op:
            for j in range(hi - lo):
                so[j] = np.float32(_fin(_math1(k, np.float64(sa[j]), np.float64(sb[j]))))


@njit(cache=True, nogil=True)
def remap(lo, hi, x, in_min, in_max, out_min, out_max, gamma, clamp, out):
    """Levels (texgraph.nodes.utility.remap) per sample, in float64."""
    span = in_max - in_min
    inv_g = 1.0 / gamma if gamma != 0 else 1.0
    sx, so = x[lo:hi], out[lo:hi]
    for j in range(hi - lo):
        v = np.float64(sx[j])
        if span != 0:
            t = (v - in_min) / span
        else:
            t = 1.0 if v >= in_min else 0.0
        if clamp:
            t = min(max(t, 0.0), 1.0) if t == t else t
        if gamma != 1.0:
            t = math.copysign(abs(t) ** inv_g, t) if t != 0 else 0.0
        so[j] = np.float32(_fin(out_min + t * (out_max - out_min)))


@njit(cache=True, nogil=True)
def color_ramp(lo, hi, t, pos, col, mode, luma, color, value):
    """Colour of t between sorted stops pos (S,) / col (S, 3) float64, S >= 2; mode 0 linear,
    1 constant, 2 smooth (texgraph.nodes.utility.color_ramp); value = color . luma."""
    s = pos.shape[0]
    st, sv, sc = t[lo:hi], value[lo:hi], rows(color, lo, hi)
    for j in range(hi - lo):
        x = np.float64(st[j])
        x = x if x == x else pos[0]
        k = 0
        while k < s and pos[k] <= x:  # searchsorted(pos, x, side="right")
            k += 1
        k = min(max(k, 1), s - 1)
        p0, p1 = pos[k - 1], pos[k]
        span = p1 - p0
        f = (x - p0) / span if span > 0 else 1.0
        f = min(max(f, 0.0), 1.0)
        if x <= pos[0]:
            f = 0.0
        if mode == 1:
            f = 1.0 if x >= p1 else 0.0
        elif mode == 2:
            f = f * f * (3.0 - 2.0 * f)
        c0 = np.float32(col[k - 1, 0] + f * (col[k, 0] - col[k - 1, 0]))
        c1 = np.float32(col[k - 1, 1] + f * (col[k, 1] - col[k - 1, 1]))
        c2 = np.float32(col[k - 1, 2] + f * (col[k, 2] - col[k - 1, 2]))
        sc[3 * j], sc[3 * j + 1], sc[3 * j + 2] = c0, c1, c2
        sv[j] = c0 * luma[0] + c1 * luma[1] + c2 * luma[2]


@njit(**INLINE, error_model="numpy")
def _ring(y, z, d, w, g, rings, distortion, amount, filtered, vector):
    """One sample of ``wood_rings``, with fastmath's sin / cos and a plain square root
    (``vector``: vectorisable, valid for phases up to SIN_LIMIT, where the root's rounding
    moves the phase by < 3e-8) or libm's sin, cos and hypot. Returns (value, whether a phase
    is beyond SIN_LIMIT or NaN)."""
    yz = y * y + z * z  # |q| <= QLIM: no overflow
    r = (math.sqrt(yz) if vector else math.hypot(y, z)) + distortion * np.float64(d)
    ph, x, k = 2.0 * math.pi * rings * r, math.pi * rings * np.float64(w), 1.0
    if filtered:
        s = fm.sin(x) if vector else math.sin(x)
        k = s / x if x != 0 else 1.0
    c = fm.cos(ph) if vector else math.cos(ph)
    v = 0.5 - 0.5 * c * k + amount * np.float64(g)
    big = not (abs(ph) <= fm.SIN_LIMIT and (abs(x) <= fm.SIN_LIMIT or not filtered))
    return np.float32(min(max(v, 0.0), 1.0) if v == v else v), big


@njit(cache=True, nogil=True, error_model="numpy")
def wood_rings(lo, hi, q, d, grain, fw, rings, distortion, amount, filtered, out):
    """Wood's value from pattern-space q (N, 3), its distortion fBm d and grain (N,) float32
    and footprint fw ((N,) or (1,) float32): clip(0.5 - 0.5 cos(2 pi rings r) sinc(rings fw)
    + amount grain, 0, 1), r = hypot(q.y, q.z) + distortion d (texgraph.nodes.pattern_nodes).
    One vectorised pass with fastmath's sin and cos (within 1e-15 of libm), then libm for the
    samples whose phase is beyond their range (or NaN), as marble does: libm in the loop kept
    it scalar, 4x slower."""
    step = 1 if fw.shape[0] > 1 else 0
    sq, sd, sg, so = rows(q, lo, hi), d[lo:hi], grain[lo:hi], out[lo:hi]
    sw = fw[lo:hi] if step else fw
    big = 0
    for j in range(hi - lo):
        so[j], b = _ring(sq[3 * j + 1], sq[3 * j + 2], sd[j], sw[j * step], sg[j], rings,
                         distortion, amount, filtered, True)
        big += b
    if big:
        for j in range(hi - lo):
            v, b = _ring(sq[3 * j + 1], sq[3 * j + 2], sd[j], sw[j * step], sg[j], rings,
                         distortion, amount, filtered, False)
            if b:
                so[j] = v


@njit(**INLINE)
def _unit(x, y, z, out, j):
    """out[3 j:3 j + 3] = (x, y, z) / |.| (out: flat rows) with non-finite components read as
    0; (0, 0, 1) when the length is <= 1e-12 (texgraph.nodes.image_nodes)."""
    x = x if abs(x) <= 1.7976931348623157e308 else 0.0  # NaN and +-inf -> 0
    y = y if abs(y) <= 1.7976931348623157e308 else 0.0
    z = z if abs(z) <= 1.7976931348623157e308 else 0.0
    length = math.sqrt(x * x + y * y + z * z)
    if length > 1e-12:
        out[3 * j], out[3 * j + 1], out[3 * j + 2] = x / length, y / length, z / length
    else:
        out[3 * j], out[3 * j + 1], out[3 * j + 2] = 0.0, 0.0, 1.0


@njit(cache=True, nogil=True)
def normalize3(lo, hi, v, out):
    """Unit vectors of v (N, 3) float64 (see ``_unit``)."""
    fv, fo = rows(v, lo, hi), rows(out, lo, hi)
    for j in range(hi - lo):
        _unit(fv[3 * j], fv[3 * j + 1], fv[3 * j + 2], fo, j)


@njit(cache=True, nogil=True)
def height_normal(lo, hi, h, step, strength, out):
    """Tangent-space normal of a stacked height h (3N,) (centre, +u, +v; float32) by forward
    differences over step (N,) or (1,) float64: normalize(-dh/du s, -dh/dv s, 1) with
    s = strength / step, in float64 (texgraph.nodes.image_nodes height_to_normal)."""
    n = out.shape[0]
    inc = 1 if step.shape[0] > 1 else 0
    h0, hu, hv = h[lo:hi], h[n + lo:n + hi], h[2 * n + lo:2 * n + hi]
    st, fo = (step[lo:hi] if inc else step), rows(out, lo, hi)
    for j in range(hi - lo):
        k = strength / st[j * inc]
        c = np.float64(h0[j])
        _unit(-(np.float64(hu[j]) - c) * k, -(np.float64(hv[j]) - c) * k, 1.0, fo, j)
