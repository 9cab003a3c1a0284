"""Band-limited fractal noise against point sampling on a small receding plane (issue 17
section 4), against a supersampled reference computed here: the same node point-sampled
(antialias off) with 8 x 8 stratified-jittered rays per pixel, averaged. RMSE over pixels
fully covered in both images.

The issue's goal is auto >= 2x closer than off; the tap rule (kernels/fractal_taps.py)
reaches it here with room: measured off/auto 3.48, 3.90, 2.90, 3.94 (the isotropic fade
before it: 1.54, 1.48, 1.32, 1.36). The test holds the goal itself, not the measured values.
"""

from __future__ import annotations

import numpy as np
import pytest

import texgraph
from texgraph.core.engine import Engine

PLANE = {"geometry": "plane", "camera": {"position": [0.0, -1.7, 0.5],
                                         "target": [0.0, 0.6, 0.0], "fov": 40.0},
         "lights": [], "background": 0.0}
SIZE, REF_SS = (64, 48), 8
PARAMS = {"scale": 4.0, "octaves": 10.0}
MARGIN = {"fbm": 2.0, "turbulence": 2.0, "ridged": 2.0, "marble": 2.0}  # issue 17 section 4


def graph(t, aa):
    nodes = {"n": {"type": t, "params": dict(PARAMS, antialias=aa)}}
    out = "n"
    if t == "fbm":
        nodes["r"] = {"type": "remap", "inputs": {"value": "n"},
                      "params": {"in_min": -2.0, "in_max": 2.0, "clamp": False}}
        out = "r"
    return texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": {"emission": out}})


def _ratio(t):
    """off RMSE / auto RMSE against the supersampled point-sampled reference."""
    def render(g, ss=1):
        return texgraph.render(g, PLANE, *SIZE, supersample=ss, output="linear",
                               engine=Engine()).astype(np.float64)
    ref = render(graph(t, "off"), REF_SS)
    errs = {}
    for aa in ("auto", "off"):
        img = render(graph(t, aa))
        m = (img[..., 3] >= 1.0) & (ref[..., 3] >= 1.0)
        assert m.sum() > 1000
        errs[aa] = float(np.sqrt(np.mean((img[..., :3] - ref[..., :3])[m] ** 2)))
    return errs["off"] / errs["auto"]


@pytest.mark.parametrize("t", list(MARGIN))
def test_band_limited_is_closer_than_point_sampling_by_the_measured_margin(t):
    assert _ratio(t) >= MARGIN[t]

