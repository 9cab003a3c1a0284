"""MaterialX export (texgraph.export.mtlx): every example in both flavours writes a document
that passes ``doc.validate()`` against the standard libraries once read back, whose image
files all exist, and whose baked base colour is the graph's diffuse bake in 8-bit sRGB.

The procedural flavour's exact translations are checked by evaluating the written nodegraph
with a small numpy interpreter of the MaterialX nodes they use (``evaluate``, written from
the stdlib definitions: range, remap, mix, rotate3d, ...), node by node against
``texgraph.bake(graph, node=...)``; noise nodes are approximate and only checked for being
there and documented as such.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import MaterialX as mx
import numpy as np
import pytest
from PIL import Image

import texgraph
from texgraph.export.mtlx import standard_libraries, write_mtlx
from texgraph.export.pbr import roughness_from_shininess
from texgraph.images.imagecodec import linear_to_srgb8
from texgraph.nodes.color_nodes import hsv_to_rgb, rgb_to_hsv

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
SIZE = 64


def read_back(path: Path) -> mx.Document:
    """The written document read with readFromXmlFile; a second copy, the standard libraries
    imported into it, must validate (the copy returned holds the document's elements only)."""
    docs = []
    for _ in range(2):
        doc = mx.createDocument()
        mx.readFromXmlFile(doc, str(path))
        docs.append(doc)
    docs[1].importLibrary(standard_libraries())
    ok, message = docs[1].validate()
    assert ok, message
    assert docs[0].getVersionString() == "1.39"
    return docs[0]


def images(doc) -> list:
    return [n for ng in doc.getNodeGraphs() for n in ng.getNodes() if n.getCategory() == "image"]


def shader_source(doc, category: str, name: str):
    """The nodegraph node feeding input ``name`` of the ``category`` shader (None: a value)."""
    shader = next(n for n in doc.getNodes() if n.getCategory() == category)
    inp = shader.getInput(name)
    if inp is None or not inp.getNodeGraphString():
        return None, inp
    ng = doc.getNodeGraph(inp.getNodeGraphString())
    return ng.getNode(ng.getOutput(inp.getOutputString()).getNodeName()), inp


def check_files(doc, path: Path, report: dict) -> None:
    for node in images(doc):
        target = path.parent / node.getInput("file").getValueString()
        assert target.is_file(), target
        assert str(target.resolve()) in {str(Path(f).resolve()) for f in report["files"]}
    assert all(Path(f).is_file() for f in report["files"])
    assert report["files"][-1] == str(path)


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_baked_example(example, tmp_path):
    path = tmp_path / f"{example.stem}.mtlx"
    report = write_mtlx(example, path, size=SIZE, flavour="baked")
    doc = read_back(path)
    check_files(doc, path, report)
    assert report["validation"] == "valid" and report["native"] == {}
    assert sorted(m.getName() for m in doc.getMaterialNodes()) == sorted(report["materials"])
    assert {n.getCategory() for n in doc.getNodes()} == {"standard_surface", "gltf_pbr",
                                                          "surfacematerial"}
    diffuse = texgraph.bake(texgraph.load(example), SIZE, SIZE, 0.0, ["diffuse"])["diffuse"]
    for shader, name in (("standard_surface", "base_color"), ("gltf_pbr", "base_color")):
        node, _ = shader_source(doc, shader, name)
        assert node.getCategory() == "image"
        assert node.getInput("file").getColorSpace() == "srgb_texture"
        file = path.parent / node.getInput("file").getValueString()
        got = np.asarray(Image.open(file).convert("RGBA"))[..., :3].astype(int)
        want = linear_to_srgb8(np.clip(diffuse, 0.0, 1.0)).astype(int)
        assert got.shape == want.shape
        assert np.abs(got - want).max() <= 1
    rough, inp = shader_source(doc, "standard_surface", "specular_roughness")
    _, inp2 = shader_source(doc, "gltf_pbr", "roughness")
    if rough is None:  # every example has a literal shininess
        ref = texgraph.load(example).outputs.get("shininess")
        n = 32.0 if ref is None else ref.value  # the channel's default
        assert abs(float(inp.getValueString()) - (2.0 / (n + 2.0)) ** 0.25) < 1e-6
        assert inp.getValueString() == inp2.getValueString()
    normal, _ = shader_source(doc, "gltf_pbr", "normal")
    if normal is not None:
        assert normal.getCategory() == "normalmap"


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_procedural_example(example, tmp_path):
    path = tmp_path / f"{example.stem}.mtlx"
    report = write_mtlx(example, path, size=SIZE, flavour="procedural")
    doc = read_back(path)
    check_files(doc, path, report)
    assert report["native"], "every example has nodes with a MaterialX counterpart"
    graph = texgraph.load(example)
    assert set(report["native"]) <= set(graph.nodes)
    for line in report["approximations"]:
        node_id = line.split("'")[1]
        assert any(n.getDocString().startswith(f"texgraph node '{node_id}'")
                   and "approximate" in n.getDocString()
                   for ng in doc.getNodeGraphs() for n in ng.getNodes())


def graph(nodes: dict, outputs: dict, name: str = "test") -> dict:
    return {"texgraph": 1, "name": name, "nodes": nodes, "outputs": outputs}


def test_noise_is_native_and_marked_approximate(tmp_path):
    g = graph({"n": {"type": "perlin", "params": {"scale": 5.0, "seed": 3}},
               "f": {"type": "fbm", "params": {"octaves": 4.5, "gain": 0.6}},
               "sum": {"type": "math", "inputs": {"a": "n", "b": "f"}},
               "tone": {"type": "color_ramp", "inputs": {"t": "sum"}}},
              {"diffuse": "tone"})
    path = tmp_path / "noise.mtlx"
    report = write_mtlx(g, path, size=16, flavour="procedural")
    doc = read_back(path)
    nodes = [n for ng in doc.getNodeGraphs() for n in ng.getNodes()]
    noise = [n for n in nodes if n.getCategory() == "noise3d"]
    (fractal,) = [n for n in nodes if n.getCategory() == "fractal3d"]
    assert len(noise) == 2  # perlin, and fbm's fractional fifth octave
    assert fractal.getInputValue("octaves") == 4
    assert fractal.getInputValue("diminish") == pytest.approx(0.6)
    assert report["native"] == {"f": "fbm", "n": "perlin", "sum": "math", "tone": "color_ramp"}
    assert report["baked"] == []
    assert sorted(line.split("'")[1] for line in report["approximations"]) == ["f", "n"]
    for n in [*noise, fractal]:
        assert "approximate" in n.getDocString()
    assert any("seed 3" in n.getDocString() for n in noise)


def test_node_without_counterpart_is_baked(tmp_path):
    g = graph({"wall": {"type": "bricks", "params": {"scale": 3.0}},
               "warp": {"type": "wood"},
               "dim": {"type": "math", "inputs": {"a": "wall.mask", "b": "warp"},
                       "params": {"op": "multiply"}},
               "tone": {"type": "mix", "inputs": {"factor": "dim"}}},
              {"diffuse": "tone"})
    path = tmp_path / "bricks.mtlx"
    report = write_mtlx(g, path, size=32, flavour="procedural")
    doc = read_back(path)
    assert sorted(report["baked"]) == ["wall.mask", "warp.value"]
    assert report["native"] == {"dim": "math", "tone": "mix"}
    files = [path.parent / n.getInput("file").getValueString() for n in images(doc)]
    assert len(files) == 2 and all(f.is_file() for f in files)
    for n in images(doc):
        assert n.getDocString().startswith("baked: texgraph node")
    values = evaluate(doc, 32)
    want = texgraph.bake(texgraph.load(g), 32, 32, 0.0, node="dim")["dim.value"].reshape(-1)
    assert np.abs(values[marker(doc, "dim")] - want).max() < 2e-4  # two 16-bit textures


@pytest.mark.parametrize("flavour", ["baked", "procedural"])
@pytest.mark.parametrize("n", [0.0, 7.0, 64.0, 5000.0])
def test_constant_roughness(tmp_path, flavour, n):
    g = graph({"c": {"type": "checker"}}, {"diffuse": "c", "shininess": n})
    path = tmp_path / "r.mtlx"
    report = write_mtlx(g, path, size=8, flavour=flavour)
    doc = read_back(path)
    want = (2.0 / (n + 2.0)) ** 0.25
    assert report["constants"]["roughness"] == pytest.approx(want, abs=1e-12)
    for shader, name in (("standard_surface", "specular_roughness"), ("gltf_pbr", "roughness")):
        node, inp = shader_source(doc, shader, name)
        assert node is None
        assert abs(float(inp.getValueString()) - want) < 1e-6
    assert want == pytest.approx(float(roughness_from_shininess(n)))


def test_linked_shininess_becomes_roughness_nodes(tmp_path):
    g = graph({"u": {"type": "uv"}, "n": {"type": "math", "inputs": {"a": "u.u", "b": 200.0},
                                          "params": {"op": "multiply"}}},
              {"shininess": "n", "opacity": "u.v"})
    path = tmp_path / "n.mtlx"
    report = write_mtlx(g, path, size=16, flavour="procedural")
    doc = read_back(path)
    values = evaluate(doc, 16)
    node, _ = shader_source(doc, "gltf_pbr", "roughness")
    shin = texgraph.bake(texgraph.load(g), 16, 16, 0.0, ["shininess"])["shininess"]
    assert np.allclose(values[node.getName()], roughness_from_shininess(shin).reshape(-1),
                       atol=1e-6)
    assert report["alpha_mode"] == "BLEND"
    _, mode = shader_source(doc, "gltf_pbr", "alpha_mode")
    assert mode.getValueString() == "2"


# --- exact translations, evaluated ---------------------------------------------------------

def marker(doc, node_id: str, out: str | None = None) -> str:
    """The MaterialX node carrying texgraph node ``node_id``'s doc marker (for ``out``)."""
    hits = [n.getName() for ng in doc.getNodeGraphs() for n in ng.getNodes()
            if n.getDocString().startswith(f"texgraph node '{node_id}' (")
            and (out is None or n.getDocString().endswith(f"), output {out}"))]
    assert len(hits) == 1, (node_id, hits)
    return hits[0]


def _parse(inp) -> np.ndarray | float | bool | str:
    t, s = inp.getType(), inp.getValueString()
    if t in ("string", "filename"):
        return s
    if t == "boolean":
        return s == "true"
    vals = [float(v) for v in s.split(",")]
    return vals[0] if len(vals) == 1 else np.array(vals)


def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def evaluate(doc, size: int) -> dict[str, np.ndarray]:
    """Every node of the document's nodegraph on the size x size bake grid (numpy, float64),
    by the stdlib's definitions of the nodes the exporter emits (noise nodes excluded)."""
    ng = doc.getNodeGraphs()[0]
    j, i = np.meshgrid(np.arange(size), np.arange(size))
    uv = np.stack([(j.reshape(-1) + 0.5) / size, 1.0 - (i.reshape(-1) + 0.5) / size], axis=1)
    cache: dict = {}

    def get(inp):
        if inp.getNodeName():
            return node(ng.getNode(inp.getNodeName()))
        v = _parse(inp)
        if inp.getType() in ("float", "vector2", "vector3", "color3", "color4"):
            return np.broadcast_to(np.asarray(v, np.float64), (size * size,) + np.shape(v))
        return int(v) if inp.getType() == "integer" else v

    def node(n):
        name = n.getName()
        if name in cache:
            return cache[name]
        a = {i.getName(): get(i) for i in n.getInputs()}
        cat = n.getCategory()

        def b2(x, y):  # broadcast a float array against a vector array
            x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
            if x.ndim == 1 and y.ndim == 2 and x.shape[0] == y.shape[0]:
                x = x[:, None]
            if y.ndim == 1 and x.ndim == 2 and y.shape[0] == x.shape[0]:
                y = y[:, None]
            return x, y

        x1, x2 = b2(a.get("in1", 0.0), a.get("in2", 0.0))
        with np.errstate(all="ignore"):
            out = {
                "texcoord": lambda: uv, "constant": lambda: a["value"],
                "extract": lambda: a["in"][:, a["index"]],
                "combine3": lambda: np.stack([a["in1"], a["in2"], a["in3"]], axis=1),
                "add": lambda: x1 + x2, "subtract": lambda: x1 - x2,
                "multiply": lambda: x1 * x2, "divide": lambda: x1 / x2,
                "min": lambda: np.minimum(x1, x2), "max": lambda: np.maximum(x1, x2),
                "modulo": lambda: x1 - x2 * np.floor(x1 / x2), "power": lambda: x1 ** x2,
                "absval": lambda: np.abs(a["in"]), "floor": lambda: np.floor(a["in"]),
                "sign": lambda: np.sign(a["in"]), "sqrt": lambda: np.sqrt(a["in"]),
                "exp": lambda: np.exp(a["in"]), "ln": lambda: np.log(a["in"]),
                "sin": lambda: np.sin(a["in"]), "cos": lambda: np.cos(a["in"]),
                "clamp": lambda: np.minimum(np.maximum(*b2(a["in"], a["low"])), a["high"]),
                "dotproduct": lambda: np.sum(x1 * x2, axis=-1),
                "normalize": lambda: a["in"] / np.linalg.norm(a["in"], axis=-1, keepdims=True),
                "convert": lambda: convert(a["in"], n.getType()),
                "smoothstep": lambda: smoothstep(a["in"], a["low"], a["high"]),
                "mix": lambda: (lambda fg, m: fg * m + b2(a["bg"], m)[0] * (1 - m))(
                    *b2(a["fg"], a["mix"])),
                "ifgreater": lambda: np.where(np.greater(a["value1"], a["value2"]), a["in1"],
                                              a["in2"]),
                "ifgreatereq": lambda: np.where(np.greater_equal(a["value1"], a["value2"]),
                                                a["in1"], a["in2"]),
                "ifequal": lambda: np.where(np.equal(a["value1"], a["value2"]), a["in1"],
                                            a["in2"]),
                "range": lambda: mx_range(**a), "remap": lambda: mx_remap(**a),
                "rotate3d": lambda: rotate3d(a["in"], a["amount"], a["axis"]),
                "rotate2d": lambda: rotate2d(a["in"], a["amount"]),
                "rgbtohsv": lambda: rgb_to_hsv(np.asarray(a["in"])),
                "hsvtorgb": lambda: hsv_to_rgb(np.asarray(a["in"])),
                "image": lambda: image(n, a),
            }[cat]()
        out = np.asarray(out, np.float64)
        if out.ndim == 0 or out.shape[0] != size * size:  # a literal-only node
            out = np.broadcast_to(out, (size * size,) + out.shape)
        cache[name] = out
        return out

    def image(n, a):
        path = Path(doc.getSourceUri()).parent / a["file"]
        with Image.open(path) as im:
            px, wide = np.asarray(im).astype(np.float64), im.mode.startswith("I")
        px = (px / (65535.0 if wide else 255.0)).reshape(px.shape[0], px.shape[1], -1)
        if n.getInput("file").getColorSpace() == "srgb_texture":
            px = _srgb_to_linear(px)
        h, w = px.shape[:2]
        if px.shape[2] in (1, 3):  # no alpha: 1
            px = np.concatenate([np.repeat(px, 3 // px.shape[2], axis=2),
                                 np.ones((h, w, 1))], axis=2)
        tc = a.get("texcoord", uv)
        assert a.get("uaddressmode", "periodic") == a.get("vaddressmode", "periodic") \
            == "periodic" and a.get("filtertype", "linear") in ("closest", "linear")
        col = np.floor(tc[:, 0] * w).astype(int) % w
        row = np.floor((1.0 - tc[:, 1]) * h).astype(int) % h
        texel = px[row, col]
        return {"float": texel[..., 0], "color4": texel}.get(n.getType(), texel[..., :3])

    for n in ng.getNodes():
        node(n)
    return cache


def convert(v, to: str):
    v = np.asarray(v, np.float64)
    if v.ndim == 1 and to in ("color3", "vector3"):
        return np.repeat(v[:, None], 3, axis=1)
    return v[:, :2] if to == "vector2" else v[:, :3]


def smoothstep(x, lo, hi):
    t = np.clip((x - lo) / np.where(hi > lo, hi - lo, 1.0), 0.0, 1.0)
    return np.where(x >= hi, 1.0, np.where(x <= lo, 0.0, t * t * (3 - 2 * t)))


def mx_remap(**a):
    return a["outlow"] + (a["in"] - a["inlow"]) * (a["outhigh"] - a["outlow"]) / (
        a["inhigh"] - a["inlow"])


def mx_range(**a):  # stdlib NG_range_float
    t = mx_remap(**{**a, "outlow": 0.0, "outhigh": 1.0})
    t = np.sign(t) * np.abs(t) ** (1.0 / a.get("gamma", 1.0))
    r = a.get("outlow", 0.0) + t * (a.get("outhigh", 1.0) - a.get("outlow", 0.0))
    return np.clip(r, a.get("outlow", 0.0), a.get("outhigh", 1.0)) if a.get("doclamp") else r


def rotate2d(v, amount):  # stdlib mx_rotate_vector2
    c, s = np.cos(np.radians(amount)), np.sin(np.radians(amount))
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)


def rotate3d(v, amount, axis):  # stdlib mx_rotate_vector3: v' = v c + (v x k) s + k (k.v)(1-c)
    k = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    c, s = np.cos(np.radians(amount))[:, None], np.sin(np.radians(amount))[:, None]
    return v * c + np.cross(v, k) * s + k * np.sum(k * v, axis=-1, keepdims=True) * (1 - c)


MATH_GRAPH = {
    "pos": {"type": "position"},
    "q": {"type": "transform", "inputs": {"p": "pos.p"},
          "params": {"scale": 3.0, "scale_xyz": [1.0, 1.5, 1.0], "rotation": [10.0, 25.0, 40.0],
                     "offset": [0.1, -1.2, 0.3]}},
    "sx": {"type": "separate", "inputs": {"vector": "q"}},
    "coords": {"type": "uv"},
    "k": {"type": "constant", "params": {"value": 0.75}},
    "cl": {"type": "clamp", "inputs": {"value": "sx.y"}, "params": {"min": 0.8, "max": -0.4}},
    "inv": {"type": "invert", "inputs": {"value": "cl"}},
    "lv1": {"type": "remap", "inputs": {"value": "sx.x"},
            "params": {"in_min": -2.0, "in_max": 3.0, "out_min": 0.9, "out_max": 0.1,
                       "gamma": 2.2}},
    "lv2": {"type": "remap", "inputs": {"value": "sx.z"},
            "params": {"in_min": -1.0, "in_max": 1.0, "gamma": 0.5, "clamp": False}},
    "lv3": {"type": "remap", "inputs": {"value": "coords.u"},
            "params": {"in_min": 0.5, "in_max": 0.5, "out_min": 2.0, "out_max": 3.0}},
}


def _math_graph():
    from texgraph.nodes.utility import MATH_OPS

    nodes = copy.deepcopy(MATH_GRAPH)
    total = "k"
    for op in MATH_OPS:
        nodes[f"m_{op}"] = {"type": "math", "inputs": {"a": "sx.x", "b": "sx.y"},
                            "params": {"op": op}}
        nodes[f"s_{op}"] = {"type": "math", "inputs": {"a": total, "b": f"m_{op}"}}
        total = f"s_{op}"
    for extra in ("inv", "lv1", "lv2", "lv3", "coords.v"):
        key = "s_" + extra.replace(".", "_")
        nodes[key] = {"type": "math", "inputs": {"a": total, "b": extra}}
        total = key
    nodes["tone"] = {"type": "combine", "inputs": {"r": total, "g": "sx.x", "b": "k"}}
    return graph(nodes, {"diffuse": "tone", "shininess": 10.0}, "math")


def _colour_graph():
    from texgraph.nodes.blend_nodes import BLEND_MODES  # noqa: F401  (the modes exist)

    nodes = {"coords": {"type": "uv"},
             "base": {"type": "combine", "inputs": {"r": "coords.u", "g": "coords.v", "b": 0.3}},
             "hot": {"type": "math", "inputs": {"a": "coords.u", "b": 2.5},
                     "params": {"op": "multiply"}},
             "layer": {"type": "combine", "inputs": {"r": "hot", "g": 0.2, "b": "coords.v"}},
             "t": {"type": "math", "inputs": {"a": "coords.u", "b": "coords.v"}}}
    prev = "base"
    for k, mode in enumerate(("normal", "multiply", "screen", "darken", "lighten",
                              "difference", "exclusion", "add", "subtract")):
        nodes[f"b_{mode}"] = {"type": "blend", "inputs": {"base": prev, "layer": "layer",
                                                          "mask": "t"},
                              "params": {"mode": mode, "opacity": 0.35 + 0.05 * k}}
        prev = f"b_{mode}"
    stops = [[0.0, [0.1, 0.2, 0.3]], [0.3, [0.9, 0.1, 0.1]], [0.3, [0.1, 0.9, 0.1]],
             [0.8, [0.2, 0.2, 0.9]]]
    for mode in ("linear", "smooth", "constant"):
        nodes[f"r_{mode}"] = {"type": "color_ramp", "inputs": {"t": "coords.u"},
                              "params": {"stops": stops, "interpolation": mode}}
    nodes.update({
        "mx1": {"type": "mix", "inputs": {"a": prev, "b": "r_linear", "factor": "hot"},
                "params": {"clamp_factor": False}},
        "mx2": {"type": "mix", "inputs": {"a": "mx1", "b": "r_smooth", "factor": "hot"}},
        "st": {"type": "layers", "inputs": {"base": "mx2"}, "params": {"layers": [
            {"input": "r_constant", "mode": "screen", "opacity": 0.5, "mask": "coords.v"},
            {"input": [0.4, 0.5, 0.6], "mode": "multiply", "opacity": 0.8}]}},
        "hsv": {"type": "hsv_adjust", "inputs": {"color": "st"},
                "params": {"hue": 200.0, "saturation": 1.7, "value": 0.9}},
        "ic": {"type": "invert", "inputs": {"color": "hsv"}},
        "lum": {"type": "color_ramp", "inputs": {"t": "coords.v"}},
        "lumv": {"type": "math", "inputs": {"a": "lum.value", "b": "ic.color"},
                 "params": {"op": "multiply"}},
        "out": {"type": "mix", "inputs": {"a": "ic.color", "b": [0.5, 0.5, 0.5],
                                          "factor": "lumv"}}})
    return graph(nodes, {"diffuse": "out"}, "colour")


@pytest.mark.parametrize("make", [_math_graph, _colour_graph], ids=["math", "colour"])
def test_exact_translations_match_the_bake(tmp_path, make):
    g = make()
    path = tmp_path / "exact.mtlx"
    report = write_mtlx(g, path, size=16, flavour="procedural")
    assert report["baked"] == [] and report["approximations"] == []
    doc = read_back(path)
    values = evaluate(doc, 16)
    loaded = texgraph.load(g)
    refs = [*loaded.outputs.values(), *(r for n in loaded.nodes.values()
                                         for r in n.inputs.values())]
    used = {(r.node, r.output) for r in refs if hasattr(r, "node")}
    checked = 0
    for node_id, out in sorted(used):
        if loaded.nodes[node_id].type in ("uv", "position"):  # the shared context nodes
            continue
        want = texgraph.bake(loaded, 16, 16, 0.0, node=f"{node_id}.{out}")[f"{node_id}.{out}"]
        got = values[marker(doc, node_id, out)]
        want = want.reshape(got.shape)
        assert np.allclose(got, want, rtol=1e-4, atol=1e-5), (node_id, out,
                                                              np.abs(got - want).max())
        checked += 1
    assert checked >= 15, checked


def test_image_node_is_native(tmp_path):
    rng = np.random.default_rng(4)
    Image.fromarray(rng.integers(0, 256, (4, 4, 3), dtype=np.uint8)).save(tmp_path / "t.png")
    g = graph({"tex": {"type": "image", "params": {
        "source": "t.png", "filter": "nearest", "scale_u": 2.0, "scale_v": 1.5,
        "rotation": 90.0, "offset_u": 0.3, "offset_v": -0.1}},
        "tone": {"type": "mix", "inputs": {"a": "tex.color", "b": [0.0, 0.0, 1.0],
                                           "factor": "tex.r"}}},
        {"diffuse": "tone"}, "img")
    source = tmp_path / "img.json"
    source.write_text(json.dumps(g))
    path = tmp_path / "out" / "img.mtlx"
    report = write_mtlx(source, path, size=16, flavour="procedural")
    assert report["native"] == {"tex": "image", "tone": "mix"} and report["baked"] == []
    doc = read_back(path)
    check_files(doc, path, report)
    (img,) = images(doc)
    assert img.getType() == "color4" and img.getInput("file").getColorSpace() == "srgb_texture"
    values = evaluate(doc, 16)
    loaded = texgraph.load(source)
    for out in ("color", "r"):
        want = texgraph.bake(loaded, 16, 16, 0.0, node=f"tex.{out}")[f"tex.{out}"]
        got = values[marker(doc, "tex", out)]
        assert np.allclose(got, want.reshape(got.shape), atol=1e-5), out


def test_baked_emission_above_one_and_mask(tmp_path):
    g = graph({"u": {"type": "uv"}, "c": {"type": "checker", "params": {"antialias": "off"}},
               "glow": {"type": "math", "inputs": {"a": "u.u", "b": 3.0},
                        "params": {"op": "multiply"}},
               "e": {"type": "combine", "inputs": {"r": "glow", "g": 0.5, "b": 0.0}}},
              {"emission": "e.color", "opacity": "c", "diffuse": [0.2, 0.3, 0.4]})
    path = tmp_path / "glow.mtlx"
    report = write_mtlx(g, path, size=16, flavour="baked")
    doc = read_back(path)
    check_files(doc, path, report)
    assert report["alpha_mode"] == "MASK"
    assert report["constants"]["base_color"] == [0.2, 0.3, 0.4]
    peak = float(texgraph.bake(texgraph.load(g), 16, 16, 0.0, ["emission"])["emission"].max())
    node, _ = shader_source(doc, "gltf_pbr", "emissive")
    assert node.getInput("file").getValueString().endswith("glow_textures/test_emission_scaled.png")
    _, strength = shader_source(doc, "gltf_pbr", "emissive_strength")
    _, weight = shader_source(doc, "standard_surface", "emission")
    assert float(strength.getValueString()) == pytest.approx(peak, rel=1e-6)
    assert weight.getValueString() == strength.getValueString()
    _, mode = shader_source(doc, "gltf_pbr", "alpha_mode")
    assert mode.getValueString() == "1"
    alpha, _ = shader_source(doc, "gltf_pbr", "alpha")
    opacity, _ = shader_source(doc, "standard_surface", "opacity")
    assert alpha.getCategory() == "image" and opacity.getCategory() == "convert"
    values = evaluate(doc, 16)
    want = texgraph.bake(texgraph.load(g), 16, 16, 0.0, ["opacity"])["opacity"].reshape(-1)
    assert np.array_equal(values[alpha.getName()], want)
