"""MaterialX 1.39 export (.mtlx): texgraph's PBR mapping as ``standard_surface`` and
``gltf_pbr`` materials, built with the MaterialX Python API (``import MaterialX``).

``write_mtlx(graph, path, size=, time=, flavour=)`` writes one document and returns a report.
Two flavours:

* ``baked`` (exact, mtlx_baked.py): ``image`` nodes read the texture set that
  ``textures.write_texture_set`` writes from ``pbr.pbr_maps``;
* ``procedural`` (best effort, mtlx_procedural.py): the texgraph nodes that have a MaterialX
  counterpart become MaterialX nodes; a node without one is baked (that node output only) and
  read back through an ``image`` node. Approximate nodes carry a ``doc`` attribute saying so.

Document layout: one nodegraph ``NG_<name>`` holds every texture and pattern node (none when
every shader input is a value), with one output per node that feeds a shader, named after
the first shader input it feeds (base_color, specular_roughness, specular_color,
emission_color, opacity, alpha, normal). Two shaders read those outputs, each under its own
``surfacematerial``: ``M_<name>_standard_surface`` and ``M_<name>_gltf_pbr`` (one material
per shader: a renderer picks the one it supports; both describe the same surface).

The mapping is the glTF export's (docs/export.md):

| texgraph | standard_surface | gltf_pbr |
|---|---|---|
| kd | ``base_color`` (``base`` 1) | ``base_color`` |
| -- | ``metalness`` 0 | ``metallic`` 0 |
| r = (2 / (n + 2))^(1/4) | ``specular_roughness`` = r | ``roughness`` = r |
| ks | ``specular_color`` (``specular`` 1) | ``specular_color`` (``specular`` 1) |
| Ie | ``emission`` = peak, ``emission_color`` | ``emissive``, ``emissive_strength`` = peak |
| opacity | ``opacity`` (color3) | ``alpha``, ``alpha_mode`` 0/1/2 (OPAQUE/MASK/BLEND) |
| normal + height | ``normal`` <- ``normalmap`` | ``normal`` <- ``normalmap`` |

Both roughness inputs are perceptual, like glTF's: the libraries square them into the GGX
alpha (standard_surface through ``roughness_anisotropy``: alpha = clamp(r^2), in
pbrlib/genglsl/mx_roughness_anisotropy.glsl; gltf_pbr: ``alpha_roughness`` = roughness *
roughness in bxdf/gltf_pbr.mtlx), so both get glTF's value. ks is the dielectric specular
tint (F0 = 0.04 ks at ior 1.5) in both: gltf_pbr's ``specular_color`` is
KHR_materials_specular's. Emission brighter than 1 is stored divided by its peak, the peak
becoming the emission weight / ``emissive_strength`` (as the glTF export). ka and
reflectivity are not exported (the report's ``not_exported``).

Constants: a map with the same value at every texel (``PbrMaps.constant``) becomes the
input's value, not an image (roughness from a constant n is computed in float64). Values are
written with 9 significant digits: ``setInputValue`` would keep MaterialX's default 6, and
the Python bindings do not expose ``Value::setFloatPrecision``.

Conventions: texture coordinates are UV0; (0, 0) is an image's lower-left corner (MaterialX's
and texgraph's), so a texture's row 0 is v = 1, as ``texgraph.bake`` and the texture set
write it. Colour images carry colorspace ``srgb_texture``; data images (roughness, opacity,
normal, baked floats) none, the document being ``lin_rec709``. Normal maps are tangent space,
OpenGL convention (+x along +u, +y along +v), decoded by ``normalmap`` (in = (N + 1) / 2).

Files: the textures go to ``<stem>_textures/`` beside the .mtlx and every ``file`` input is
relative to the .mtlx. The document is validated against the standard libraries before it
is written (a temporary file, then a rename).
"""

from __future__ import annotations

import functools
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import MaterialX as mx
import numpy as np

from texgraph import api
from texgraph.core.channels import LUMA

from .textures import file_stem

FLAVOURS = ("baked", "procedural")
ALPHA_MODES = {"OPAQUE": 0, "MASK": 1, "BLEND": 2}
VECTOR_SIZE = {"vector2": 2, "vector3": 3, "color3": 3, "color4": 4}


@functools.cache
def standard_libraries() -> mx.Document:
    """The MaterialX standard data libraries (stdlib, pbrlib, bxdf, ...), loaded once."""
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib


@dataclass(frozen=True)
class Typed:
    """A literal of an explicit MaterialX type (color3 vs vector3, filename vs string)."""

    type: str
    value: Any


@dataclass(frozen=True)
class Port:
    """A node output inside the nodegraph: ``output`` names one of a multi-output node's."""

    node: Any  # mx.Node
    type: str
    output: str = ""


def color3(v) -> Typed:
    return Typed("color3", tuple(float(x) for x in np.broadcast_to(v, 3)))


def vector3(v) -> Typed:
    return Typed("vector3", tuple(float(x) for x in np.broadcast_to(v, 3)))


def type_of(v) -> str:
    if isinstance(v, (Port, Typed)):
        return v.type
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, np.integer)):
        return "integer"
    if isinstance(v, str):
        return "string"
    return "float"


