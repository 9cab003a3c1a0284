"""Utility nodes: constants, coordinates, time, math, ramps, channel plumbing, transforms.

These are whole-array numpy operations (no per-sample Python); their outputs follow the
socket conventions of texgraph.spec (float (N,) float32, color (N, 3) float32, vector (N, 3)
float64).
"""

from __future__ import annotations

import numpy as np

from ..channels import LUMA
from ..spec import InputSpec as I
from ..spec import NodeSpec, register
from ..spec import OutputSpec as O
from ..spec import ParamSpec as P
from .transform import TRANSFORM_PARAMS, apply_transform

F32 = np.float32
BIG = 1e30


def _f(x) -> np.ndarray:
    return np.asarray(x, F32)


def _const(ctx, inputs, params):
    n = ctx.n
    return {"value": np.full(n, params["value"], F32),
            "color": np.tile(np.asarray(params["color"], F32), (n, 1))}


register(NodeSpec(
    "constant", "A uniform value: `value` (float) and `color` (linear RGB).", "input",
    (), (O("value", "float", "the float param"), O("color", "color", "the colour param")),
    (P("value", "float", 0.0, "constant float value", -BIG, BIG, soft_max=1.0),
     P("color", "color", (1.0, 1.0, 1.0), "constant colour, linear RGB", 0.0, BIG)),
    _const))


def _uv(ctx, inputs, params):
    uv = ctx.uv
    vec = np.zeros((ctx.n, 3))
    vec[:, :2] = uv
    return {"u": uv[:, 0].astype(F32), "v": uv[:, 1].astype(F32), "uv": vec}


register(NodeSpec(
    "uv", "Texture coordinates of each sample (v points up).", "input", (),
    (O("u", "float", "u coordinate"), O("v", "float", "v coordinate"),
     O("uv", "vector", "(u, v, 0)")), (), _uv))


def _position(ctx, inputs, params):
    p = ctx.p
    return {"p": p.copy(), "x": p[:, 0].astype(F32), "y": p[:, 1].astype(F32),
            "z": p[:, 2].astype(F32)}


register(NodeSpec(
    "position", "Object-space position p of each sample (a bake uses p = (u, v, 0)).", "input",
    (), (O("p", "vector", "position"), O("x", "float", "x"), O("y", "float", "y"),
         O("z", "float", "z")), (), _position))


def _time(ctx, inputs, params):
    return {"t": np.full(ctx.n, ctx.time * params["speed"] + params["offset"], F32)}


register(NodeSpec(
    "time", "Context time scaled: t = time * speed + offset.", "input", (),
    (O("t", "float", "scaled time"),),
    (P("speed", "float", 1.0, "time multiplier", -1e6, 1e6, unit="1/s"),
     P("offset", "float", 0.0, "added after scaling", -1e9, 1e9, unit="s")),
    _time, time_dependent=lambda params: params["speed"] != 0.0))


MATH_OPS = ("add", "subtract", "multiply", "divide", "power", "minimum", "maximum", "abs",
            "negate", "sin", "cos", "floor", "fract", "modulo", "sqrt", "exp", "log", "step",
            "smoothstep")
UNARY_OPS = ("abs", "negate", "sin", "cos", "floor", "fract", "sqrt", "exp", "log")  # read a
BINARY_OPS = tuple(op for op in MATH_OPS if op not in UNARY_OPS)  # read a and b


