"""Utility nodes against independent pure-Python float64 references."""

import math

import numpy as np
import pytest

import texgraph
from texgraph.core.context import grid_context, points_context
from texgraph.core.engine import Engine
from texgraph.nodes.utility import MATH_OPS


def node_outputs(node, ctx=None, extra=None):
    nodes = {"n": node}
    nodes.update(extra or {})
    g = texgraph.load({"texgraph": 1, "nodes": nodes})
    return Engine().evaluate_node(g, "n", ctx or grid_context(8, 8))[0]


A = [-2.0, -0.5, 0.0, 0.0, 0.3, 1.0, 2.5, 7.0]
B = [0.0, 2.0, 0.0, -1.0, 0.5, 0.0, -2.0, 3.0]


def ref_math(op, a, b):
    if op == "add":
        return a + b
    if op == "subtract":
        return a - b
    if op == "multiply":
        return a * b
    if op == "divide":
        return a / b if b != 0 else 0.0
    if op == "power":
        return 0.0 if (a == 0 and b < 0) else abs(a) ** b
    if op == "minimum":
        return min(a, b)
    if op == "maximum":
        return max(a, b)
    if op == "abs":
        return abs(a)
    if op == "negate":
        return -a
    if op == "sin":
        return math.sin(a)
    if op == "cos":
        return math.cos(a)
    if op == "floor":
        return math.floor(a)
    if op == "fract":
        return a - math.floor(a)
    if op == "modulo":
        return math.fmod(a, b) if b != 0 else 0.0
    if op == "sqrt":
        return math.sqrt(a) if a > 0 else 0.0
    if op == "exp":
        return math.exp(min(a, 80.0))
    if op == "log":
        return math.log(a) if a > 0 else 0.0
    if op == "step":
        return 1.0 if b >= a else 0.0
    if op == "smoothstep":
        if a <= 0:
            return 1.0 if b >= 0 else 0.0
        x = min(max(b / a, 0.0), 1.0)
        return x * x * (3 - 2 * x)
    raise AssertionError(op)


def _ab_nodes(op):
    ctx = points_context(np.array([[a, b] for a, b in zip(A, B, strict=True)]),
                         np.zeros((len(A), 3)))
    extra = {"uv": {"type": "uv"}}
    return node_outputs({"type": "math", "inputs": {"a": "uv.u", "b": "uv.v"},
                         "params": {"op": op}}, ctx, extra)["value"]


@pytest.mark.parametrize("op", MATH_OPS)
def test_math_ops_match_reference_including_edges(op):
    got = _ab_nodes(op)
    want = [ref_math(op, a, b) for a, b in zip(A, B, strict=True)]
    np.testing.assert_allclose(got, np.float32(want), rtol=1e-6, atol=1e-6)


def test_math_overflow_is_clamped_finite():
    ctx = points_context(np.array([[1e30, 1e30], [-1e30, 3.0]]), np.zeros((2, 3)))
    out = node_outputs({"type": "math", "inputs": {"a": "uv.u", "b": "uv.v"},
                        "params": {"op": "multiply"}}, ctx, {"uv": {"type": "uv"}})["value"]
    assert np.isfinite(out).all() and out[0] == np.float32(1e30)


def ref_ramp(t, stops, mode):
    stops = sorted(stops, key=lambda s: s[0])
    if t <= stops[0][0]:
        return stops[0][1]
    if t >= stops[-1][0]:
        return stops[-1][1]
    for (p0, c0), (p1, c1) in zip(stops, stops[1:], strict=False):
        if p0 <= t < p1:
            f = (t - p0) / (p1 - p0)
            if mode == "constant":
                f = 0.0
            elif mode == "smooth":
                f = f * f * (3 - 2 * f)
            return [c0[k] + f * (c1[k] - c0[k]) for k in range(3)]
    return stops[-1][1]


@pytest.mark.parametrize("mode", ["linear", "constant", "smooth"])
def test_color_ramp_matches_reference(mode):
    stops = [[0.8, [0.0, 0.0, 1.0]], [0.2, [1.0, 0.0, 0.0]], [0.5, [0.0, 1.0, 0.0]]]
    ts = np.array([-0.5, 0.0, 0.2, 0.3, 0.49, 0.5, 0.65, 0.8, 0.9, 1.5])
    ctx = points_context(np.stack([ts, ts], 1), np.zeros((len(ts), 3)))
    out = node_outputs({"type": "color_ramp", "inputs": {"t": "uv.u"},
                        "params": {"stops": stops, "interpolation": mode}}, ctx,
                       {"uv": {"type": "uv"}})
    want = np.array([ref_ramp(t, stops, mode) for t in ts])
    np.testing.assert_allclose(out["color"], want, atol=1e-6)
    np.testing.assert_allclose(out["value"], want @ [0.2126, 0.7152, 0.0722], atol=1e-6)


