"""The ``procedural`` MaterialX flavour (best effort): texgraph nodes as MaterialX nodes.

The channels' upstream graph is walked from the outputs; each node output becomes MaterialX
nodes in the document's nodegraph when its type has a counterpart (``mtlx_nodes.TRANSLATORS``),
else that node output alone is baked (``texgraph.bake(graph, w, h, node="id.output")``,
encoded by ``images.maps.encode_output``: colour 8-bit sRGB, float and vector 16-bit linear
with value = offset + texel * scale, decoded by multiply / add nodes) and read by an
``image`` node; what it feeds can still be native. The report lists which was which.

Coordinates: the nodegraph evaluates texgraph's bake context, p = (u, v, 0) from texcoord
UV0, so it lines up with the baked textures and the glTF export (texgraph.render on its
sphere uses object-space p instead). Pattern space is texgraph's q = R (p * scale *
scale_xyz) + offset, R = Rz Ry Rx: ``multiply``, ``rotate3d`` per axis, ``add``. MaterialX's
rotate3d / rotate2d turn clockwise for a positive amount (v' = v cos + (v x axis) sin, see
stdlib/genglsl/mx_rotate_vector3.glsl), so texgraph's counter-clockwise degrees go in negated.

Exact (same values up to float precision): constant, uv, position, math, clamp, invert, remap,
mix, blend / layers in the modes normal, multiply, screen, darken, lighten, difference,
exclusion, add and subtract, color_ramp (a chain of mix nodes, one per segment: linear via
range, smooth via smoothstep, constant via ifgreatereq), hsv_adjust, separate, combine,
transform, normal_map. Approximate (a ``doc`` attribute on the node, a line in the report):
perlin -> noise3d, fbm -> fractal3d (+ a noise3d for a fractional last octave), turbulence and
ridged -> per-octave noise3d chains, cells -> worleynoise3d (f1, f2 from its vector2 form, id
from style 1), domain_warp -> fractal3d vector3, marble -> dotproduct + sin over a turbulence
chain, checker (point sampled), time (the host's), image (the renderer's filtering). MaterialX
noise is not Perlin's 2002 noise and has no seed: a non-zero seed shifts the position by a
fixed offset so that two seeds still differ, ``period`` tiling is dropped, and nothing is
band-limited. Baked: the others (bricks, wood, gradient, height_to_normal), the blend modes
not listed, and noise animated at this time (4-D: w = time * speed != 0).

Material channels: base colour = clamp(kd), roughness = (2 / (clamp(n) + 2))^(1/4) as nodes
(or a value for a literal n), specular colour = clamp(ks), emission = max(Ie, 0), opacity =
clamp; the alpha mode comes from the opacity baked at ``size``. The normal channel and the
height bump are always baked into one tangent-space normal map exactly as the baked flavour
(``pbr.height_normals`` / ``combine_normals``): a bump needs the height's derivatives.
"""

from __future__ import annotations

import numpy as np

from texgraph import api
from texgraph.core.channels import CHANNELS
from texgraph.core.graph import Link, Literal
from texgraph.core.values import check_literal
from texgraph.images.imagecodec import save_png
from texgraph.images.maps import encode_output

from .mtlx import Builder, Files, Port, Surface, Typed, clamp_literal, vector3
from .mtlx_nodes import MX_TYPE, NOISE, NOISE_NODES, TRANSLATORS, NoCounterpart, seed_offset
from .pbr import (
    MAX_SHININESS,
    alpha_mode,
    combine_normals,
    height_normals,
    roughness_from_shininess,
)
from .textures import file_stem


