"""The per-sample kernels (texgraph/kernels/pointwise.py) against the NumPy statements they
replaced, written out here as the reference: random values plus every edge case the node
docs name (NaN, +-inf, zero, values beyond the clamps, empty ranges). Float32 results may
differ by one unit in the last place where a transcendental function (sin, cos, exp, log,
pow) is computed by LLVM instead of NumPy; everything else is equal."""

from __future__ import annotations

import numpy as np
import pytest

from texgraph.core.arrays import FLOAT_LIMIT, sanitize
from texgraph.core.channels import LUMA
from texgraph.nodes import pattern_nodes, utility
from texgraph.nodes.noise_nodes import transform_params
from texgraph.nodes.transform import transform_matrix

BIG = 1e30
EDGES = np.array([0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 1e-30, -1e-30, 80.0, 81.0, 1e30, -1e30,
                  3e38, -3e38, np.inf, -np.inf, np.nan, 1e-45], np.float32)


def _values(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    r = (rng.standard_normal(n) * 3.0).astype(np.float32)
    return np.concatenate([r, EDGES])


def _ulps(a, b):
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    ia = a.view(np.int32).astype(np.int64)
    ib = b.view(np.int32).astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    return int(np.abs(ia - ib).max())


def np_math(op, a, b):
    a, b = a.astype(np.float64), b.astype(np.float64)
    with np.errstate(all="ignore"):
        r = {
            "add": lambda: a + b, "subtract": lambda: a - b, "multiply": lambda: a * b,
            "divide": lambda: np.where(b != 0, a / np.where(b != 0, b, 1.0), 0.0),
            "power": lambda: np.where((np.abs(a) == 0) & (b < 0), 0.0, np.power(np.abs(a), b)),
            "minimum": lambda: np.minimum(a, b), "maximum": lambda: np.maximum(a, b),
            "abs": lambda: np.abs(a), "negate": lambda: -a, "sin": lambda: np.sin(a),
            "cos": lambda: np.cos(a), "floor": lambda: np.floor(a),
            "fract": lambda: a - np.floor(a),
            "modulo": lambda: np.where(b != 0, np.fmod(a, np.where(b != 0, b, 1.0)), 0.0),
            "sqrt": lambda: np.sqrt(np.maximum(a, 0.0)), "exp": lambda: np.exp(np.minimum(a, 80.0)),
            "log": lambda: np.where(a > 0, np.log(np.where(a > 0, a, 1.0)), 0.0),
            "step": lambda: (b >= a).astype(np.float64),
            "smoothstep": lambda: np.where(
                a > 0, np.clip(b / np.where(a > 0, a, 1.0), 0.0, 1.0) ** 2
                * (3 - 2 * np.clip(b / np.where(a > 0, a, 1.0), 0.0, 1.0)),
                (b >= 0).astype(np.float64)),
        }[op]()
    r = np.nan_to_num(r, nan=0.0, posinf=BIG, neginf=-BIG)
    return np.clip(r, -BIG, BIG).astype(np.float32)


@pytest.mark.parametrize("op", utility.MATH_OPS)
def test_math_op_matches_numpy(op):
    v = _values()
    rng = np.random.default_rng(1)
    # every pairing of edge values, plus random pairs
    ea, eb = np.meshgrid(EDGES, EDGES)
    a = np.concatenate([v, ea.ravel()]).astype(np.float32)
    b = np.concatenate([rng.permutation(v), eb.ravel()]).astype(np.float32)
    got = utility.math_op(op, a, b)
    want = np_math(op, a, b)
    assert got.dtype == np.float32 and np.isfinite(got).all()
    exact = op not in ("sin", "cos", "exp", "log", "power", "smoothstep")
    assert _ulps(got, want) <= (0 if exact else 1), op


def np_remap(x, in_min, in_max, out_min, out_max, gamma, clamp):
    x = x.astype(np.float64)
    span = in_max - in_min
    with np.errstate(all="ignore"):
        t = (x - in_min) / span if span != 0 else (x >= in_min).astype(np.float64)
        if clamp:
            t = np.clip(t, 0.0, 1.0)
        if gamma != 1.0:
            t = np.sign(t) * np.abs(t) ** (1.0 / gamma)
        r = out_min + t * (out_max - out_min)
    return np.clip(np.nan_to_num(r), -BIG, BIG).astype(np.float32)


@pytest.mark.parametrize("args", [(-1, 1, 0, 1, 1.0, True), (0, 1, 0.25, 0.08, 2.2, True),
                                  (0.3, 0.3, -1, 1, 1.0, False), (-1, 1, -1e30, 1e30, 0.5, False),
                                  (2, -2, 0, 10, 3.0, False)])
def test_remap_matches_numpy(args):
    x = _values()
    got = utility.remap(x, *args)
    assert _ulps(got, np_remap(x, *args)) <= (0 if args[4] == 1.0 else 1)


def np_ramp(t, stops, interpolation):
    pos = np.array([s[0] for s in stops])
    col = np.array([s[1] for s in stops], np.float64)
    t = np.nan_to_num(t.astype(np.float64), nan=pos[0])
    k = np.clip(np.searchsorted(pos, t, side="right"), 1, len(pos) - 1)
    p0, p1 = pos[k - 1], pos[k]
    span = p1 - p0
    with np.errstate(all="ignore"):
        f = np.clip(np.where(span > 0, (t - p0) / np.where(span > 0, span, 1.0), 1.0), 0, 1)
    f = np.where(t <= pos[0], 0.0, f)
    if interpolation == "constant":
        f = np.where(t >= p1, 1.0, 0.0)
    elif interpolation == "smooth":
        f = f * f * (3.0 - 2.0 * f)
    return (col[k - 1] + f[:, None] * (col[k] - col[k - 1])).astype(np.float32)


@pytest.mark.parametrize("interpolation", ["linear", "constant", "smooth"])
@pytest.mark.parametrize("stops", [
    [[0.0, [0.3, 0.15, 0.06]], [0.55, [0.52, 0.3, 0.13]], [1.0, [0.72, 0.48, 0.25]]],
    [[0.2, [1, 0, 0]], [0.2, [0, 1, 0]], [0.7, [0, 0, 1]], [0.7, [1, 1, 1]]],  # coincident
    [[-1.0, [0, 0, 0]], [2.0, [1e3, -5, 0.5]]]])
def test_color_ramp_matches_numpy(stops, interpolation):
    t = np.concatenate([np.linspace(-0.5, 1.5, 2001, dtype=np.float32), EDGES,
                        np.array([0.2, 0.55, 0.7, 1.0], np.float32)])
    color, value = utility.color_ramp(t, stops, interpolation)
    want = np_ramp(t, stops, interpolation)
    assert np.array_equal(color, want)
    np.testing.assert_allclose(value, want @ LUMA, rtol=1e-6, atol=1e-6)


def test_color_ramp_single_stop():
    color, value = utility.color_ramp(_values(), [[0.4, [0.1, 0.2, 0.3]]], "smooth")
    assert np.array_equal(color, np.tile(np.float32([0.1, 0.2, 0.3]), (color.shape[0], 1)))
    np.testing.assert_allclose(value, np.float32([0.1, 0.2, 0.3]) @ LUMA, rtol=1e-6)


class _Ctx:
    def __init__(self, n, rng):
        self.n = n
        self.p = rng.standard_normal((n, 3)) * 10.0
        self.p[:8] = [[np.nan, 0, 0], [np.inf, -np.inf, 1], [1e300, 0, 0], [0, 0, 0],
                      [1e15, -1e15, 2e15], [-0.0, 1e-300, 5], [3, np.nan, np.nan], [1, 2, 3]]
        self.duv_dx = rng.standard_normal((n, 2)).astype(np.float32) * 1e-3
        self.duv_dy = rng.standard_normal((n, 2)).astype(np.float32) * 1e-3
        self.dpdu = rng.standard_normal((n, 3)).astype(np.float32)
        self.dpdv = rng.standard_normal((n, 3)).astype(np.float32)
        self.dpdu[0] = [np.nan, 0, 0]
        self.duv_dx[1] = [3e38, 3e38]
        self.footprint_uniform = False


PARAMS = {"scale": 3.5, "rotation": [10.0, 20.0, 30.0], "offset": [0.5, -2.0, 1e3],
          "antialias": "auto"}


def test_pattern_points_and_box_match_numpy():
    params = {p.name: p.default for p in transform_params(1.0)} | PARAMS
    ctx = _Ctx(5000, np.random.default_rng(2))
    lim = 1e15
    p = np.clip(np.nan_to_num(ctx.p, nan=0.0), -lim, lim)
    m = transform_matrix(params)
    want = np.clip(p @ m.T + np.asarray(params["offset"]), -lim, lim)
    got = pattern_nodes._q(ctx, {}, params)
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-9)
    dx, dy = ctx.duv_dx.astype(np.float64), ctx.duv_dy.astype(np.float64)
    du, dv = ctx.dpdu.astype(np.float64), ctx.dpdv.astype(np.float64)
    with np.errstate(all="ignore"):
        bx = (du * dx[:, :1] + dv * dx[:, 1:]) @ m.T
        by = (du * dy[:, :1] + dv * dy[:, 1:]) @ m.T
        box = np.minimum(np.maximum(np.abs(bx), np.abs(by)), 1e30)
    got = pattern_nodes._box(ctx, params)
    assert np.array_equal(np.isnan(got), np.isnan(box))
    np.testing.assert_allclose(got, box, rtol=1e-12)


