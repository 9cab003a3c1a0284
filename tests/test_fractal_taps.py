"""The fractal nodes' ``antialias: auto`` (kernels/fractal_taps.py) against a float64 NumPy
statement of its rule (kernels/octave_fade.py, section Taps), written here from the
docstrings: per block of BLOCK samples, the octaves some sample keeps, each evaluated at the
taps ``allocate`` gives it (its greedy choice is checked on its own against ``err_model``),
the taps' mean weighted per sample by H H T towards the octave's mean. Noise from
texgraph.noise.perlin3 in double precision. Plus the cases with no footprint (point
sampling), bad geometry (NaN, inf, huge steps) and the 4-D kernel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tap_rule import axes64, reference

import texgraph
from texgraph import noise
from texgraph.core.engine import Engine
from texgraph.kernels import fractal_taps as kt
from texgraph.kernels import gradient_noise as kn
from texgraph.kernels import octave_fade as of
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.renderer import load_scene, render_scene

F32 = np.float32
NO_SLOTS = (np.zeros(0, F32), np.zeros(0, F32), np.zeros(0, np.uint8))


def random_geometry(n, rng, spread=(-9.0, -2.0)):
    """Per-sample screen-axis steps whose lengths span 2**spread noise units, random
    directions and anisotropy, through a random rotation times 3."""
    mx = np.linalg.qr(rng.normal(size=(3, 3)))[0] * 3.0
    dpdu, dpdv = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    dpdu /= np.linalg.norm(dpdu, axis=1, keepdims=True)
    dpdv /= np.linalg.norm(dpdv, axis=1, keepdims=True)
    size = 2.0 ** rng.uniform(*spread, n)
    duv_dx = rng.normal(size=(n, 2)) * size[:, None]
    duv_dy = rng.normal(size=(n, 2)) * (size * rng.uniform(0.05, 1.0, n))[:, None]
    return [a.astype(F32) for a in (mx, duv_dx, duv_dy, dpdu, dpdv)]


def case(seed, n, span):
    """(n, points in +-span, mx, fields, xf = [mx | 0]) of ``random_geometry``."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-span, span, (n, 3))
    mx, *fields = random_geometry(n, rng)
    return n, p, mx, fields, np.hstack([mx.astype(np.float64), np.zeros((3, 1))])


def run_taps(p, xf, mx, fields, mode, octaves, dw=None, scale=1.0, four=None):
    n = p.shape[0]
    duv_dx, duv_dy, dpdu, dpdv = fields
    dw = np.zeros(n, F32) if dw is None else dw.astype(F32)
    geo = tuple(ro(np.ascontiguousarray(a, F32).reshape(-1))
                for a in (dw, duv_dx, duv_dy, dpdu, dpdv)) + (float(scale),)
    out = np.empty(n, F32)
    args = (float(octaves), 2.0, 0.5, 1.0, 2.0, int(mode), 0, np.float32, out)
    mxf = ro(np.ascontiguousarray(mx, F32).reshape(-1))
    if four is None:
        kt.fractal3t(0, n, ro(p), ro(xf), geo, False, mxf, kn.tables(0), *args, *NO_SLOTS)
    else:
        kt.fractal4t(0, n, ro(p), ro(four), ro(xf), geo, False, mxf, kn.tables(0), *args,
                     *NO_SLOTS)
    return out


@pytest.mark.parametrize("mode", [kn.FBM, kn.TURBULENCE])
def test_taps_are_the_documented_rule_in_float64(mode):
    rng = np.random.default_rng(7 + mode)
    n = 8 * kn.BLOCK
    p = rng.uniform(-20, 20, (n, 3))
    mx, *fields = random_geometry(n, rng)
    # blocks of similar footprints (as in an image) so that some get taps, some do not
    order = np.argsort(np.linalg.norm(fields[0], axis=1))
    fields = [a[order] for a in fields]
    xf = np.hstack([mx.astype(np.float64), rng.normal(size=(3, 1))])
    got = run_taps(p, xf, mx, fields, mode, 9.5)
    q = p @ xf[:, :3].T + xf[:, 3]
    L, S, a2, b2 = axes64(mx.astype(np.float64), *(a.astype(np.float64) for a in fields),
                          np.zeros(n), 1.0)
    ref = reference(q, L, S, a2, b2, mode, 9.5)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, atol=3e-5)
    # the rule did what it says: octaves dropped, taps used, and a difference from points
    point = run_taps(p, xf, mx, [np.zeros_like(a) for a in fields], mode, 9.5)
    assert np.abs(got - point).max() > 0.05


def test_allocate_is_the_greedy_choice_of_the_error_model():
    """Per extra evaluation, the octave whose next step (1 -> 2 taps, 2 -> 4) removes the
    most modelled squared error amplitude**2 (E(s) - E(s') / K'), from err_model in NumPy."""
    for mode in (kn.FBM, kn.TURBULENCE, kn.RIDGED):
        for la, lb, ncomp, spare in ((-6.0, -6.5, 7, 2), (-7.0, -9.0, 8, 1), (-5.0, -5.2, 5, 4)):
            kk = np.ones(16, np.int64)
            pat = of.allocate(kk, np.zeros(32), ncomp, spare, la, lb, 1.0, 0.5, 10.0, mode)
            r2 = 2.0 ** (2 * (lb - la))
            grid = lb - la > math.log2(of.ISO)
            c = [0.5 * math.log2(0.5 * (1 + r2)), 0.5 * math.log2(0.5 * (0.25 + r2)),
                 0.5 * math.log2(0.125 * (1 + r2) if grid else 0.5 * (0.0625 + r2))]
            e = [[float(of.err_model(2.0 ** (la + o + ck), mode)) for ck in c]
                 for o in range(ncomp)]
            want, left = [1] * ncomp, spare
            while left >= 1:
                gains = []
                for o in range(ncomp):
                    a2 = (0.5 ** o) ** 2
                    if want[o] == 1:
                        gains.append((a2 * (e[o][0] - e[o][1] / 2), o, 1))
                    elif want[o] == 2 and left >= 2:
                        gains.append((a2 * (e[o][1] / 2 - e[o][2] / 4) / 2, o, 2))
                best = max(gains, default=(0.0, -1, 0))
                if best[0] <= 0:
                    break
                want[best[1]] += best[2]
                left -= best[2]
            assert list(kk[:ncomp]) == want, (mode, la, lb)
            assert pat == (of.SINGLE if max(want) == 1 else of.PAIR if max(want) == 2
                           else of.GRID if grid else of.LINE)


