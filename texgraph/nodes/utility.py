"""Utility nodes: constants, coordinates, time, math, ramps, channel plumbing, transforms.

These are whole-array numpy operations or one-pass kernels (kernels/pointwise: math, remap,
colour ramp); no per-sample Python. Their outputs follow the
socket conventions of texgraph.core.spec (float (N,) float32, color (N, 3) float32, vector (N, 3)
float64).
"""

from __future__ import annotations

import numpy as np

from texgraph.core.channels import LUMA
from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register
from texgraph.kernels import pointwise as kpw
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.kernels.parallel import run
from texgraph.nodes.transform import TRANSFORM_PARAMS, apply_transform

F32 = np.float32
BIG = 1e30


_RAMP_MODES = ("linear", "constant", "smooth")


def _flat(x) -> np.ndarray:
    """A float input as the kernels take it: contiguous (N,) float32 (read-only is fine)."""
    return ro(np.ascontiguousarray(x, F32).reshape(-1))


def _f(x) -> np.ndarray:
    return np.asarray(x, F32)


def _const(ctx, inputs, params):
    n = ctx.n
    return {"value": np.full(n, params["value"], F32),
            "color": np.tile(np.asarray(params["color"], F32), (n, 1))}


register(NodeSpec(
    type="constant", doc="A uniform value: `value` (float) and `color` (linear RGB).",
    category="input", inputs=(),
    outputs=(OutputSpec(name="value", socket="float", doc="the float param"),
             OutputSpec(name="color", socket="color", doc="the colour param")),
    params=(ParamSpec(name="value", kind="float", default=0.0, doc="constant float value",
                      min=-BIG, max=BIG, soft_max=1.0),
            ParamSpec(name="color", kind="color", default=(1.0, 1.0, 1.0),
                      doc="constant colour, linear RGB", min=0.0, max=BIG)),
    fn=_const))


def _uv(ctx, inputs, params):
    uv = ctx.uv
    vec = np.zeros((ctx.n, 3))
    vec[:, :2] = uv
    return {"u": uv[:, 0].astype(F32), "v": uv[:, 1].astype(F32), "uv": vec}


register(NodeSpec(
    type="uv", doc="Texture coordinates of each sample (v points up).", category="input",
    inputs=(),
    outputs=(OutputSpec(name="u", socket="float", doc="u coordinate"),
             OutputSpec(name="v", socket="float", doc="v coordinate"),
             OutputSpec(name="uv", socket="vector", doc="(u, v, 0)")),
    params=(), fn=_uv, uses_uv=True))


def _position(ctx, inputs, params):
    p = ctx.p
    return {"p": p.copy(), "x": p[:, 0].astype(F32), "y": p[:, 1].astype(F32),
            "z": p[:, 2].astype(F32)}


register(NodeSpec(
    type="position", doc="Object-space position p of each sample (a bake uses p = (u, v, 0)).",
    category="input", inputs=(),
    outputs=(OutputSpec(name="p", socket="vector", doc="position"),
             OutputSpec(name="x", socket="float", doc="x"),
             OutputSpec(name="y", socket="float", doc="y"),
             OutputSpec(name="z", socket="float", doc="z")),
    params=(), fn=_position))


def _time(ctx, inputs, params):
    return {"t": np.full(ctx.n, ctx.time * params["speed"] + params["offset"], F32)}


# time-dependent whenever speed is non-zero (the default 1): speed ``animates``
register(NodeSpec(
    type="time", doc="Context time scaled: t = time * speed + offset.", category="input",
    inputs=(), outputs=(OutputSpec(name="t", socket="float", doc="scaled time"),),
    params=(ParamSpec(name="speed", kind="float", default=1.0, doc="time multiplier",
                      min=-1e6, max=1e6, unit="1/s", animates=True),
            ParamSpec(name="offset", kind="float", default=0.0, doc="added after scaling",
                      min=-1e9, max=1e9, unit="s", advanced=True)),
    fn=_time))


MATH_OPS = kpw.MATH_CODES  # the kernel's op codes are indices into this tuple
UNARY_OPS = ("abs", "negate", "sin", "cos", "floor", "fract", "sqrt", "exp", "log")  # read a
BINARY_OPS = tuple(op for op in MATH_OPS if op not in UNARY_OPS)  # read a and b


