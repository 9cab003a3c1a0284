"""MaterialX counterparts of texgraph node types, for the ``procedural`` flavour
(mtlx_procedural.py walks the graph): ``TRANSLATORS`` maps a node type to a function
``(x, node, output) -> Port`` that adds the node's MaterialX nodes through ``x`` (the
walker: ``x.b`` the builder, ``x.value(ref, socket)`` an input's port) or raises
``NoCounterpart`` before adding anything. Fidelity per type: mtlx_procedural.py's doc."""

from __future__ import annotations

import math

import numpy as np

from texgraph.core.fileio import using_image_root, write_atomic
from texgraph.core.graph import Link
from texgraph.images.imageio import resolve_source

from .mtlx import Port, Typed, color3, vector3
from .textures import file_stem

MX_TYPE = {"float": "float", "color": "color3", "vector": "vector3"}
SEED_STEP = np.array([0.8191725134, 0.6710436067, 0.5497004779])  # R3 sequence
BLEND = ("normal", "multiply", "screen", "darken", "lighten", "difference", "exclusion", "add",
         "subtract")
NOISE_NODES = ("noise3d", "fractal3d", "worleynoise3d")
WRAP = {"repeat": "periodic", "clamp": "clamp", "mirror": "mirror", "clip": "constant"}
NOISE = ("approximate: MaterialX {what} is gradient noise of its own (other gradients and "
         "hash), not texgraph's Perlin (2002) noise: the same kind of pattern, range and "
         "frequency, not the same values; point sampled (texgraph band-limits by footprint)")

CELLS = ("approximate: MaterialX {what} is Worley noise of its own (one jittered feature point "
         "per cell, other hash): the same kind of cells, distances and ids, not the same cells; "
         "id = worleynoise3d style 1 (cell noise of the nearest feature point)")


class NoCounterpart(Exception):
    """Raised by a translator (before it adds any node) for a node it cannot express."""


def seed_offset(seed: int) -> np.ndarray:
    """The position offset standing for a noise seed (MaterialX noise has none)."""
    return np.zeros(3) if not seed else ((seed * SEED_STEP) % 1.0) * 256.0



def _static(x, node) -> None:
    prm = node.params
    four = prm.get("dims", "4d") == "4d"
    if four and prm.get("speed", 0.0) * x.time != 0.0:
        raise NoCounterpart("4-D noise animated at this time (w = time * speed != 0): "
                            "MaterialX has no 4-D noise")


def octave(x, q, o: int, lac: float, amp, type: str = "float") -> Port:
    pos = q if o == 0 else x.b.op("multiply", q, float(lac) ** o, "octave_p")
    return x.b.node("noise3d", type, f"octave{o}", amplitude=amp, pivot=0.0, position=pos)


def fractal(x, q, prm, type: str = "float") -> Port:
    """fBm: fractal3d for the whole octaves, a noise3d for a fractional last one."""
    b, octaves = x.b, min(max(float(prm["octaves"]), 0.0), 16.0)
    k, frac = int(octaves), octaves - int(octaves)
    lac, gain = float(prm["lacunarity"]), float(prm["gain"])
    amp = (lambda a: a) if type == "float" else vector3
    terms = []
    if k:
        terms.append(b.node("fractal3d", type, "fractal", amplitude=amp(1.0), octaves=k,
                            lacunarity=lac, diminish=gain, position=q))
    if frac:
        terms.append(octave(x, q, k, lac, amp(frac * gain ** k), type))
    if not terms:
        return b.node("constant", type, value=b.cast(0.0, type))
    return terms[0] if len(terms) == 1 else b.op("add", *terms, "fractal_sum")


def turbulence(x, q, prm) -> Port:
    octaves, acc = min(max(float(prm["octaves"]), 0.0), 16.0), None
    for o in range(math.ceil(octaves)):
        w = min(1.0, octaves - o) * float(prm["gain"]) ** o
        n = x.b.node("absval", "float", **{"in": octave(x, q, o, prm["lacunarity"], w)})
        acc = n if acc is None else x.b.op("add", acc, n, "turbulence")
    return acc if acc is not None else x.b.node("constant", "float", value=0.0)


