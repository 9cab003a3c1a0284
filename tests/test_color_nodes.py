"""hsv_adjust against Python's colorsys (float64, one colour at a time) as the oracle."""

import colorsys

import numpy as np
import pytest

import texgraph
from texgraph.core.context import points_context

COLORS = np.random.default_rng(7).random((400, 3)) ** 2
EDGE = np.array([[0, 0, 0], [1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0],
                 [0.5, 0.5, 0.5], [2.0, 1.0, 0.5], [0.2, 0.2, 0.0]], np.float64)


def _graph(hue, saturation, value, color):
    return {"texgraph": 1, "nodes": {"c": {"type": "constant", "params": {"color": color}},
                                     "h": {"type": "hsv_adjust", "inputs": {"color": "c.color"},
                                           "params": {"hue": hue, "saturation": saturation,
                                                      "value": value}}},
            "outputs": {"emission": "h"}}


def _oracle(rgb, hue, saturation, value):
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    return colorsys.hsv_to_rgb((h + hue / 360.0) % 1.0, min(1.0, s * saturation), v * value)


@pytest.mark.parametrize("hue,saturation,value", [(0, 1, 1), (120, 1, 1), (-45, 0.5, 1.5),
                                                  (400, 2.0, 0.25), (180, 0, 1)])
def test_matches_colorsys(hue, saturation, value):
    from texgraph.nodes.color_nodes import hsv_to_rgb, rgb_to_hsv

    rgb = np.concatenate([COLORS, EDGE])
    for i, c in enumerate(rgb[:60]):
        g = texgraph.load(_graph(hue, saturation, value, [float(x) for x in c]))
        ctx = points_context(np.zeros((1, 2)), np.zeros((1, 3)))
        out, _ = texgraph.evaluate(g, ctx, ["emission"])
        np.testing.assert_allclose(out["emission"][0], _oracle(c, hue, saturation, value),
                                   atol=2e-6, err_msg=f"colour {i}: {c}")
    hsv = rgb_to_hsv(rgb)
    hsv[:, 0] += hue / 360.0
    hsv[:, 1] = np.clip(hsv[:, 1] * saturation, 0, 1)
    hsv[:, 2] *= value
    want = np.array([_oracle(c, hue, saturation, value) for c in rgb])
    np.testing.assert_allclose(hsv_to_rgb(hsv), want, atol=1e-12)


def test_identity_and_degenerate_inputs():
    g = texgraph.load(_graph(0, 1, 1, [0.3, 0.6, 0.9]))
    out = texgraph.bake(g, 4, 4)["emission"]
    np.testing.assert_allclose(out, np.broadcast_to([0.3, 0.6, 0.9], out.shape), atol=1e-6)
    g = texgraph.load(_graph(90, 3, 2, [0.0, 0.0, 0.0]))
    assert not texgraph.bake(g, 2, 2)["emission"].any()  # black stays black, no NaN
    with pytest.raises(texgraph.GraphError, match="node 'h': params.saturation"):
        texgraph.load(_graph(0, -1, 1, [0.5, 0.5, 0.5]))