def test_scaled_footprint_matches_numpy():
    from texgraph.nodes.noise_nodes import scaled_footprint

    class C:
        footprint_uniform = False
        dp_width = np.concatenate([np.abs(_values()), np.float32([np.nan, 3e38])])

    for s in (0.0, 1.0, 7.3, 1e20):
        with np.errstate(invalid="ignore"):
            want = np.minimum(np.multiply(C.dp_width, s, dtype=np.float64), 1e30)
        want = want.astype(np.float32)
        got = scaled_footprint(C, s)
        assert np.array_equal(got, want, equal_nan=True)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_sanitize_counts_and_replaces(dtype):
    a = np.zeros((200_001, 3), dtype)
    bad = [(5, 0, np.nan), (70_000, 2, np.inf), (131_072, 1, -np.inf), (200_000, 2, 2e30)]
    for i, j, v in bad:
        a[i, j] = v
    out, n = sanitize(a)
    assert n == 4 and np.isfinite(out).all() and np.abs(out).max() <= FLOAT_LIMIT
    clean, n = sanitize(np.ones(10, dtype))
    assert n == 0
    strided, n = sanitize(a[:, 2])  # not contiguous: the NumPy path
    assert n == 2


def test_private_copy_is_an_exact_writable_copy_over_chunks():
    """The copy handed to users: every element (chunks split over threads, a ragged end),
    bit for bit, C-contiguous, writable, not sharing memory with the source."""
    from texgraph.core.arrays import private_copy

    src = np.random.default_rng(2).standard_normal((300_007, 3)).astype(np.float32)
    src[7, 1], src[299_999, 2] = np.nan, -np.inf
    src.flags.writeable = False
    out = private_copy(src)
    assert out.flags.c_contiguous and out.flags.writeable and not np.shares_memory(out, src)
    assert np.array_equal(out.view(np.int32), src.view(np.int32))