class Procedural:
    """One graph's translation into one nodegraph (memoised per node output)."""

    def __init__(self, graph, b: Builder, files: Files, size: int, time: float):
        self.graph, self.b, self.files, self.size, self.time = graph, b, files, size, time
        self.memo: dict = {}
        self.native: dict[str, str] = {}
        self.baked: list[str] = []
        self.approximations: list[str] = []
        self.stem = file_stem(graph.name or "material")

    def once(self, key, make):
        if key not in self.memo:
            self.memo[key] = make()
        return self.memo[key]

    def uv(self) -> Port:
        return self.once(("", "uv"), lambda: self.b.node("texcoord", "vector2", index=0))

    def p(self) -> Port:
        return self.once(("", "p"), lambda: self.b.node(
            "combine3", "vector3", "p_uv0", in1=self.extract(self.uv(), 0),
            in2=self.extract(self.uv(), 1), in3=0.0))

    def extract(self, v, i: int) -> Port:
        return self.b.node("extract", "float", **{"in": v}, index=i)

    def cond(self, category: str, v1, v2, in1, in2) -> Port:
        return self.b.node(category, "float", value1=v1, value2=v2, in1=in1, in2=in2)

    def value(self, ref, socket: str, want: str | None = None):
        t = MX_TYPE[socket]
        if isinstance(ref, Literal):
            v = ref.value if socket == "float" else Typed(t, tuple(map(float, ref.value)))
        else:
            v = self.link(ref)
        return self.b.cast(v, want or t)

    def input(self, node, name: str, want: str | None = None):
        spec = node.spec.input(name)
        socket = node.sockets.get(name) or spec.socket
        ref = node.inputs.get(name)
        if ref is None:
            if spec.default is None:
                return self.b.cast(self.p(), want or "vector3")
            ref = Literal(check_literal(socket, spec.default))
        return self.value(ref, socket, want)

    def link(self, link: Link):
        key = (link.node, link.output)
        if key not in self.memo:
            node = self.graph.nodes[link.node]
            fn = TRANSLATORS.get(node.type)
            before = {n.getName() for n in self.b.graph.getNodes()}
            try:
                if fn is None:
                    raise NoCounterpart(f"{node.type} has no MaterialX counterpart")
                port = fn(self, node, link.output)
                for n in self.b.graph.getNodes():  # every noise node says whose it is
                    if n.getCategory() in NOISE_NODES and n.getName() not in before \
                            and not n.getDocString():
                        n.setDocString(f"texgraph node '{node.id}' ({node.type}), part of: "
                                       "approximate (MaterialX noise, not texgraph's)")
                if not isinstance(port, Port):  # a literal result (e.g. a blend of literals)
                    port = self.b.node("constant", port.type if isinstance(port, Typed)
                                       else "float", node.id, value=port)
                self.native[node.id] = node.type
                shared = [self.memo[("", k)].node.getName() for k in ("uv", "p")
                          if ("", k) in self.memo]
                if port.node.getName() not in shared and not port.node.getDocString():
                    port.node.setDocString(f"texgraph node '{node.id}' ({node.type}), "
                                           f"output {link.output}")
            except NoCounterpart as e:
                port = self.bake(link, node, str(e))
            self.memo[key] = port
        return self.memo[key]

    def note(self, node, port: Port, text: str) -> Port:
        line = f"node '{node.id}' ({node.type}): {text}"
        if line not in self.approximations:
            self.approximations.append(line)
        port.node.setDocString(f"texgraph node '{node.id}' ({node.type}): {text}")
        return port

    def bake(self, link: Link, node, reason: str) -> Port:
        ref = str(link)
        arr = api.bake(self.graph, self.size, self.size, self.time, node=ref)[ref]
        socket = self.graph.socket_of(link)
        px, bits, srgb, entry = encode_output(socket, arr)
        path = self.files.path(f"{self.stem}_{file_stem(node.id)}_{link.output}.png")
        k = 1
        while path in self.files.written:
            k += 1
            path = path.with_name(f"{self.stem}_{file_stem(node.id)}_{link.output}_{k}.png")
        save_png(path, px, bits, srgb)
        self.files.written.append(path)
        self.baked.append(ref)
        doc = f"baked: texgraph node '{node.id}' ({node.type}) output {link.output}: {reason}"
        if socket == "color":
            if float(arr.max(initial=0.0)) > 1.0 or float(arr.min(initial=0.0)) < 0.0:
                self.approximations.append(f"node '{node.id}' ({node.type}): baked colour "
                                           "clipped to [0, 1] (8-bit sRGB)")
        else:
            doc += f"; value = {entry['offset']:.9g} + texel * {entry['scale']:.9g}"
        port = self.files.image(self.b, path, MX_TYPE[socket], srgb, f"{node.id}_baked", doc)
        if socket != "color":
            if entry["scale"] != 1.0:
                port = self.b.op("multiply", port, float(entry["scale"]), "decode_scale")
            if entry["offset"] != 0.0:
                port = self.b.op("add", port, float(entry["offset"]), "decode_offset")
        return port

    def q(self, node, seeded: bool = False, p=None) -> Port:
        """texgraph's pattern space q = R (p * scale * scale_xyz) + offset (+ seed offset)."""
        def make():
            prm, b = node.params, self.b
            q = self.input(node, "p") if p is None else p
            s = prm["scale"] * np.asarray(prm.get("scale_xyz", (1.0, 1.0, 1.0)), np.float64)
            if not np.all(s == 1.0):
                q = b.op("multiply", q, vector3(s))
            for axis, deg in zip(np.eye(3), prm.get("rotation", (0.0, 0.0, 0.0)), strict=True):
                if deg:
                    q = b.node("rotate3d", "vector3", "rotate", **{"in": q},
                               amount=-float(deg), axis=vector3(axis))
            off = np.asarray(prm.get("offset", (0.0, 0.0, 0.0)), np.float64)
            if seeded:
                off = off + seed_offset(prm.get("seed", 0))
            return b.op("add", q, vector3(off)) if off.any() else q
        return self.once((node.id, "#q", seeded), make)

    def noise_note(self, node, port: Port, what: str, text: str = NOISE) -> Port:
        prm, extra = node.params, ""
        if prm.get("seed"):
            off = ", ".join(f"{v:.6g}" for v in seed_offset(prm["seed"]))
            extra += f"; seed {prm['seed']} stands as the position offset ({off})"
        if prm.get("period"):
            extra += f"; period {prm['period']} dropped (MaterialX noise does not tile)"
        return self.note(node, port, text.format(what=what) + extra)


