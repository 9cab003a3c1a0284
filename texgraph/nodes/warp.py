"""``domain_warp``: displace coordinates by vector-valued fBm, p' = p + amplitude * F(p).

F = (fbm(q; seed), fbm(q; seed + 1), fbm(q; seed + 2)) with q = p * scale (and w = time *
speed for the 4-D variant), so each component is an independent fBm field. Feeding the warped
p into another procedural node bends its pattern (marble swirls, wood figure, cloud wisps).

amplitude 0 or octaves 0 returns p unchanged, so every other param declares
``active_if`` both non-zero (texgraph.conditions); gain also needs octaves > 1 (octave 0 has
amplitude 1). lacunarity is not marked for octaves <= 1: the footprint fade of octave 0 is
counted in lacunarity steps.
"""

from __future__ import annotations

import numpy as np

from .. import noise
from ..kernels import noise as kn
from ..spec import InputSpec as I
from ..spec import NodeSpec, register
from ..spec import OutputSpec as O
from ..spec import ParamSpec as P
from ..values import SEED_MAX
from .procedural import fractal, scaled_footprint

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
    "domain_warp", "Displace coordinates by vector fBm: p + amplitude * fbm3(p * scale) per "
    "axis (independent seeds). Feed the result into another node's `p`.", "vector",
    (I("p", "vector", None, "coordinates to warp (default: the context position)"),),
    (O("p", "vector", "warped coordinates"),),
    (P("amplitude", "float", 0.25, "displacement size", -1e6, 1e6, soft_max=2.0, unit="unit",
       active_if=(_OCT,)),
     P("scale", "float", 2.0, "frequency of the warp noise", 0.0, 1e6, soft_max=20.0,
       unit="1/unit", active_if=(_AMP, _OCT)),
     P("octaves", "float", 3.0, "fBm octaves (fractional blends the last)", 0.0,
       float(noise.MAX_OCTAVES), unit="octaves", active_if=(_AMP,)),
     P("lacunarity", "float", 2.0, "frequency ratio between octaves", 1.01, 8.0,
       active_if=(_AMP, _OCT)),
     P("gain", "float", 0.5, "amplitude ratio between octaves", 0.0, 1.0,
       active_if=(_AMP, ("octaves", ">", 1.0))),
     P("seed", "seed", 0, "noise permutation", active_if=(_AMP, _OCT)),
     P("speed", "float", 0.0, "animation speed through 4-D noise (0: static)", -1e3, 1e3,
       soft_max=2.0, unit="1/s", active_if=(_AMP, _OCT))),
    _warp, time_dependent=lambda params: params["speed"] != 0.0))