def _perlin(x, node, out):
    _static(x, node)
    q = x.q(node, seeded=True)
    if node.params["dims"] == "2d":
        q = x.b.op("multiply", q, vector3((1.0, 1.0, 0.0)), "plane")
    n = x.b.node("noise3d", "float", node.id, amplitude=1.0, pivot=0.0, position=q)
    return x.noise_note(node, n, "noise3d")


def _fbm(x, node, out):
    _static(x, node)
    return x.noise_note(node, fractal(x, x.q(node, seeded=True), node.params), "fractal3d")


def _turbulence(x, node, out):
    _static(x, node)
    acc = turbulence(x, x.q(node, seeded=True), node.params)
    return x.noise_note(node, acc, "noise3d (one per octave, sum of |noise|)")


def _ridged(x, node, out):
    _static(x, node)
    prm, b = node.params, x.b
    q, octaves = x.q(node, seeded=True), min(max(float(prm["octaves"]), 0.0), 16.0)
    acc = prev = None
    for o in range(math.ceil(octaves)):
        n = b.node("absval", "float", **{"in": octave(x, q, o, prm["lacunarity"], 1.0)})
        s = b.op("subtract", float(prm["ridge_offset"]), n, "ridge")
        s = b.op("multiply", s, s, "ridge_sq")
        if prev is not None:
            s = b.op("multiply", s, b.clamp(b.op("multiply", prev, float(prm["feedback"]))))
        prev = s
        w = min(1.0, octaves - o) * float(prm["gain"]) ** o
        term = b.op("multiply", s, w, "ridged_octave")
        acc = term if acc is None else b.op("add", acc, term, "ridged")
    acc = acc if acc is not None else b.node("constant", "float", value=0.0)
    return x.noise_note(node, acc, "noise3d (one per octave, Musgrave's ridged weighting)")


def _cells(x, node, out):
    b, q, j = x.b, x.q(node, seeded=True), float(node.params["jitter"])
    if out in ("f1", "id"):
        w = b.node("worleynoise3d", "float", f"{node.id}_{out}", position=q, jitter=j,
                   style=int(out == "id"))
    else:
        pair = x.once((node.id, "#f12"), lambda: b.node(
            "worleynoise3d", "vector2", f"{node.id}_f1f2", position=q, jitter=j, style=0))
        w = x.extract(pair, 1)
        if out == "f2_f1":
            w = b.op("subtract", w, x.extract(pair, 0), "f2_f1")
    return x.noise_note(node, w, "worleynoise3d", CELLS)


def _domain_warp(x, node, out):
    _static(x, node)
    prm, b = node.params, x.b
    p = x.input(node, "p")
    if prm["amplitude"] == 0.0 or prm["octaves"] == 0.0:
        return b.op("add", p, vector3(0.0), "identity")
    q = b.op("add", b.op("multiply", p, float(prm["scale"])), vector3(seed_offset(prm["seed"])))
    warp = b.op("add", p, b.op("multiply", fractal(x, q, prm, "vector3"),
                               float(prm["amplitude"])), node.id)
    return x.noise_note(node, warp, "fractal3d (vector3: one fBm per axis)")


def _marble(x, node, out):
    _static(x, node)
    prm, b = node.params, x.b
    d = np.asarray(prm["direction"], np.float64)
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([1.0, 0.0, 0.0])
    q = x.q(node)
    arg = b.op("multiply", b.node("dotproduct", "float", in1=q, in2=vector3(d)),
               float(prm["frequency"]), "veins")
    if prm["amplitude"] and prm["octaves"]:
        seeded = b.op("add", q, vector3(seed_offset(prm["seed"]))) if prm["seed"] else q
        turb = b.op("multiply", turbulence(x, seeded, prm), float(prm["amplitude"]))
        arg = b.op("add", arg, turb, "bend")
    wave = b.node("sin", "float", **{"in": arg})
    v = b.op("add", b.op("multiply", wave, 0.5), 0.5, node.id)
    return x.noise_note(node, v, "noise3d (turbulence: one per octave; the sine unfiltered)")


