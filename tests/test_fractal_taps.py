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
NO_FP = ro(np.zeros(1, F32))  # no isotropic footprint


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


def _uniform_case(rng):
    """A random bake-like call: one footprint for all samples (``uniform``), any length (so
    partial blocks), mode, octave count, lacunarity, gain, period, seed and dimension."""
    n = int(rng.integers(1, 1500))
    mx3 = np.linalg.qr(rng.normal(size=(3, 3)))[0] * rng.uniform(0.5, 8.0)
    s = 2.0 ** rng.uniform(-12.0, 2.0)
    dw = np.array([s if rng.random() < 0.3 else 0.0], F32)
    steps = [(rng.normal(size=2) * s).astype(F32),
             (rng.normal(size=2) * s * rng.uniform()).astype(F32)]
    if rng.random() < 0.2:  # no tangent-plane steps: the isotropic footprint dw, or none
        steps = [np.zeros(2, F32), np.zeros(2, F32)]
    geo = tuple(ro(a) for a in (dw, *steps, rng.normal(size=3).astype(F32),
                                rng.normal(size=3).astype(F32))) + (float(rng.uniform(0.5, 4)),)
    octaves = float(rng.choice([1.0, 3.5, 6.0, 9.7, 12.0]))
    args = (octaves, float(rng.choice([2.0, 1.9, 2.5])), float(rng.choice([0.5, 0.6])),
            float(rng.uniform(0.8, 1.2)), float(rng.uniform(1.0, 3.0)), int(rng.integers(0, 3)),
            int(rng.choice([0, 0, 16])), np.float32)
    w = np.array([rng.uniform(-3.0, 3.0)]) if rng.random() < 0.4 else None
    return (n, rng.uniform(-50, 50, (n, 3)), np.hstack([mx3, rng.normal(size=(3, 1))]), geo,
            ro(np.ascontiguousarray(mx3, F32).reshape(-1)), kn.tables(int(rng.integers(0, 3))),
            args, w)


def test_a_bakes_plan_gives_the_tap_kernels_values_bit_for_bit():
    """``plan_uniform`` + ``fractal3/4`` (point sampling's kernel with per-octave weights) is
    how a bake runs ``antialias: auto`` when no octave needs taps: it must give exactly what
    ``fractal3t/4t`` gives for the same uniform footprint, with every kind of octave (all 1,
    weighted, not computed) and partial blocks among the cases."""
    rng = np.random.default_rng(17)
    kinds_seen, planned, tapped = set(), 0, 0
    for _ in range(60):
        n, p, xf, geo, mx, tab, args, w = _uniform_case(rng)
        ref = np.empty(n, F32)
        if w is None:
            kt.fractal3t(0, n, ro(p), ro(xf), geo, True, mx, tab, *args, ref, *NO_SLOTS)
        else:
            kt.fractal4t(0, n, ro(p), ro(w), ro(xf), geo, True, mx, tab, *args, ref, *NO_SLOTS)
        kinds, weights = np.zeros(kn.MAX_OCTAVES, np.int64), np.ones(kn.MAX_OCTAVES, F32)
        if not kt.plan_uniform(geo, mx, *args[:3], args[5], kinds, weights, np.zeros(1, F32)):
            tapped += 1
            continue
        planned += 1
        nmax = int(np.ceil(args[0]))
        kinds_seen |= set(kinds[:nmax].tolist())
        assert ((weights[:nmax] > 0) & (weights[:nmax] <= 1)).all()
        got = np.empty(n, F32)
        plan = (ro(kinds), ro(weights))
        if w is None:
            kn.fractal3(0, n, ro(p), ro(xf), NO_FP, tab, *args, got, *plan)
        else:
            kn.fractal4(0, n, ro(p), ro(w), ro(xf), NO_FP, tab, *args, got, *plan)
        assert np.array_equal(got.view(np.int32), ref.view(np.int32)), (n, args, kinds[:nmax])
    assert kinds_seen == {0, 1, 2} and planned >= 30 and tapped >= 5


def test_a_bake_with_antialias_auto_routes_through_the_plan_unchanged(monkeypatch):
    """An engine bake whose plan needs no taps gives the tap kernel's bake bit for bit."""
    def graph(node, aa):
        return texgraph.load({"texgraph": 1, "nodes": {"n": {"type": node, "params": {
            "octaves": 7.5, "scale": 6.0, "antialias": aa}}}, "outputs": {"height": "n"}})

    plan, said = kt.plan_uniform, []
    for node in ("fbm", "turbulence", "ridged", "marble"):  # marble: its slots and spread
        with monkeypatch.context() as mp:
            mp.setattr(kt, "plan_uniform", lambda *a: said.append(plan(*a)) or said[-1])
            planned = texgraph.bake(graph(node, "auto"), 200, 150, engine=Engine())["height"]
        assert said == [True]
        said.clear()
        with monkeypatch.context() as mp:
            mp.setattr(kt, "plan_uniform", lambda *a: False)
            taps = texgraph.bake(graph(node, "auto"), 200, 150, engine=Engine())["height"]
        assert np.array_equal(planned, taps), node
        off = texgraph.bake(graph(node, "off"), 200, 150, engine=Engine())["height"]
        assert np.abs(planned - off).max() > 1e-3  # the footprint weights did apply


@pytest.mark.parametrize("mode", [kn.TURBULENCE, kn.RIDGED])
def test_a_footprint_beyond_every_octave_gives_the_means(mode):
    """Where no sample of a block keeps any octave (a surface many noise cells per pixel
    away), every octave is its mean: finite, the same for all samples, and for turbulence
    the amplitude-weighted sum of E|n|."""
    n, p, mx, fields, xf = case(3, 2 * kn.BLOCK + 5, 30.0)
    far = [a * 1e4 for a in fields[:2]] + fields[2:]
    got = run_taps(p, xf, mx, far, mode, 6.0)
    assert np.isfinite(got).all() and np.ptp(got) == 0.0
    if mode == kn.TURBULENCE:
        assert got[0] == pytest.approx(kn.ABS_MEAN3 * sum(0.5 ** o for o in range(6)), rel=1e-6)