def value_string(v) -> str:
    """MaterialX's text for a literal, floats with 9 significant digits."""
    v = v.value if isinstance(v, Typed) else v
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (tuple, list)):
        return ", ".join(value_string(float(x)) for x in v)
    return f"{float(v):.9g}"


class Builder:
    """Adds uniquely named, typed nodes to one nodegraph."""

    def __init__(self, graph):
        self.graph = graph

    def name(self, hint: str) -> str:
        base = mx.createValidName(hint)
        name, k = base, 1
        while self.graph.getChild(name) is not None:
            k += 1
            name = f"{base}_{k}"
        return name

    def bind(self, element, name: str, v) -> Any:
        """Input ``name`` of ``element`` (a node or shader) set to a literal or a Port."""
        inp = element.addInput(name, type_of(v))
        if isinstance(v, Port):
            inp.setConnectedNode(v.node)
            if v.output:
                inp.setOutputString(v.output)
        else:
            inp.setValueString(value_string(v))
        return inp

    def node(self, category: str, type: str, hint: str = "", doc: str = "", **inputs) -> Port:
        n = self.graph.addNode(category, self.name(hint or category), type)
        for key, v in inputs.items():
            self.bind(n, key, v)
        if doc:
            n.setDocString(doc)
        return Port(n, type)

    def cast(self, v, t: str):
        """``v`` as type ``t``: broadcast floats, colour -> float by Rec. 709 luminance
        (texgraph's conversion), colour <-> vector and vector3 -> vector2 by components."""
        src = type_of(v)
        if src == t:
            return v
        if not isinstance(v, Port):
            if src == "float":
                return Typed(t, (float(v),) * VECTOR_SIZE[t])
            vals = tuple(v.value)
            if t == "float":
                return float(np.dot(vals[:3], LUMA.astype(np.float64)))
            return Typed(t, (vals + (0.0,))[:VECTOR_SIZE[t]])
        if src == "color3" and t == "float":
            vec = self.node("convert", "vector3", "luma_in", **{"in": v})
            return self.node("dotproduct", "float", "luminance", in1=vec,
                             in2=vector3(LUMA.astype(np.float64)))
        return self.node("convert", t, f"to_{t}", **{"in": v})

    def op(self, category: str, a, b, hint: str = ""):
        """A binary node (add, subtract, multiply, ...) of the wider operand type."""
        t = next((type_of(x) for x in (a, b) if type_of(x) != "float"), "float")
        return self.node(category, t, hint or category, in1=self.cast(a, t), in2=self.cast(b, t))

    def clamp(self, v, lo=0.0, hi=1.0):
        if not isinstance(v, Port):
            return clamp_literal(v, lo, hi)
        return self.node("clamp", v.type, "clamp", **{"in": v}, low=self.cast(lo, v.type),
                         high=self.cast(hi, v.type))


def clamp_literal(v, lo, hi):
    if isinstance(v, Typed):
        return Typed(v.type, tuple(float(np.clip(x, lo, hi)) for x in v.value))
    return float(np.clip(v, lo, hi))


@dataclass
class Surface:
    """What a flavour hands to ``add_materials``: each input a Port or a literal."""

    base_color: Any
    roughness: Any
    specular_color: Any
    emission: Any = None          # None: black
    emission_strength: float = 1.0
    opacity: Any = 1.0
    alpha_mode: str = "OPAQUE"
    normal: Port | None = None    # a normalmap node's output
    report: dict = field(default_factory=dict)


def _connect(b: Builder, shader, name: str, v, outputs: dict) -> None:
    if not isinstance(v, Port):
        b.bind(shader, name, v)
        return
    key = (v.node.getName(), v.output)
    if key not in outputs:
        out_name = b.name(name)
        out = b.graph.addOutput(out_name, v.type)
        out.setConnectedNode(v.node)
        if v.output:
            out.setOutputString(v.output)
        outputs[key] = out
    inp = shader.addInput(name, v.type)
    inp.setConnectedOutput(outputs[key])


def add_materials(doc, b: Builder, name: str, s: Surface) -> list[str]:
    """The two shaders and their surfacematerials reading the nodegraph's outputs."""
    outputs: dict = {}
    opaque = s.alpha_mode == "OPAQUE"
    ss = doc.addNode("standard_surface", f"SR_{name}_standard_surface", "surfaceshader")
    for key, v in (("base", 1.0), ("base_color", s.base_color), ("metalness", 0.0),
                   ("specular", 1.0), ("specular_color", s.specular_color),
                   ("specular_roughness", s.roughness)):
        _connect(b, ss, key, v, outputs)
    if s.emission is not None:
        _connect(b, ss, "emission", float(s.emission_strength), outputs)
        _connect(b, ss, "emission_color", s.emission, outputs)
    if not opaque:
        _connect(b, ss, "opacity", b.cast(s.opacity, "color3"), outputs)
    gl = doc.addNode("gltf_pbr", f"SR_{name}_gltf_pbr", "surfaceshader")
    for key, v in (("base_color", s.base_color), ("metallic", 0.0), ("roughness", s.roughness),
                   ("specular", 1.0), ("specular_color", s.specular_color)):
        _connect(b, gl, key, v, outputs)
    if s.emission is not None:
        _connect(b, gl, "emissive", s.emission, outputs)
        _connect(b, gl, "emissive_strength", float(s.emission_strength), outputs)
    if not opaque:
        _connect(b, gl, "alpha", s.opacity, outputs)
        _connect(b, gl, "alpha_mode", ALPHA_MODES[s.alpha_mode], outputs)
    if s.normal is not None:
        _connect(b, ss, "normal", s.normal, outputs)
        _connect(b, gl, "normal", s.normal, outputs)
    materials = []
    for shader in (ss, gl):
        mat = doc.addMaterialNode("M_" + shader.getName()[3:], shader)
        materials.append(mat.getName())
    return materials


