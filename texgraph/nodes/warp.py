"""``domain_warp``: displace coordinates by vector-valued fBm, p' = p + amplitude * F(p).

F = (fbm(q; seed), fbm(q; seed + 1), fbm(q; seed + 2)) with q = p * scale (and w = time *
speed for the 4-D variant), so each component is an independent fBm field. Feeding the warped
p into another procedural node bends its pattern (marble swirls, wood figure, cloud wisps).
Its octaves, lacunarity, gain, seed and speed are the shared declarations of
texgraph.nodes.params (speed in noise cells per second); its work per sample is its octaves.

amplitude 0 or octaves 0 returns p unchanged, so every other param declares
``active_if`` both non-zero (texgraph.core.conditions); gain also needs octaves > 1 (octave 0 has
amplitude 1). lacunarity is not marked for octaves <= 1: the footprint fade of octave 0 is
counted in lacunarity steps.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register, when
from texgraph.core.values import SEED_MAX
from texgraph.kernels import gradient_noise as kn
from texgraph.nodes.noise_nodes import fractal, scaled_footprint
from texgraph.nodes.params import GAIN, LACUNARITY, OCTAVES, SEED, SPEED, octave_cost

_IDENT = np.hstack([np.eye(3), np.zeros((3, 1))])  # [I | 0]: q = scale * p in the kernel
_AMP, _OCT = ("amplitude", "!=", 0.0), ("octaves", ">", 0.0)


def _warp(ctx, inputs, params):
    p = ctx.p if inputs["p"] is None else inputs["p"]
    out = p.copy()
    amp = params["amplitude"]
    if amp == 0.0 or params["octaves"] == 0.0:
        return {"p": out}
    scale = params["scale"]
    pts, xf, fw = np.ascontiguousarray(p, np.float64), scale * _IDENT, scaled_footprint(ctx, scale)
    for k in range(3):
        local = dict(params, seed=(params["seed"] + k) % (SEED_MAX + 1))
        f = fractal(ctx, pts, xf, fw, local, kn.FBM, params["octaves"], params["lacunarity"],
                    params["gain"])
        out[:, k] += amp * f.astype(np.float64)
    return {"p": out}


register(NodeSpec(
    type="domain_warp",
    doc="Displace coordinates by vector fBm: p + amplitude * fbm3(p * scale) per axis "
        "(independent seeds). Feed the result into another node's `p`.",
    category="vector",
    inputs=(InputSpec(name="p", socket="vector", default=None,
                      doc="coordinates to warp (default: the context position)"),),
    outputs=(OutputSpec(name="p", socket="vector", doc="warped coordinates"),),
    params=(
        ParamSpec(name="amplitude", kind="float", default=0.25, doc="displacement size",
                  min=-1e6, max=1e6, soft_max=2.0, unit="unit", active_if=(_OCT,)),
        ParamSpec(name="scale", kind="float", default=2.0, doc="frequency of the warp noise",
                  min=0.0, max=1e6, soft_max=20.0, unit="1/unit", active_if=(_AMP, _OCT)),
        dataclasses.replace(OCTAVES, default=3.0, active_if=(_AMP,)),
        *when((LACUNARITY,), _AMP, _OCT),
        *when((GAIN,), _AMP, ("octaves", ">", 1.0)),
        *when((SEED, SPEED), _AMP, _OCT)),
    fn=_warp, cost=octave_cost))