def test_wood_rings_matches_numpy():
    from texgraph.kernels import pointwise as kpw

    rng = np.random.default_rng(3)
    n = 5000
    q = rng.standard_normal((n, 3)) * 4.0
    # phases beyond fastmath's range take libm (far from the axis, a huge footprint)
    q[:40, 1:] *= np.logspace(5, 12, 40)[:, None]
    d = rng.standard_normal(n).astype(np.float32)
    grain = rng.standard_normal(n).astype(np.float32)
    wide = np.abs(rng.standard_normal(n)).astype(np.float32) * 0.3
    wide[40:60] = np.logspace(6, 12, 20)
    for fw in (wide, np.float32([0.05]), np.float32([0.0])):
        rings, dist, amount = 7.0, 0.03, 0.12
        r = np.hypot(q[:, 1], q[:, 2]) + dist * d.astype(np.float64)
        k = np.sinc(rings * np.broadcast_to(fw, (n,)).astype(np.float64))
        want = np.clip(0.5 - 0.5 * np.cos(2.0 * np.pi * rings * r) * k
                       + amount * grain.astype(np.float64), 0.0, 1.0).astype(np.float32)
        got = np.empty(n, np.float32)
        kpw.wood_rings(0, n, q, d, grain, fw, rings, dist, amount, True, got)
        assert _ulps(got, want) <= 1
    bad = d.copy()
    bad[7] = np.nan  # NaN distortion: a NaN value (the engine's guard makes it 0)
    got = np.empty(n, np.float32)
    kpw.wood_rings(0, n, q, bad, grain, np.float32([0.05]), 7.0, 0.03, 0.12, True, got)
    assert np.isnan(got[7]) and np.isfinite(np.delete(got, 7)).all()


def np_normalize(n):
    n = np.nan_to_num(n, nan=0.0, posinf=0.0, neginf=0.0)
    length = np.sqrt(np.einsum("ij,ij->i", n, n))
    ok = length > 1e-12
    out = np.empty_like(n)
    out[ok] = n[ok] / length[ok, None]
    out[~ok] = (0.0, 0.0, 1.0)
    return out


def test_normalize_and_height_normal_match_numpy():
    from texgraph.nodes import image_nodes

    rng = np.random.default_rng(4)
    v = rng.standard_normal((3000, 3)) * 10.0 ** rng.integers(-14, 30, (3000, 1))
    v[:6] = [[np.nan, 1, 0], [np.inf, 0, 0], [0, 0, 0], [1e-13, 0, 0], [-np.inf, 2, 2],
             [3e300, 3e300, 0]]
    np.testing.assert_allclose(image_nodes._normalize(v), np_normalize(v), rtol=1e-15,
                               atol=1e-300)
    n = 2000
    h = np.concatenate([_values(n - len(EDGES)), _values(n - len(EDGES), 5),
                        _values(n - len(EDGES), 6)])
    for step in (np.abs(rng.standard_normal(n)) * 1e-3 + 1e-6, np.array([0.01])):
        strength = -3.5
        k = strength / np.broadcast_to(step, (n,))
        hd = h.astype(np.float64)
        with np.errstate(all="ignore"):
            want = np.stack([-(hd[n:2 * n] - hd[:n]) * k, -(hd[2 * n:] - hd[:n]) * k,
                             np.ones(n)], axis=1)
        got = np.empty((n, 3))
        from texgraph.kernels import pointwise as kpw

        kpw.height_normal(0, n, h, step, strength, got)
        np.testing.assert_allclose(got, np_normalize(want), rtol=1e-15, atol=1e-300)