class Files:
    """Where a flavour writes its textures and how file inputs name them."""

    def __init__(self, mtlx: Path):
        self.root = mtlx.parent
        self.folder = self.root / f"{mtlx.stem}_textures"
        self.written: list[Path] = []

    def path(self, name: str) -> Path:
        """``name`` in the texture folder (created on first use)."""
        self.folder.mkdir(exist_ok=True)
        return self.folder / name

    def rel(self, path: Path) -> str:
        return Path(os.path.relpath(path, self.root)).as_posix()

    def image(self, b: Builder, path: Path, type: str, srgb: bool, hint: str, doc: str = "",
              **inputs) -> Port:
        port = b.node("image", type, hint, doc, file=Typed("filename", self.rel(path)),
                      **inputs)
        if srgb:
            port.node.getInput("file").setColorSpace("srgb_texture")
        return port


def constants(s: Surface) -> dict:
    """The Surface inputs given as literal values (no texture, no node)."""
    out = {}
    for key in ("base_color", "roughness", "specular_color", "emission", "opacity"):
        v = getattr(s, key)
        if v is not None and not isinstance(v, Port):
            out[key] = list(v.value) if isinstance(v, Typed) else v
    return out


def unexported(graph) -> list[str]:
    return [f"outputs.{c}: no counterpart in standard_surface or gltf_pbr"
            for c in ("ambient", "reflectivity") if c in graph.outputs]


def _write(doc, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        mx.writeToXmlFile(doc, tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_mtlx(graph, path, *, size: int = 1024, time: float = 0.0, flavour: str = "baked",
               tileable: bool = False) -> dict:
    """Write ``graph`` (a Graph, dict or path) as a MaterialX 1.39 document at ``path``, its
    textures (``size`` x ``size``, evaluated at ``time``) in ``<stem>_textures/`` beside it.

    Returns the report: ``files`` (every file written, the .mtlx last), ``materials``,
    ``native`` (texgraph node id -> type, exported as MaterialX nodes), ``baked`` (what was
    baked: ``outputs.<channel>`` material channels, ``<id>.<output>`` node outputs),
    ``constants`` (shader inputs given as values), ``approximations`` (one line per
    approximate node, also its ``doc`` attribute), ``not_exported``, ``alpha_mode`` and
    ``validation`` (``doc.validate()``'s message; an invalid document raises ValueError)."""
    import importlib

    if flavour not in FLAVOURS:
        raise ValueError(f"MaterialX flavour must be one of {', '.join(FLAVOURS)}, got "
                         f"{flavour!r}")
    g = api.load(graph) if not hasattr(graph, "outputs") else graph
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    files = Files(path)
    doc = mx.createDocument()
    doc.setColorSpace("lin_rec709")
    name = mx.createValidName(file_stem(g.name or "material"))
    b = Builder(doc.addNodeGraph(f"NG_{name}"))
    build = importlib.import_module(f"{__package__}.mtlx_{flavour}").build
    surface = build(g, b, files, int(size), float(time), bool(tileable))
    materials = add_materials(doc, b, name, surface)
    if not b.graph.getChildren():  # every input a value: no nodegraph
        doc.removeNodeGraph(b.graph.getName())
    rep = surface.report
    approx = rep.get("approximations", [])
    doc.setDocString(
        f"texgraph export of graph '{g.name}' ({flavour} flavour, {size}x{size} texels, time "
        f"{time:g}). Phong -> PBR: base colour = kd, metallic 0, roughness = (2/(n+2))^(1/4) "
        "(perceptual, as glTF), specular colour = ks, emission = Ie, opacity. "
        + (f"Approximate nodes ({len(approx)}): see their doc attributes." if approx else
           "No approximations."))
    doc.setDataLibrary(standard_libraries())
    ok, message = doc.validate()
    if not ok:
        raise ValueError(f"the MaterialX document for {g.name!r} does not validate: {message}")
    _write(doc, path)
    return {"flavour": flavour, "files": [str(p) for p in [*files.written, path]],
            "materials": materials, "native": rep.get("native", {}),
            "baked": rep.get("baked", []), "constants": constants(surface),
            "approximations": approx, "not_exported": unexported(g),
            "alpha_mode": surface.alpha_mode, "validation": message or "valid"}