def _checker(x, node, out):
    b = x.b
    s = b.node("dotproduct", "float", in1=b.node("floor", "vector3", **{"in": x.q(node)}),
               in2=vector3(1.0))
    v = b.op("subtract", 1.0, b.op("modulo", s, 2.0), node.id)
    if node.params["antialias"] == "auto":
        x.note(node, v, "approximate: point sampled (texgraph box-filters the cell edges)")
    return v


def _math(x, node, out):
    op, b = node.params["op"], x.b
    a = x.input(node, "a")
    if op in ("abs", "sin", "cos", "floor"):
        return b.node({"abs": "absval"}.get(op, op), "float", node.id, **{"in": a})
    if op in ("negate", "fract", "sqrt", "exp", "log"):
        return {"negate": lambda: b.op("multiply", a, -1.0, node.id),
                "fract": lambda: b.op("subtract", a, b.node("floor", "float", **{"in": a})),
                "sqrt": lambda: b.node("sqrt", "float", **{"in": b.op("max", a, 0.0)}),
                "exp": lambda: b.node("exp", "float", **{"in": b.op("min", a, 80.0)}),
                "log": lambda: x.cond("ifgreater", a, 0.0, b.node(
                    "ln", "float", **{"in": b.op("max", a, 1e-38)}), 0.0)}[op]()
    c = x.input(node, "b")
    simple = {"add": "add", "subtract": "subtract", "multiply": "multiply", "minimum": "min",
              "maximum": "max"}
    if op in simple:
        return b.op(simple[op], a, c, node.id)
    if op == "divide":
        return x.cond("ifequal", c, 0.0, 0.0, b.op("divide", a, c))
    if op == "modulo":  # C fmod: a - b trunc(a / b), trunc(t) = sign(t) floor(|t|)
        t = b.op("divide", a, c)
        trunc = b.op("multiply", b.node("sign", "float", **{"in": t}),
                     b.node("floor", "float", **{"in": b.node("absval", "float", **{"in": t})}))
        return x.cond("ifequal", c, 0.0, 0.0, b.op("subtract", a, b.op("multiply", c, trunc)))
    if op == "power":  # |a|^b, 0^b = 0 for b != 0 and 1 for b = 0
        base = b.node("absval", "float", **{"in": a})
        return x.cond("ifgreater", base, 0.0, b.op("power", base, c),
                      x.cond("ifequal", c, 0.0, 1.0, 0.0))
    if op == "step":
        return x.cond("ifgreatereq", c, a, 1.0, 0.0)
    # smoothstep: b over [0, a]; a step at 0 when a <= 0
    ramp = b.node("smoothstep", "float", **{"in": c}, low=0.0, high=b.op("max", a, 1e-30))
    return x.cond("ifgreater", a, 0.0, ramp, x.cond("ifgreatereq", c, 0.0, 1.0, 0.0))


def _remap(x, node, out):
    prm, b = node.params, x.b
    v = x.input(node, "value")
    if prm["in_max"] != prm["in_min"]:
        t = b.node("range", "float", node.id, **{"in": v}, inlow=prm["in_min"],
                   inhigh=prm["in_max"], gamma=prm["gamma"], outlow=0.0, outhigh=1.0,
                   doclamp=bool(prm["clamp"]))
    else:
        t = x.cond("ifgreatereq", v, prm["in_min"], 1.0, 0.0)
    if (prm["out_min"], prm["out_max"]) == (0.0, 1.0):
        return t
    return b.node("remap", "float", "levels", **{"in": t}, inlow=0.0, inhigh=1.0,
                  outlow=prm["out_min"], outhigh=prm["out_max"])


def _color_ramp(x, node, out):
    if out == "value":
        return x.b.cast(x.link(Link(node.id, "color")), "float")
    b, mode = x.b, node.params["interpolation"]
    stops = sorted(node.params["stops"], key=lambda s: s[0])
    t = x.input(node, "t")
    acc = color3(stops[0][1])
    if len(stops) == 1:
        return b.node("constant", "color3", node.id, value=acc)
    for (p0, _), (p1, c1) in zip(stops, stops[1:], strict=False):
        if mode == "constant" or p1 == p0:
            f = x.cond("ifgreatereq", t, float(p1), 1.0, 0.0)
        elif mode == "smooth":
            f = b.node("smoothstep", "float", **{"in": t}, low=float(p0), high=float(p1))
        else:
            f = b.node("range", "float", **{"in": t}, inlow=float(p0), inhigh=float(p1),
                       doclamp=True)
        acc = b.node("mix", "color3", f"{node.id}_stop", fg=color3(c1), bg=acc, mix=f)
    return acc