def math_op(op: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Float math with total, documented edge cases: divide and modulo by 0 give 0; power
    uses |a| ** b with 0 ** negative = 0; sqrt and log of values <= 0 give 0; exp clamps its
    argument to 80; fract(a) = a - floor(a); step(a, b) = 1 where b >= a (edge a);
    smoothstep ramps b over [0, a] (a <= 0 acts as a step at 0)."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    with np.errstate(all="ignore"):
        if op == "add":
            r = a + b
        elif op == "subtract":
            r = a - b
        elif op == "multiply":
            r = a * b
        elif op == "divide":
            r = np.where(b != 0, a / np.where(b != 0, b, 1.0), 0.0)
        elif op == "power":
            base = np.abs(a)
            r = np.where((base == 0) & (b < 0), 0.0, np.power(base, b))
        elif op == "minimum":
            r = np.minimum(a, b)
        elif op == "maximum":
            r = np.maximum(a, b)
        elif op == "abs":
            r = np.abs(a)
        elif op == "negate":
            r = -a
        elif op == "sin":
            r = np.sin(a)
        elif op == "cos":
            r = np.cos(a)
        elif op == "floor":
            r = np.floor(a)
        elif op == "fract":
            r = a - np.floor(a)
        elif op == "modulo":
            r = np.where(b != 0, np.fmod(a, np.where(b != 0, b, 1.0)), 0.0)
        elif op == "sqrt":
            r = np.sqrt(np.maximum(a, 0.0))
        elif op == "exp":
            r = np.exp(np.minimum(a, 80.0))
        elif op == "log":
            r = np.where(a > 0, np.log(np.where(a > 0, a, 1.0)), 0.0)
        elif op == "step":
            r = (b >= a).astype(np.float64)
        elif op == "smoothstep":
            x = np.clip(b / np.where(a > 0, a, 1.0), 0.0, 1.0)
            r = np.where(a > 0, x * x * (3 - 2 * x), (b >= 0).astype(np.float64))
        else:  # unreachable: the enum is validated
            raise ValueError(f"unknown math op {op!r}")
    r = np.nan_to_num(r, nan=0.0, posinf=BIG, neginf=-BIG)
    return np.clip(r, -BIG, BIG).astype(F32)


register(NodeSpec(
    "math", "Float math `a op b` (unary ops use a). Division, modulo, power, sqrt and log "
    "are total: see `op`.", "math",
    (I("a", "float", 0.0, "first operand"),
     I("b", "float", 0.0, "second operand (unary ops ignore it)",
       active_if=(("op", "in", BINARY_OPS),))),
    (O("value", "float", "result"),),
    (P("op", "enum", "add", "the operation; divide/modulo by 0 give 0, power is |a|^b, "
       "sqrt/log of values <= 0 give 0, exp clamps at e^80", choices=MATH_OPS),),
    lambda ctx, inputs, params: {"value": math_op(params["op"], inputs["a"], inputs["b"])}))


def _clamp(ctx, inputs, params):
    lo, hi = params["min"], params["max"]
    if lo > hi:
        lo, hi = hi, lo
    return {"value": np.clip(inputs["value"], lo, hi).astype(F32, copy=False)}


register(NodeSpec(
    "clamp", "Clamp a float to [min, max] (swapped if min > max).", "math",
    (I("value", "float", 0.0, "value to clamp"),), (O("value", "float", "clamped value"),),
    (P("min", "float", 0.0, "lower bound", -BIG, BIG, soft_max=1.0),
     P("max", "float", 1.0, "upper bound", -BIG, BIG, soft_max=1.0)), _clamp))


def remap(x, in_min, in_max, out_min, out_max, gamma, clamp):
    """Levels: t = (x - in_min) / (in_max - in_min) (a step at in_min when the range is
    empty), optionally clamped to [0, 1], then t ** (1 / gamma) on |t| keeping the sign, then
    out_min + t * (out_max - out_min)."""
    x = x.astype(np.float64)
    span = in_max - in_min
    t = (x - in_min) / span if span != 0 else (x >= in_min).astype(np.float64)
    if clamp:
        t = np.clip(t, 0.0, 1.0)
    if gamma != 1.0:
        t = np.sign(t) * np.abs(t) ** (1.0 / gamma)
    r = out_min + t * (out_max - out_min)
    return np.clip(np.nan_to_num(r), -BIG, BIG).astype(F32)


register(NodeSpec(
    "remap", "Levels: map [in_min, in_max] to [out_min, out_max] with a gamma.", "math",
    (I("value", "float", 0.0, "value to remap"),), (O("value", "float", "remapped value"),),
    (P("in_min", "float", -1.0, "input value mapped to out_min", -BIG, BIG, soft_max=1.0),
     P("in_max", "float", 1.0, "input value mapped to out_max", -BIG, BIG, soft_max=1.0),
     P("out_min", "float", 0.0, "output for in_min", -BIG, BIG, soft_max=1.0),
     P("out_max", "float", 1.0, "output for in_max", -BIG, BIG, soft_max=1.0),
     P("gamma", "float", 1.0, "midtone gamma (>1 brightens)", 0.01, 100.0, soft_max=4.0),
     P("clamp", "bool", True, "clamp to the output range")),
    lambda ctx, inputs, params: {"value": remap(
        inputs["value"], params["in_min"], params["in_max"], params["out_min"],
        params["out_max"], params["gamma"], params["clamp"])}))


register(NodeSpec(
    "invert", "1 - x, for a float (`value`) and for a colour (`color`).", "math",
    (I("value", "float", 0.0, "float to invert"), I("color", "color", 0.0, "colour to invert")),
    (O("value", "float", "1 - value"), O("color", "color", "1 - color per channel")), (),
    lambda ctx, inputs, params: {"value": (1.0 - inputs["value"]).astype(F32, copy=False),
                                 "color": (1.0 - inputs["color"]).astype(F32, copy=False)}))


def _mix(ctx, inputs, params):
    f = inputs["factor"]
    if params["clamp_factor"]:
        f = np.clip(f, 0.0, 1.0)
    a, b = inputs["a"], inputs["b"]
    return {"color": (a + f[:, None] * (b - a)).astype(F32, copy=False)}


register(NodeSpec(
    "mix", "Linear interpolation a + factor * (b - a).", "color",
    (I("a", "color", 0.0, "colour at factor 0"), I("b", "color", 1.0, "colour at factor 1"),
     I("factor", "float", 0.5, "interpolation factor")),
    (O("color", "color", "mixed colour"),),
    (P("clamp_factor", "bool", True, "clamp factor to [0, 1]"),), _mix))


def color_ramp(t: np.ndarray, stops, interpolation: str) -> np.ndarray:
    """Colour at t from sorted stops. Below the first / above the last stop the end colours
    hold. ``linear`` interpolates, ``constant`` holds the colour of the stop at or below t,
    ``smooth`` uses a smoothstep between neighbouring stops. NaN t takes the first colour."""
    if len(stops) == 1:
        return np.tile(np.asarray(stops[0][1], F32), (t.shape[0], 1))
    pos = np.array([s[0] for s in stops])
    col = np.array([s[1] for s in stops], np.float64)
    t = np.nan_to_num(t.astype(np.float64), nan=pos[0])
    k = np.clip(np.searchsorted(pos, t, side="right"), 1, len(pos) - 1)
    p0, p1 = pos[k - 1], pos[k]
    span = p1 - p0
    f = np.clip(np.where(span > 0, (t - p0) / np.where(span > 0, span, 1.0), 1.0), 0.0, 1.0)
    f = np.where(t <= pos[0], 0.0, f)
    if interpolation == "constant":
        f = np.where(t >= p1, 1.0, 0.0)
    elif interpolation == "smooth":
        f = f * f * (3.0 - 2.0 * f)
    c = col[k - 1] + f[:, None] * (col[k] - col[k - 1])
    return c.astype(F32)


def _ramp(ctx, inputs, params):
    c = color_ramp(inputs["t"], params["stops"], params["interpolation"])
    return {"color": c, "value": (c @ LUMA).astype(F32, copy=False)}


register(NodeSpec(
    "color_ramp", "Map a float to a colour through sorted stops.", "color",
    (I("t", "float", 0.0, "position along the ramp (0..1)"),),
    (O("color", "color", "ramp colour"), O("value", "float", "luminance of the ramp colour")),
    (P("stops", "stops", [[0.0, [0.0, 0.0, 0.0]], [1.0, [1.0, 1.0, 1.0]]],
       "[[position 0..1, [r, g, b]], ...] in linear RGB; sorted by position"),
     P("interpolation", "enum", "linear", "between stops", choices=("linear", "constant",
                                                                      "smooth"))),
    _ramp))


def _combine(ctx, inputs, params):
    c = np.stack([inputs["r"], inputs["g"], inputs["b"]], axis=1)
    return {"color": c.astype(F32, copy=False), "vector": c.astype(np.float64)}


register(NodeSpec(
    "combine", "Build a colour / vector from three floats.", "convert",
    (I("r", "float", 0.0, "first component"), I("g", "float", 0.0, "second component"),
     I("b", "float", 0.0, "third component")),
    (O("color", "color", "(r, g, b)"), O("vector", "vector", "(r, g, b) as a vector")), (),
    _combine))


def _separate(ctx, inputs, params):
    c, v = inputs["color"], inputs["vector"]
    return {"r": c[:, 0].copy(), "g": c[:, 1].copy(), "b": c[:, 2].copy(),
            "x": v[:, 0].astype(F32), "y": v[:, 1].astype(F32), "z": v[:, 2].astype(F32)}


register(NodeSpec(
    "separate", "Split a colour into r, g, b and a vector into x, y, z.", "convert",
    (I("color", "color", 0.0, "colour to split"), I("vector", "vector", 0.0, "vector to split")),
    (O("r", "float", "red"), O("g", "float", "green"), O("b", "float", "blue"),
     O("x", "float", "x"), O("y", "float", "y"), O("z", "float", "z")), (), _separate))


def _transform(ctx, inputs, params):
    p = ctx.p if inputs["p"] is None else inputs["p"]
    return {"p": apply_transform(p, params)}


register(NodeSpec(
    "transform", "Transform 3-D coordinates: p' = R(rotation) (p * scale) + offset.",
    "vector", (I("p", "vector", None, "coordinates (default: the context position)"),),
    (O("p", "vector", "transformed coordinates"),), TRANSFORM_PARAMS, _transform))
