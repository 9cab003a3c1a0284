"""The procedural node declarations and adapters: shapes, transforms, animation, band limiting
and box filtering, against independent references (texgraph.noise as the already-tested noise,
NumPy point formulas and dense supersampling for the filtered patterns)."""

import functools
import math

import numpy as np
import pytest
import tap_rule
from conftest import node_params

from texgraph import noise
from texgraph.core.context import grid_context, points_context
from texgraph.core.spec import REGISTRY
from texgraph.kernels import gradient_noise as kn
from texgraph.nodes import noise_nodes, pattern_nodes  # noqa: F401  (registers the nodes)

NODES = ("perlin", "fbm", "turbulence", "ridged", "cells", "wood", "marble", "checker",
         "gradient", "bricks")
ANIMATED = ("fbm", "turbulence", "ridged", "wood", "marble")


params = functools.partial(node_params, check=True)


def run(node, ctx, p=None, **over):
    return REGISTRY[node].fn(ctx, {"p": p}, params(node, **over))


def euler(deg):
    """R = Rz @ Ry @ Rx (x applied first), built independently of the node code."""
    ax, ay, az = (math.radians(d) for d in deg)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


@pytest.mark.parametrize("node", NODES)
def test_every_node_gives_finite_float32_of_the_right_shape(node):
    spec = REGISTRY[node]
    assert spec.category in ("noise", "pattern") and spec.input("p").default is None
    for t in (0.0, 1.5):
        ctx = grid_context(16, 16, time=t)
        for over in ({}, {"speed": 1.0} if spec.param("speed") else {"antialias": "off"}
                     if spec.param("antialias") else {}):
            out = run(node, ctx, **over)
            assert set(out) == {o.name for o in spec.outputs}
            for o in spec.outputs:
                assert out[o.name].dtype == np.float32 and out[o.name].shape == (256,)
                assert np.isfinite(out[o.name]).all()


@pytest.mark.parametrize("node", NODES)
def test_degenerate_positions_stay_finite(node):
    p = np.array([[np.nan, 0.0, 1.0], [np.inf, -np.inf, 0.0], [1e300, -1e300, 1e10],
                  [1e7, -1e7, 3.0]] * 4)
    ctx = points_context(np.zeros((16, 2)), p, dp_width=np.full(16, np.inf),
                         duv_dx=np.full((16, 2), 1e30))
    for over in ({}, {"scale": 1e6}):
        out = run(node, ctx, p, **over)
        assert all(np.isfinite(a).all() for a in out.values()), node


def test_time_dependence_follows_speed():
    for node in ANIMATED:
        spec = REGISTRY[node]
        assert not spec.time_dependent(params(node))
        assert spec.time_dependent(params(node, speed=0.5))
        ctx0, ctx5 = grid_context(32, 32, 0.0), grid_context(32, 32, 5.0)
        assert np.array_equal(run(node, ctx0)["value"], run(node, ctx5)["value"])
        assert not np.array_equal(run(node, ctx0, speed=0.5)["value"],
                                  run(node, ctx5, speed=0.5)["value"])
    perlin = REGISTRY["perlin"]
    assert not perlin.time_dependent(params("perlin", speed=1.0))  # 3d ignores speed
    assert perlin.time_dependent(params("perlin", dims="4d", speed=1.0))
    assert not perlin.time_dependent(params("perlin", dims="4d"))
    for node in ("cells", "checker", "gradient", "bricks"):
        assert not REGISTRY[node].time_dependent(params(node))


def test_animation_is_smooth_and_starts_at_the_static_pattern():
    static = run("fbm", grid_context(32, 32, 0.0))["value"]
    moving = [run("fbm", grid_context(32, 32, t), speed=0.7)["value"] for t in (0.0, 0.01, 0.02)]
    assert np.array_equal(moving[0], static)  # w = 0 is the 3-D noise
    assert 0 < np.abs(moving[1] - moving[0]).max() < 0.2
    assert np.abs(moving[2] - 2 * moving[1] + moving[0]).max() < 0.02


def test_transform_order_matches_the_documented_formula():
    rng = np.random.default_rng(1)
    p = rng.uniform(-2, 2, (200, 3))
    ctx = points_context(p[:, :2], p)
    scale, sxyz, rot, off = 3.0, (1.0, 2.0, 0.5), (30.0, -45.0, 60.0), (0.25, -1.0, 4.0)
    q = (p * scale * np.array(sxyz)) @ euler(rot).T + np.array(off)
    got = run("perlin", ctx, scale=scale, scale_xyz=sxyz, rotation=rot, offset=off)["value"]
    assert np.abs(got - noise.perlin3(q)).max() < 1e-6
    got = run("perlin", ctx, dims="2d", scale=scale, rotation=rot, offset=off)["value"]
    q2 = (p * scale) @ euler(rot).T + np.array(off)
    assert np.abs(got - noise.perlin2(q2[:, 0], q2[:, 1])).max() < 1e-6
    got = run("perlin", points_context(p[:, :2], p, time=2.0), dims="4d", speed=0.3,
              scale=1.0)["value"]
    assert np.abs(got - noise.perlin4(p[:, 0], p[:, 1], p[:, 2], 0.6)).max() < 1e-6
    connected = np.ascontiguousarray(p[::-1])
    got = run("perlin", ctx, connected, scale=1.0)["value"]
    assert np.abs(got - noise.perlin3(connected)).max() < 1e-6