def math_op(op: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Float math with total, documented edge cases: divide and modulo by 0 give 0; power
    uses |a| ** b with 0 ** negative = 0; sqrt and log of values <= 0 give 0; exp clamps its
    argument to 80; fract(a) = a - floor(a); step(a, b) = 1 where b >= a (edge a);
    smoothstep ramps b over [0, a] (a <= 0 acts as a step at 0). Computed in float64; NaN
    results give 0, the rest is clamped to +-BIG (kernels/pointwise ``math_op``)."""
    a, b = _flat(a), _flat(b)
    out = np.empty(a.shape[0], F32)
    run(kpw.math_op, a.shape[0], MATH_OPS.index(op), a, b, out)
    return out


register(NodeSpec(
    type="math", doc="Float math `a op b` (unary ops use a). Division, modulo, power, sqrt and "
                     "log are total: see `op`.",
    category="math",
    inputs=(InputSpec(name="a", socket="float", default=0.0, doc="first operand"),
            InputSpec(name="b", socket="float", default=0.0,
                      doc="second operand (unary ops ignore it)",
                      active_if=(("op", "in", BINARY_OPS),))),
    outputs=(OutputSpec(name="value", socket="float", doc="result"),),
    params=(ParamSpec(name="op", kind="enum", default="add",
                      doc="the operation; divide/modulo by 0 give 0, power is |a|^b, sqrt/log "
                          "of values <= 0 give 0, exp clamps at e^80", choices=MATH_OPS),),
    fn=lambda ctx, inputs, params: {"value": math_op(params["op"], inputs["a"], inputs["b"])}))


def _clamp(ctx, inputs, params):
    lo, hi = params["min"], params["max"]
    if lo > hi:
        lo, hi = hi, lo
    return {"value": np.clip(inputs["value"], lo, hi).astype(F32, copy=False)}


register(NodeSpec(
    type="clamp", doc="Clamp a float to [min, max] (swapped if min > max).", category="math",
    inputs=(InputSpec(name="value", socket="float", default=0.0, doc="value to clamp"),),
    outputs=(OutputSpec(name="value", socket="float", doc="clamped value"),),
    params=(ParamSpec(name="min", kind="float", default=0.0, doc="lower bound", min=-BIG,
                      max=BIG, soft_max=1.0),
            ParamSpec(name="max", kind="float", default=1.0, doc="upper bound", min=-BIG,
                      max=BIG, soft_max=1.0)),
    fn=_clamp))


def remap(x, in_min, in_max, out_min, out_max, gamma, clamp):
    """Levels: t = (x - in_min) / (in_max - in_min) (a step at in_min when the range is
    empty), optionally clamped to [0, 1], then t ** (1 / gamma) on |t| keeping the sign, then
    out_min + t * (out_max - out_min); in float64, NaN -> 0, clamped to +-BIG."""
    x = _flat(x)
    out = np.empty(x.shape[0], F32)
    run(kpw.remap, x.shape[0], x, float(in_min), float(in_max), float(out_min),
        float(out_max), float(gamma), bool(clamp), out)
    return out


register(NodeSpec(
    type="remap", doc="Levels: map [in_min, in_max] to [out_min, out_max] with a gamma.",
    category="math",
    inputs=(InputSpec(name="value", socket="float", default=0.0, doc="value to remap"),),
    outputs=(OutputSpec(name="value", socket="float", doc="remapped value"),),
    params=(ParamSpec(name="in_min", kind="float", default=-1.0,
                      doc="input value mapped to out_min", min=-BIG, max=BIG, soft_max=1.0),
            ParamSpec(name="in_max", kind="float", default=1.0,
                      doc="input value mapped to out_max", min=-BIG, max=BIG, soft_max=1.0),
            ParamSpec(name="out_min", kind="float", default=0.0, doc="output for in_min",
                      min=-BIG, max=BIG, soft_max=1.0),
            ParamSpec(name="out_max", kind="float", default=1.0, doc="output for in_max",
                      min=-BIG, max=BIG, soft_max=1.0),
            ParamSpec(name="gamma", kind="float", default=1.0,
                      doc="midtone gamma (>1 brightens)", min=0.01, max=100.0, soft_max=4.0),
            ParamSpec(name="clamp", kind="bool", default=True,
                      doc="clamp to the output range")),
    fn=lambda ctx, inputs, params: {"value": remap(
        inputs["value"], params["in_min"], params["in_max"], params["out_min"],
        params["out_max"], params["gamma"], params["clamp"])}))


register(NodeSpec(
    type="invert", doc="1 - x, for a float (`value`) and for a colour (`color`).",
    category="math",
    inputs=(InputSpec(name="value", socket="float", default=0.0, doc="float to invert"),
            InputSpec(name="color", socket="color", default=0.0, doc="colour to invert")),
    outputs=(OutputSpec(name="value", socket="float", doc="1 - value"),
             OutputSpec(name="color", socket="color", doc="1 - color per channel")),
    params=(),
    fn=lambda ctx, inputs, params: {"value": (1.0 - inputs["value"]).astype(F32, copy=False),
                                 "color": (1.0 - inputs["color"]).astype(F32, copy=False)}))


def _mix(ctx, inputs, params):
    f = inputs["factor"]
    if params["clamp_factor"]:
        f = np.clip(f, 0.0, 1.0)
    a, b = inputs["a"], inputs["b"]
    return {"color": (a + f[:, None] * (b - a)).astype(F32, copy=False)}


register(NodeSpec(
    type="mix", doc="Linear interpolation a + factor * (b - a).", category="color",
    inputs=(InputSpec(name="a", socket="color", default=0.0, doc="colour at factor 0"),
            InputSpec(name="b", socket="color", default=1.0, doc="colour at factor 1"),
            InputSpec(name="factor", socket="float", default=0.5, doc="interpolation factor")),
    outputs=(OutputSpec(name="color", socket="color", doc="mixed colour"),),
    params=(ParamSpec(name="clamp_factor", kind="bool", default=True,
                      doc="clamp factor to [0, 1]"),),
    fn=_mix))


def color_ramp(t: np.ndarray, stops, interpolation: str) -> tuple[np.ndarray, np.ndarray]:
    """(colour (N, 3), its luminance (N,)) at t from sorted stops. Below the first / above
    the last stop the end colours hold. ``linear`` interpolates, ``constant`` holds the colour
    of the stop at or below t, ``smooth`` uses a smoothstep between neighbouring stops. NaN t
    takes the first colour."""
    t = _flat(t)
    n = t.shape[0]
    if len(stops) == 1:
        c = np.tile(np.asarray(stops[0][1], F32), (n, 1))
        return c, (c @ LUMA).astype(F32, copy=False)
    pos = np.array([s[0] for s in stops], np.float64)
    col = np.array([s[1] for s in stops], np.float64)
    color, value = np.empty((n, 3), F32), np.empty(n, F32)
    run(kpw.color_ramp, n, t, ro(pos), ro(col), _RAMP_MODES.index(interpolation), ro(LUMA),
        color, value)
    return color, value


def _ramp(ctx, inputs, params):
    c, v = color_ramp(inputs["t"], params["stops"], params["interpolation"])
    return {"color": c, "value": v}


register(NodeSpec(
    type="color_ramp", doc="Map a float to a colour through sorted stops.", category="color",
    inputs=(InputSpec(name="t", socket="float", default=0.0,
                      doc="position along the ramp (0..1)"),),
    outputs=(OutputSpec(name="color", socket="color", doc="ramp colour"),
             OutputSpec(name="value", socket="float", doc="luminance of the ramp colour")),
    params=(ParamSpec(name="stops", kind="stops",
                      default=[[0.0, [0.0, 0.0, 0.0]], [1.0, [1.0, 1.0, 1.0]]],
                      doc="[[position 0..1, [r, g, b]], ...] in linear RGB; sorted by position"),
            ParamSpec(name="interpolation", kind="enum", default="linear", doc="between stops",
                      choices=("linear", "constant", "smooth"))),
    fn=_ramp))


def _combine(ctx, inputs, params):
    c = np.stack([inputs["r"], inputs["g"], inputs["b"]], axis=1)
    return {"color": c.astype(F32, copy=False), "vector": c.astype(np.float64)}


register(NodeSpec(
    type="combine", doc="Build a colour / vector from three floats.", category="convert",
    inputs=(InputSpec(name="r", socket="float", default=0.0, doc="first component"),
            InputSpec(name="g", socket="float", default=0.0, doc="second component"),
            InputSpec(name="b", socket="float", default=0.0, doc="third component")),
    outputs=(OutputSpec(name="color", socket="color", doc="(r, g, b)"),
             OutputSpec(name="vector", socket="vector", doc="(r, g, b) as a vector")),
    params=(), fn=_combine))


def _separate(ctx, inputs, params):
    c, v = inputs["color"], inputs["vector"]
    return {"r": c[:, 0].copy(), "g": c[:, 1].copy(), "b": c[:, 2].copy(),
            "x": v[:, 0].astype(F32), "y": v[:, 1].astype(F32), "z": v[:, 2].astype(F32)}


register(NodeSpec(
    type="separate", doc="Split a colour into r, g, b and a vector into x, y, z.",
    category="convert",
    inputs=(InputSpec(name="color", socket="color", default=0.0, doc="colour to split"),
            InputSpec(name="vector", socket="vector", default=0.0, doc="vector to split")),
    outputs=tuple(OutputSpec(name=name, socket="float", doc=doc) for name, doc in (
        ("r", "red"), ("g", "green"), ("b", "blue"), ("x", "x"), ("y", "y"), ("z", "z"))),
    params=(), fn=_separate))


def _transform(ctx, inputs, params):
    p = ctx.p if inputs["p"] is None else inputs["p"]
    return {"p": apply_transform(p, params)}


register(NodeSpec(
    type="transform", doc="Transform 3-D coordinates: p' = R(rotation) (p * scale) + offset.",
    category="vector",
    inputs=(InputSpec(name="p", socket="vector", default=None,
                      doc="coordinates (default: the context position)"),),
    outputs=(OutputSpec(name="p", socket="vector", doc="transformed coordinates"),),
    params=TRANSFORM_PARAMS, fn=_transform))