def blend(x, base, layer, mask, mode: str, opacity: float) -> Port | Typed:
    """texgraph's base + opacity clamp(mask) (B(base, layer) - base), B per kernels.blend."""
    b = x.b
    cb, cs = (b.clamp(base), b.clamp(layer)) if mode in ("screen", "exclusion") else (base, layer)
    mul = (lambda: b.op("multiply", cb, cs)) if mode in ("multiply", "screen", "exclusion") \
        else None
    r = {"normal": lambda: cs, "multiply": mul,
         "screen": lambda: b.op("subtract", b.op("add", cb, cs), mul()),
         "darken": lambda: b.op("min", cb, cs), "lighten": lambda: b.op("max", cb, cs),
         "difference": lambda: b.node("absval", "color3", **{"in": b.op("subtract", cb, cs)}),
         "exclusion": lambda: b.op("subtract", b.op("add", cb, cs),
                                   b.op("multiply", mul(), 2.0)),
         "add": lambda: b.op("add", cb, cs), "subtract": lambda: b.op("subtract", cb, cs)}[mode]()
    if mode in ("screen", "exclusion"):
        r = b.clamp(r)
    t = b.op("multiply", b.clamp(mask), float(opacity)) if isinstance(mask, Port) \
        else float(opacity) * min(max(float(mask), 0.0), 1.0)
    if t == 1.0:
        return b.cast(r, "color3")
    return b.node("mix", "color3", "blend", fg=b.cast(r, "color3"), bg=base, mix=t)


def _blend(x, node, out):
    prm = node.params
    if prm["mode"] not in BLEND:
        raise NoCounterpart(f"blend mode {prm['mode']} is not exported (native: "
                            f"{', '.join(BLEND)})")
    return blend(x, x.input(node, "base"), x.input(node, "layer"), x.input(node, "mask"),
                 prm["mode"], prm["opacity"])


def _layers(x, node, out):
    entries = node.params["layers"]
    bad = sorted({e["mode"] for e in entries} - set(BLEND))
    if bad:
        raise NoCounterpart(f"blend mode {', '.join(bad)} is not exported")
    acc = x.input(node, "base")
    for k, e in enumerate(entries):
        acc = blend(x, acc, x.input(node, f"layers[{k}].input"),
                    x.input(node, f"layers[{k}].mask"), e["mode"], e["opacity"])
    return x.b.cast(acc, "color3")


def _hsv_adjust(x, node, out):
    prm, b = node.params, x.b
    hsv = b.node("rgbtohsv", "color3", **{"in": b.op("max", x.input(node, "color"), 0.0)})
    hsv = b.op("multiply", hsv, color3((1.0, prm["saturation"], prm["value"])))
    hsv = b.op("add", hsv, color3((prm["hue"] / 360.0, 0.0, 0.0)))
    hsv = b.node("clamp", "color3", **{"in": hsv}, low=color3((-1e30, 0.0, 0.0)),
                 high=color3((1e30, 1.0, 1e30)))
    return b.node("hsvtorgb", "color3", node.id, **{"in": hsv})


def _time(x, node, out):
    prm, b = node.params, x.b
    if prm["speed"] == 0.0:
        return b.node("constant", "float", node.id, value=float(prm["offset"]))
    t = b.op("add", b.op("multiply", b.node("time", "float"), float(prm["speed"])),
             float(prm["offset"]), node.id)
    return x.note(node, t, "approximate: MaterialX <time> is the host's time in seconds "
                           f"(frames / fps); baked branches are frozen at time {x.time:g}")