def test_fractal_nodes_off_equal_the_array_api_and_auto_is_the_tap_rule():
    ctx = grid_context(16, 16)
    q = ctx.p * 4.0
    L, S, a2, b2 = tap_rule.axes64(np.eye(3) * 4.0, *(np.broadcast_to(
        np.asarray(a, np.float64), (ctx.n, a.shape[1])) for a in (
        ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)),
        np.broadcast_to(ctx.dp_width.astype(np.float64), (ctx.n,)), 4.0)
    for node, fn, mode in (("fbm", noise.fbm3, kn.FBM),
                           ("turbulence", noise.turbulence3, kn.TURBULENCE),
                           ("ridged", noise.ridged3, kn.RIDGED)):
        auto = run(node, ctx, octaves=4.5)["value"]
        off = run(node, ctx, octaves=4.5, seed=9, antialias="off")["value"]
        assert np.abs(off - fn(q, octaves=4.5, seed=9)).max() < 1e-6
        if mode != kn.RIDGED:  # ridged's chains: tests/test_filtering.py's references
            assert np.abs(auto - tap_rule.reference(q, L, S, a2, b2, mode, 4.5)).max() < 3e-5
        assert np.abs(auto - run(node, ctx, octaves=4.5, antialias="off")["value"]).max() \
            > 1e-3  # 16 px cannot hold 4.5 octaves
    hi = run("fbm", grid_context(1024, 4), octaves=4.5, antialias="auto")["value"]
    assert np.isfinite(hi).all()


def test_cells_node_outputs():
    p = np.random.default_rng(2).uniform(-5, 5, (300, 3))
    out = run("cells", points_context(p[:, :2], p), scale=2.0, jitter=0.7, seed=5)
    f1, f2, cid = noise.cells3(p * 2.0, jitter=0.7, seed=5)
    assert np.array_equal(out["f1"], f1) and np.array_equal(out["f2"], f2)
    assert np.array_equal(out["id"], cid)
    assert np.abs(out["f2_f1"] - (f2 - f1)).max() < 1e-6


def test_marble_and_wood_follow_their_formulas():
    p = np.random.default_rng(3).uniform(-1, 1, (400, 3))
    ctx = points_context(p[:, :2], p)
    d = np.array([1.0, 2.0, 0.0]) / math.sqrt(5.0)
    got = run("marble", ctx, scale=2.0, direction=(1.0, 2.0, 0.0), frequency=6.0,
              amplitude=3.0, octaves=4.0)["value"]
    q = p * 2.0
    turb = noise.turbulence3(q, octaves=4.0).astype(np.float64)
    ref = 0.5 + 0.5 * np.sin(6.0 * (q @ d) + 3.0 * turb)
    assert np.abs(got - ref).max() < 1e-5
    wood = run("wood", ctx)["value"]
    assert wood.min() >= 0.0 and wood.max() <= 1.0 and wood.std() > 0.1
    flat = run("wood", ctx, distortion=0.0, grain=0.0, rings=3.0)["value"]
    r = np.hypot(p[:, 1], p[:, 2])
    assert np.abs(flat - (0.5 - 0.5 * np.cos(2 * np.pi * 3.0 * r))).max() < 1e-5


def checker_point(q):
    return (np.floor(q).sum(axis=-1) % 2 == 0).astype(np.float64)


def brick_point(q, bw, bh, mortar, shift):
    row = np.floor(q[..., 1] / bh)
    u = q[..., 0] / bw + row * shift
    v = q[..., 1] / bh
    fu, fv = u - np.floor(u), v - np.floor(v)
    au, av = mortar / bw, mortar / bh
    return ((fu >= au / 2) & (fu <= 1 - au / 2) & (fv >= av / 2) & (fv <= 1 - av / 2)) * 1.0


def footprint_ctx(n, seed, lo=0.01, hi=0.6):
    """Random centres with random anisotropic rectangular footprints (uv = p.xy)."""
    rng = np.random.default_rng(seed)
    p = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(0.05, 0.95, n)])
    a, b = rng.uniform(lo, hi, n), rng.uniform(lo, hi, n)
    dx = np.column_stack([a, np.zeros(n)])
    dy = np.column_stack([np.zeros(n), b])
    return points_context(p[:, :2], p, duv_dx=dx, duv_dy=dy, dp_width=np.maximum(a, b)), a, b