@pytest.mark.parametrize("mode", [kn.FBM, kn.TURBULENCE, kn.RIDGED])
def test_no_footprint_is_point_sampling(mode):
    n, p, mx, fields, xf = case(2, 3 * kn.BLOCK + 17, 30.0)
    zero = [np.zeros_like(a) for a in fields]
    got = run_taps(p, xf, mx, zero, mode, 8.0)
    out = np.empty(n, F32)
    kn.fractal3(0, n, ro(p), ro(xf), ro(np.zeros(1, F32)), kn.tables(0), 8.0, 2.0, 0.5, 1.0,
                2.0, mode, 0, np.float32, out)
    np.testing.assert_allclose(got, out, atol=2e-6)


def test_bad_geometry_means_no_footprint_and_never_nan():
    n, p, mx, fields, xf = case(5, 2 * kn.BLOCK, 30.0)
    bad = [a.copy() for a in fields]
    bad[0][::4] = np.nan
    bad[1][1::4] = np.inf
    bad[2][2::4] = 1e30
    dw = np.full(n, np.nan, F32)
    for mode in (kn.FBM, kn.TURBULENCE, kn.RIDGED):
        got = run_taps(p, xf, mx, bad, mode, 8.0, dw=dw)
        assert np.isfinite(got).all()
        point = run_taps(p, xf, mx, [np.zeros_like(a) for a in fields], mode, 8.0)
        bad_rows = np.arange(n) % 4 != 3  # NaN, inf or huge steps: point samples
        np.testing.assert_allclose(got[bad_rows], point[bad_rows], atol=2e-6)
    # without tangents the isotropic footprint dp_width * scale stands in
    zero = [np.zeros_like(a) for a in fields]
    iso = run_taps(p, xf, mx, zero, kn.FBM, 8.0, dw=np.full(n, 0.02, F32), scale=4.0)
    L, S, a2, b2 = axes64(mx.astype(np.float64), *(a.astype(np.float64) for a in zero),
                          np.full(n, 0.02, F32).astype(np.float64), 4.0)
    ref = reference(p @ xf[:, :3].T, L, S, a2, b2, kn.FBM, 8.0)
    np.testing.assert_allclose(iso, ref, atol=3e-5)


def test_4d_taps_equal_3d_at_w_0_and_w_moves_them():
    n, p, mx, fields, xf = case(11, 2 * kn.BLOCK, 10.0)
    a = run_taps(p, xf, mx, fields, kn.FBM, 7.0)
    b = run_taps(p, xf, mx, fields, kn.FBM, 7.0, four=np.zeros(1))
    assert np.isfinite(b).all()
    np.testing.assert_allclose(b, a, atol=2e-6)  # fbm4(x, y, z, 0) == fbm3 (texgraph.noise)
    c = run_taps(p, xf, mx, fields, kn.TURBULENCE, 7.0, four=np.full(1, 0.37))
    assert np.isfinite(c).all()
    assert np.abs(c - run_taps(p, xf, mx, fields, kn.TURBULENCE, 7.0)).max() > 0.01


def test_preview_node_is_the_rule_with_the_contexts_geometry():
    """A fbm node on a small sphere preview (one chunk, so blocks start at 0) equals the
    float64 rule on the context's own differentials and tangents."""
    g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": "fbm", "params": {
        "scale": 8.0, "octaves": 8.0, "antialias": "auto"}}}, "outputs": {"emission": "n"}})
    scene = load_scene({"geometry": "sphere", "lights": [], "background": 0.0,
                        "camera": {"position": [0.0, 0.0, 20.0], "fov": 30.0}})
    ctxs = []

    def rec(ctx, channels):
        ctxs.append(ctx)
        return {c: np.zeros((ctx.n, 3) if c == "emission" else ctx.n, F32)
                for c in channels}, {}
    render_scene(scene, 48, 48, rec)
    ctx = ctxs[0]
    out, _ = texgraph.evaluate(g, ctx, ["emission"], engine=Engine())
    mx = np.eye(3) * 8.0
    L, S, a2, b2 = axes64(mx, *(np.asarray(a, np.float64) for a in (
        ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)), ctx.dp_width.astype(np.float64), 8.0)
    ref = reference(np.asarray(ctx.p, np.float64) * 8.0, L, S, a2, b2, kn.FBM, 8.0)
    v = out["emission"][:, 0]
    np.testing.assert_allclose(v, np.maximum(ref, 0.0), atol=3e-5)  # emission: [0, inf)
    point = noise.fbm3(np.asarray(ctx.p) * 8.0, octaves=8.0, precision="double")
    assert np.abs(ref - point).max() > 0.1  # the footprint really changed the octaves