def test_remap_levels_and_degenerate_range():
    ctx = points_context(np.array([[-1.0, 0], [0.0, 0], [0.5, 0], [2.0, 0]]), np.zeros((4, 3)))
    out = node_outputs({"type": "remap", "inputs": {"value": "uv.u"},
                        "params": {"in_min": 0.0, "in_max": 1.0, "out_min": 10.0,
                                   "out_max": 20.0, "gamma": 2.0, "clamp": True}},
                       ctx, {"uv": {"type": "uv"}})["value"]
    want = [10.0, 10.0, 10 + 10 * 0.5 ** 0.5, 20.0]
    np.testing.assert_allclose(out, want, rtol=1e-6)
    out = node_outputs({"type": "remap", "inputs": {"value": "uv.u"},
                        "params": {"in_min": 0.5, "in_max": 0.5}}, ctx,
                       {"uv": {"type": "uv"}})["value"]
    np.testing.assert_array_equal(out, [0, 0, 1, 1])


def test_transform_rotation_order_and_offset():
    p = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1e7 + 0.25, -3.0, 2.0]])
    ctx = points_context(np.zeros((3, 2)), p)
    out = node_outputs({"type": "transform", "params": {"scale": 2.0, "rotation": [90, 0, 90],
                                                        "offset": [1, 2, 3]}}, ctx)["p"]
    # x first: (1,0,0) stays; then z by 90: (1,0,0) -> (0,1,0).
    def ref(v):
        x, y, z = (2 * c for c in v)
        y, z = -z, y  # rotate 90 about x
        x, y = -y, x  # rotate 90 about z
        return [x + 1, y + 2, z + 3]
    np.testing.assert_allclose(out, [ref(v) for v in p], atol=1e-6)
    assert out.dtype == np.float64


def test_combine_separate_mix_invert_clamp_constant():
    out = node_outputs({"type": "combine", "inputs": {"r": 0.1, "g": 0.2, "b": 0.3}})
    np.testing.assert_allclose(out["color"][0], [0.1, 0.2, 0.3], rtol=1e-6)
    out = node_outputs({"type": "separate", "inputs": {"color": [0.1, 0.2, 0.3],
                                                       "vector": [4, 5, 6]}})
    assert (out["g"][0], out["z"][0]) == (np.float32(0.2), np.float32(6))
    out = node_outputs({"type": "mix", "inputs": {"a": [0, 0, 0], "b": [1, 2, 3],
                                                  "factor": 0.25}})
    np.testing.assert_allclose(out["color"][0], [0.25, 0.5, 0.75])
    out = node_outputs({"type": "mix", "inputs": {"b": 1, "factor": 3.0}})
    np.testing.assert_allclose(out["color"][0], [1, 1, 1])  # factor clamped by default
    out = node_outputs({"type": "invert", "inputs": {"value": 0.25, "color": [0, 0.5, 2]}})
    assert out["value"][0] == 0.75
    np.testing.assert_allclose(out["color"][0], [1, 0.5, -1])
    out = node_outputs({"type": "clamp", "inputs": {"value": 5.0},
                        "params": {"min": 2.0, "max": -1.0}})
    assert out["value"][0] == 2.0
    out = node_outputs({"type": "constant", "params": {"value": 3.5, "color": [1, 2, 3]}})
    assert out["value"][0] == 3.5 and list(out["color"][0]) == [1, 2, 3]


def test_uv_position_time_nodes():
    ctx = grid_context(4, 2, time=3.0)
    out = node_outputs({"type": "uv"}, ctx)
    np.testing.assert_allclose(out["u"][:4], (np.arange(4) + 0.5) / 4)
    np.testing.assert_allclose(out["v"][[0, 4]], [0.75, 0.25])
    out = node_outputs({"type": "position"}, ctx)
    np.testing.assert_allclose(out["p"][:, :2], ctx.uv)
    out = node_outputs({"type": "time", "params": {"speed": 2.0, "offset": 1.0}}, ctx)
    assert out["t"][0] == 7.0


def test_domain_warp_adds_independent_fbm_per_axis():
    from texgraph import noise

    p = np.random.default_rng(3).uniform(-5, 5, (64, 3))
    ctx = points_context(np.zeros((64, 2)), p)
    out = node_outputs({"type": "domain_warp", "params": {"amplitude": 0.5, "scale": 3.0,
                                                          "octaves": 2.5, "seed": 7}}, ctx)["p"]
    for k in range(3):
        f = noise.fbm3(p * 3.0, octaves=2.5, seed=7 + k, precision="double")
        np.testing.assert_allclose(out[:, k], p[:, k] + 0.5 * f, atol=5e-6)
    assert not np.allclose(out[:, 0] - p[:, 0], out[:, 1] - p[:, 1])  # independent axes
    same = node_outputs({"type": "domain_warp", "params": {"amplitude": 0.0}}, ctx)["p"]
    np.testing.assert_array_equal(same, p)