def supersample(fn, ctx, a, b, k=96):
    """Mean of fn over each sample's box [p - w/2, p + w/2] (midpoint rule, k x k)."""
    s = (np.arange(k) + 0.5) / k - 0.5
    sx, sy = np.meshgrid(s, s)
    out = []
    for i in range(ctx.n):
        q = np.stack([ctx.p[i, 0] + sx * a[i], ctx.p[i, 1] + sy * b[i],
                      np.full_like(sx, ctx.p[i, 2])], axis=-1)
        out.append(fn(q).mean())
    return np.array(out)


def test_checker_box_filter_equals_dense_supersample():
    ctx, a, b = footprint_ctx(60, 4)
    got = run("checker", ctx, scale=1.0)["value"]
    ref = supersample(checker_point, ctx, a, b)
    assert np.abs(got - ref).max() < 0.03
    point = run("checker", ctx, scale=1.0, antialias="off")["value"]
    assert np.array_equal(point, checker_point(ctx.p).astype(np.float32))
    assert np.abs(got - point).max() > 0.2  # the filter does something
    # scale and rotation carry the footprint into pattern space
    rot = run("checker", ctx, scale=2.0, rotation=(0.0, 0.0, 90.0))["value"]
    r90 = euler((0, 0, 90))
    ref = supersample(lambda q: checker_point(q @ (2.0 * r90).T), ctx, a, b)
    assert np.abs(rot - ref).max() < 0.03


def test_bricks_box_filter_equals_dense_supersample_and_ids():
    kw = dict(brick_width=1.0, brick_height=0.4, mortar_width=0.08, row_shift=0.5)
    ctx, a, b = footprint_ctx(60, 5, hi=1.5)
    got = run("bricks", ctx, scale=1.0, **kw)
    ref = supersample(lambda q: brick_point(q, 1.0, 0.4, 0.08, 0.5), ctx, a, b)
    assert np.abs(got["mask"] - ref).max() < 0.03
    assert np.abs(got["mortar"] - (1 - got["mask"])).max() < 1e-6
    rng = np.random.default_rng(6)
    p = np.column_stack([rng.uniform(-4, 4, (2000, 2)), np.zeros(2000)])
    pt = run("bricks", points_context(p[:, :2], p), scale=1.0, antialias="off", **kw)
    assert np.array_equal(pt["mask"], brick_point(p, 1.0, 0.4, 0.08, 0.5).astype(np.float32))
    row = np.floor(p[:, 1] / 0.4)
    col = np.floor(p[:, 0] + row * 0.5)
    key = row * 1000 + col
    for k in np.unique(key)[:40]:  # one id per brick, different bricks differ
        assert np.ptp(pt["id"][key == k]) == 0
    assert len(np.unique(pt["id"])) > 0.9 * len(np.unique(key))
    assert (pt["id"] >= 0).all() and (pt["id"] < 1).all()


def test_gradient_kinds_and_filtered_repeat():
    rng = np.random.default_rng(7)
    p = rng.uniform(-2, 2, (500, 3))
    ctx = points_context(p[:, :2], p)
    exp = {"linear": np.clip(p[:, 0], 0, 1),
           "radial": np.clip(np.hypot(p[:, 0], p[:, 1]), 0, 1),
           "spherical": np.clip(np.linalg.norm(p, axis=1), 0, 1),
           "angular": np.arctan2(p[:, 1], p[:, 0]) / (2 * np.pi) + 0.5}
    for kind, ref in exp.items():
        assert np.abs(run("gradient", ctx, kind=kind)["value"] - ref).max() < 1e-6, kind
    rep = run("gradient", ctx, repeat="repeat", scale=3.0)["value"]
    assert np.abs(rep - (3 * p[:, 0] - np.floor(3 * p[:, 0]))).max() < 1e-5
    mir = run("gradient", ctx, repeat="mirror")["value"]
    assert np.abs(mir - (1 - np.abs(1 - np.mod(p[:, 0], 2.0)))).max() < 1e-6
    fctx, a, _ = footprint_ctx(40, 8, 0.05, 0.8)
    w = np.maximum(a, _)
    got = run("gradient", fctx, repeat="repeat", scale=1.0)["value"]
    s = (np.arange(4000) + 0.5) / 4000 - 0.5
    ref = [np.mean((x + s * wi) - np.floor(x + s * wi)) for x, wi in
           zip(fctx.p[:, 0], w, strict=True)]
    assert np.abs(got - np.array(ref)).max() < 1e-3