def build(graph, b: Builder, files: Files, size: int, time: float, tileable: bool) -> Surface:
    """Translate ``graph``'s channels into ``b``'s nodegraph (module doc)."""
    x = Procedural(graph, b, files, size, time)

    def channel(name: str):
        ch, ref = CHANNELS[name], graph.outputs.get(name)
        return x.value(ref if ref is not None else Literal(ch.default), ch.socket)

    base = b.clamp(channel("diffuse"))
    n = channel("shininess")
    if isinstance(n, Port):
        n = b.op("add", b.clamp(n, 0.0, MAX_SHININESS), 2.0, "n_plus_2")
        roughness = b.op("power", b.op("divide", 2.0, n, "alpha_sq"), 0.25, "roughness")
    else:
        roughness = float(roughness_from_shininess(n))
    specular = b.clamp(channel("specular"))
    emission = None
    if "emission" in graph.outputs:
        e = channel("emission")
        emission = b.op("max", e, 0.0, "emission") if isinstance(e, Port) \
            else clamp_literal(e, 0.0, np.inf)
        if not isinstance(emission, Port) and not any(emission.value):
            emission = None
    opacity, mode = 1.0, "OPAQUE"
    if "opacity" in graph.outputs:
        opacity = b.clamp(channel("opacity"))
        texels = np.array([opacity]) if not isinstance(opacity, Port) else np.clip(
            api.bake(graph, size, size, time, ["opacity"])["opacity"], 0.0, 1.0)
        mode = alpha_mode(np.nan_to_num(texels, nan=0.0))
    normal = None
    names = [c for c in ("normal", "height") if c in graph.outputs]
    if names:
        img = {k: np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)
               for k, v in api.bake(graph, size, size, time, names).items()}
        bumped = height_normals(img["height"], 1.0, 2.0, tileable) if "height" in img else None
        nrm = combine_normals(img.get("normal"), bumped)
        path = files.path(f"{x.stem}_normal.png")
        save_png(path, (nrm + 1.0) * 0.5, 8, False)
        files.written.append(path)
        x.baked += [f"outputs.{c}" for c in names]
        texel = files.image(b, path, "vector3", False, "normal_image",
                            "baked: the normal channel and the height bump as one tangent-"
                            "space normal map, (N + 1) / 2, OpenGL convention")
        normal = b.node("normalmap", "vector3", "normalmap", **{"in": texel}, scale=1.0)
    return Surface(base, roughness, specular, emission, 1.0, opacity, mode, normal,
                   {"native": dict(sorted(x.native.items())), "baked": x.baked,
                    "approximations": x.approximations})
