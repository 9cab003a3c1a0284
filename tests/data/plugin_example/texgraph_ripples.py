"""texgraph-ripples: the node type ``ripples``, shipped outside texgraph as a plugin.

Importing this module registers the node; texgraph imports it through the entry point in
pyproject.toml (group ``texgraph.nodes``). The pattern, for the distance r of the point
(p.x, p.y) from ``center`` and the phase s = speed * time:

    value = 0.5 + 0.5 * sum_k decay**(k-1) cos(2 pi k (frequency r - s)) / sum_k decay**(k-1)

for k = 1 .. harmonics: rings ``1 / frequency`` apart that travel outwards at ``speed``
rings per second. A bake has p = (u, v, 0), so the rings are centred on ``center`` in uv.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph import InputSpec, NodeSpec, OutputSpec, ParamSpec, register_node


@njit(cache=True, nogil=True)
def ripples_kernel(p, cx, cy, frequency, harmonics, decay, phase, out):
    """The pattern at each point of p (N, 3) float64 into out (N,) float32."""
    total = 0.0
    weight = 1.0
    for _ in range(harmonics):
        total += weight
        weight *= decay
    for i in range(p.shape[0]):
        r = math.hypot(p[i, 0] - cx, p[i, 1] - cy)
        s = 0.0
        weight = 1.0
        for k in range(1, harmonics + 1):
            s += weight * math.cos(2.0 * math.pi * k * (frequency * r - phase))
            weight *= decay
        out[i] = 0.5 + 0.5 * s / total


def ripples(ctx, inputs, params):
    """The adapter: validated params and converted inputs in, one array per output out."""
    p = ctx.p if inputs["p"] is None else inputs["p"]
    out = np.empty(ctx.n, np.float32)
    cx, cy, _ = params["center"]
    ripples_kernel(np.ascontiguousarray(p, np.float64), cx, cy, params["frequency"],
                   params["harmonics"], params["decay"], params["speed"] * ctx.time, out)
    return {"value": out}


register_node(NodeSpec(
    type="ripples", category="pattern",
    doc="Concentric rings around a centre, travelling outwards when animated.",
    inputs=(InputSpec(name="p", socket="vector", default=None,
                      doc="position (unconnected: the context position)"),),
    outputs=(OutputSpec(name="value", socket="float", doc="ripple height in [0, 1]"),),
    params=(
        ParamSpec(name="frequency", kind="float", default=8.0, min=0.0, max=1000.0,
                  soft_max=64.0, unit="rings/unit", doc="rings per unit of distance"),
        ParamSpec(name="harmonics", kind="int", default=3, min=1, max=64, unit="harmonics",
                  limit="max_octaves", doc="cosines summed (each one costs a pass)"),
        ParamSpec(name="decay", kind="float", default=0.5, min=0.0, max=1.0,
                  active_if=(("harmonics", ">", 1),),
                  doc="amplitude ratio from one harmonic to the next"),
        ParamSpec(name="speed", kind="float", default=0.0, min=-100.0, max=100.0,
                  unit="rings/s", animates=True, doc="outward speed (0: static)"),
        ParamSpec(name="center", kind="vector", default=(0.5, 0.5, 0.0), min=-1e6, max=1e6,
                  advanced=True, doc="centre of the rings (x, y; z is ignored)"),
    ),
    fn=ripples,
    cost=lambda params: float(params["harmonics"]),
))