def _normal_map(x, node, out):
    prm, b = node.params, x.b
    n = b.op("subtract", b.op("multiply", x.input(node, "in", "vector3"), 2.0), 1.0)
    sy = prm["strength"] * (-1.0 if prm["convention"] == "directx" else 1.0)
    n = b.op("multiply", n, vector3((prm["strength"], sy, 1.0)))
    return b.node("normalize", "vector3", node.id, **{"in": n})


def _image(x, node, out):
    prm, b = node.params, x.b

    def make():
        with using_image_root(x.graph.base_dir):
            data, _ = resolve_source(prm["source"])
        ext = ".png" if data[:4] == b"\x89PNG" else ".jpg"
        path = x.files.path(f"{x.stem}_{file_stem(node.id)}_source{ext}")
        write_atomic(path, data)
        x.files.written.append(path)
        uv = x.uv() if node.inputs.get("uv") is None else x.input(node, "uv", "vector2")
        if (prm["scale_u"], prm["scale_v"]) != (1.0, 1.0):
            uv = b.op("multiply", uv, Typed("vector2", (prm["scale_u"], prm["scale_v"])))
        if prm["rotation"]:
            uv = b.node("rotate2d", "vector2", **{"in": uv}, amount=-float(prm["rotation"]))
        if prm["offset_u"] or prm["offset_v"]:
            uv = b.op("add", uv, Typed("vector2", (prm["offset_u"], prm["offset_v"])))
        wrap = WRAP[prm["wrap"]]
        img = x.files.image(b, path, "color4", prm["colorspace"] == "srgb", node.id,
                            texcoord=uv, uaddressmode=wrap, vaddressmode=wrap,
                            filtertype="closest" if prm["filter"] == "nearest" else "linear",
                            default=Typed("color4", (*prm["default_color"],
                                                     prm["default_alpha"])))
        if prm["filter"] in ("trilinear", "anisotropic"):
            x.note(node, img, f"approximate: {prm['filter']} MIP-mapped filtering is left to "
                              "the renderer (filtertype linear)")
        return img
    img = x.once((node.id, "#image"), make)
    if out == "color":
        return b.node("convert", "color3", **{"in": img})
    return x.extract(img, {"r": 0, "g": 1, "b": 2}.get(out, 3))


TRANSLATORS = {
    "constant": lambda x, n, out: x.b.node(
        "constant", "float" if out == "value" else "color3", n.id,
        value=float(n.params["value"]) if out == "value" else color3(n.params["color"])),
    "uv": lambda x, n, out: x.p() if out == "uv" else x.extract(x.uv(), int(out == "v")),
    "position": lambda x, n, out: {"p": x.p, "z": lambda: x.b.node("constant", "float", value=0.0)}
    .get(out, lambda: x.extract(x.uv(), int(out == "y")))(),
    "math": _math,
    "clamp": lambda x, n, out: x.b.clamp(x.input(n, "value"), min(n.params["min"], n.params["max"]),
                                         max(n.params["min"], n.params["max"])),
    "invert": lambda x, n, out: x.b.op("subtract", 1.0, x.input(n, out), n.id),
    "remap": _remap,
    "mix": lambda x, n, out: x.b.node(
        "mix", "color3", n.id, fg=x.input(n, "b"), bg=x.input(n, "a"),
        mix=x.b.clamp(x.input(n, "factor")) if n.params["clamp_factor"] else x.input(n, "factor")),
    "blend": _blend, "layers": _layers, "color_ramp": _color_ramp, "hsv_adjust": _hsv_adjust,
    "separate": lambda x, n, out: x.extract(
        x.input(n, "color" if out in "rgb" else "vector"), "rgbxyz".index(out) % 3),
    "combine": lambda x, n, out: x.b.node(
        "combine3", "color3" if out == "color" else "vector3", n.id,
        in1=x.input(n, "r"), in2=x.input(n, "g"), in3=x.input(n, "b")),
    "transform": lambda x, n, out: x.b.op("add", x.q(n), vector3(0.0), n.id),
    "time": _time, "normal_map": _normal_map, "image": _image,
    "perlin": _perlin, "fbm": _fbm, "turbulence": _turbulence, "ridged": _ridged,
    "cells": _cells, "domain_warp": _domain_warp, "marble": _marble, "checker": _checker,
}
