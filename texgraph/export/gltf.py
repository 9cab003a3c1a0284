"""glTF 2.0 export: one material from ``PbrMaps`` on one of the preview shapes (meshes.py).

The asset (built with pygltflib) holds one scene, one node and one mesh primitive whose
material is

* ``pbrMetallicRoughness``: ``baseColorTexture`` = the sRGB base colour PNG (RGBA with the
  opacity as alpha unless the alpha mode is OPAQUE), ``metallicRoughnessTexture`` = the
  linear ORM PNG (G roughness, B metallic; R occlusion 1 is not referenced), every factor 1:
  the textures carry the values, constant maps included;
* ``normalTexture`` (scale 1) when the maps have a normal map and ``normal`` is on, in glTF's
  (OpenGL) convention: +x along +u, +y along +v; the primitive then has TANGENT (w = +1);
* ``emissiveTexture`` (sRGB) with ``emissiveFactor`` [1, 1, 1] when the emission is above 0
  anywhere; emission above 1 is stored divided by its maximum, which becomes
  ``KHR_materials_emissive_strength``'s ``emissiveStrength``;
* ``KHR_materials_specular``: ``specularFactor`` 1, ``specularColorFactor`` [1, 1, 1] and one
  RGBA PNG (textures.gltf_specular_png) behind two textures: ``specularColorTexture`` its
  sRGB RGB = ks / max(ks), ``specularTexture`` its linear A = max(ks), so F0 = 0.04 ks and
  f90 = max(ks) (ks = 0 reflects nothing, at grazing angles too). The extension is used, not
  required: a viewer without it shows the default dielectric specular (F0 0.04, f90 1);
* ``alphaMode`` = ``maps.alpha_mode`` (MASK with ``alphaCutoff`` 0.5), ``doubleSided`` for the
  plane (the preview's plane is two-sided), ``extras`` = ``maps.extras`` without null or empty
  members (pygltflib leaves those out of the JSON).

Every texture uses one sampler: REPEAT in s and t when the graph tiles (``maps.tileable``), else
CLAMP_TO_EDGE (no blending of opposite edges), LINEAR_MIPMAP_LINEAR minification, LINEAR
magnification. The mesh is the shape in object space (the preview's display rotation of the
cube and the torus is not applied): the preview's units (glTF's metres), y up, as glTF's.

A ``.glb`` holds the vertex data and the PNGs in its binary chunk (images as bufferViews with
mimeType image/png). A ``.gltf`` is written with ``<stem>.bin`` and ``<stem>_<channel>.png``
next to it (relative URIs), the ``.gltf`` last; every file is written atomically.
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import quote

import numpy as np
import pygltflib as gl

from texgraph import __version__
from texgraph.core.fileio import write_atomic, write_text_atomic
from texgraph.images.imagecodec import encode_png

from .meshes import KINDS, Mesh, mesh
from .pbr import PbrMaps
from .textures import gltf_specular_png, texture_png

SPECULAR = "KHR_materials_specular"
EMISSIVE_STRENGTH = "KHR_materials_emissive_strength"
ALPHA_CUTOFF = 0.5
_ALIGN = 4  # glTF aligns accessor data (and GLB chunks) to 4 bytes


def _clean(value):
    """``value`` without None members or empty lists / dicts / strings, recursively (what
    pygltflib keeps of an extras dict, so the file holds exactly what is returned here)."""
    if isinstance(value, dict):
        items = ((k, _clean(v)) for k, v in value.items())
        return {k: v for k, v in items if not _empty(v)}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def _empty(v) -> bool:
    return v is None or (isinstance(v, (dict, list, tuple, str)) and len(v) == 0)


def gltf_extras(maps: PbrMaps) -> dict:
    """The material's ``extras`` as written: ``maps.extras`` without null or empty members."""
    return _clean(maps.extras)


class _Blob:
    """The binary buffer being laid out: each view starts on a 4-byte boundary."""

    def __init__(self, doc: gl.GLTF2):
        self.doc = doc
        self.data = bytearray()

    def view(self, data: bytes, target: int | None = None) -> int:
        self.data += b"\0" * (-len(self.data) % _ALIGN)
        self.doc.bufferViews.append(gl.BufferView(buffer=0, byteOffset=len(self.data),
                                                  byteLength=len(data), target=target))
        self.data += data
        return len(self.doc.bufferViews) - 1

    def accessor(self, array: np.ndarray, kind: str, *, bounds: bool = False,
                 indices: bool = False) -> int:
        comp = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint16): gl.UNSIGNED_SHORT,
                np.dtype(np.uint32): gl.UNSIGNED_INT}[array.dtype]
        target = gl.ELEMENT_ARRAY_BUFFER if indices else gl.ARRAY_BUFFER
        view = self.view(np.ascontiguousarray(array).tobytes(), target)
        acc = gl.Accessor(bufferView=view, componentType=comp, count=len(array), type=kind)
        if bounds:
            acc.min = [float(x) for x in array.min(axis=0)]
            acc.max = [float(x) for x in array.max(axis=0)]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1


def _primitive(blob: _Blob, m: Mesh, tangents: bool) -> gl.Primitive:
    attrs = gl.Attributes(POSITION=blob.accessor(m.positions, gl.VEC3, bounds=True),
                          NORMAL=blob.accessor(m.normals, gl.VEC3),
                          TEXCOORD_0=blob.accessor(m.texcoords, gl.VEC2))
    if tangents:
        attrs.TANGENT = blob.accessor(m.tangents, gl.VEC4)
    small = len(m.positions) <= 0xFFFF  # uint16 indices when they fit (half the bytes)
    idx = m.indices.astype(np.uint16) if small else m.indices
    return gl.Primitive(attributes=attrs, indices=blob.accessor(idx, gl.SCALAR, indices=True),
                        material=0, mode=gl.TRIANGLES)


def _normal_flag(normal) -> bool:
    if isinstance(normal, bool):
        return normal
    if normal == "opengl":
        return True
    raise ValueError("glTF's normal textures are OpenGL convention (+y along +v): normal "
                     f"takes True, False or 'opengl', got {normal!r}")


def _images(maps: PbrMaps, normal: bool) -> tuple[dict[str, bytes], float]:
    """The PNGs by channel (in texture order) and the emissive strength (1 when unused)."""
    out = {"basecolor": texture_png(maps, "basecolor")[0], "orm": texture_png(maps, "orm")[0]}
    if normal and maps.normal is not None:
        out["normal"] = texture_png(maps, "normal", "opengl")[0]
    strength = 1.0
    peak = float(maps.emission.max()) if maps.emission.size else 0.0
    if peak > 0.0:
        if peak > 1.0:
            strength = peak
            out["emission"] = encode_png(maps.emission / np.float32(peak), 8, True)
        else:
            out["emission"] = texture_png(maps, "emission")[0]
    out["specular"] = gltf_specular_png(maps)
    return out, strength


def _material(maps: PbrMaps, tex: dict[str, int], strength: float, double_sided: bool
              ) -> gl.Material:
    mat = gl.Material(
        name=maps.name,
        pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=1.0, roughnessFactor=1.0,
            baseColorTexture=gl.TextureInfo(index=tex["basecolor"]),
            metallicRoughnessTexture=gl.TextureInfo(index=tex["orm"])),
        alphaMode=maps.alpha_mode, doubleSided=double_sided, extras=gltf_extras(maps))
    if maps.alpha_mode == "MASK":
        mat.alphaCutoff = ALPHA_CUTOFF
    if "normal" in tex:
        mat.normalTexture = gl.NormalMaterialTexture(index=tex["normal"], scale=1.0)
    ext: dict = {SPECULAR: {"specularFactor": 1.0, "specularColorFactor": [1.0, 1.0, 1.0],
                            "specularColorTexture": {"index": tex["specular"]},
                            "specularTexture": {"index": tex["specular_strength"]}}}
    if "emission" in tex:
        mat.emissiveTexture = gl.TextureInfo(index=tex["emission"])
        mat.emissiveFactor = [1.0, 1.0, 1.0]
        if strength > 1.0:
            ext[EMISSIVE_STRENGTH] = {"emissiveStrength": strength}
    mat.extensions = ext
    return mat


def build_gltf(maps: PbrMaps, *, geometry: str = "sphere", normal: bool | str = True,
               detail: int = 64, image_files: str | None = None
               ) -> tuple[gl.GLTF2, bytes, dict[str, bytes]]:
    """(document, binary buffer, PNGs by channel). With ``image_files`` None the PNGs are
    views of the buffer (a .glb); otherwise image ``c`` refers to the file
    ``image_files.format(channel=c)`` beside the document (its URI percent-encoded) and the
    buffer holds the vertex data only (a .gltf: the caller sets the buffer's uri)."""
    if geometry not in KINDS:
        raise ValueError(f"geometry must be one of {', '.join(KINDS)}, got {geometry!r}")
    pngs, strength = _images(maps, _normal_flag(normal))
    doc = gl.GLTF2(asset=gl.Asset(version="2.0", generator=f"texgraph {__version__}"))
    blob = _Blob(doc)
    m = mesh(geometry, detail)
    doc.meshes.append(gl.Mesh(name=geometry, primitives=[_primitive(blob, m, "normal" in pngs)]))
    doc.nodes.append(gl.Node(mesh=0, name=maps.name))
    doc.scenes.append(gl.Scene(nodes=[0]))
    doc.scene = 0
    # a texture that does not tile would blend its opposite edges in the last half texel
    wrap = gl.REPEAT if maps.tileable else gl.CLAMP_TO_EDGE
    doc.samplers.append(gl.Sampler(wrapS=wrap, wrapT=wrap, magFilter=gl.LINEAR,
                                   minFilter=gl.LINEAR_MIPMAP_LINEAR))
    tex = {}
    for channel, data in pngs.items():
        name = f"{maps.name}_{channel}"
        if image_files is None:
            image = gl.Image(bufferView=blob.view(data), mimeType="image/png", name=name)
        else:
            image = gl.Image(uri=quote(image_files.format(channel=channel)), name=name)
        doc.images.append(image)
        doc.textures.append(gl.Texture(sampler=0, source=len(doc.images) - 1, name=name))
        tex[channel] = len(doc.textures) - 1
    # the strength (A, linear) is a texture of its own: viewers set a colour space per texture
    doc.textures.append(gl.Texture(sampler=0, source=doc.textures[tex["specular"]].source,
                                   name=f"{maps.name}_specular_strength"))
    tex["specular_strength"] = len(doc.textures) - 1
    doc.materials.append(_material(maps, tex, strength, geometry == "plane"))
    doc.extensionsUsed = [SPECULAR] + ([EMISSIVE_STRENGTH] if strength > 1.0 else [])
    blob.data += b"\0" * (-len(blob.data) % _ALIGN)
    doc.buffers.append(gl.Buffer(byteLength=len(blob.data)))
    return doc, bytes(blob.data), pngs


def gltf_bytes(maps: PbrMaps, *, geometry: str = "sphere", normal: bool | str = True,
               detail: int = 64) -> bytes:
    """The .glb file of ``maps`` on ``geometry`` (module doc), as bytes."""
    doc, data, _ = build_gltf(maps, geometry=geometry, normal=normal, detail=detail)
    doc.set_binary_blob(data)
    return b"".join(doc.save_to_bytes())


def write_gltf(maps: PbrMaps, path, *, geometry: str = "sphere", binary: bool | None = None,
               normal: bool | str = True, detail: int = 64) -> list[Path]:
    """Write ``maps`` on ``geometry`` (sphere, plane, cube, torus) as glTF 2.0: a .glb when
    ``binary`` (None: from the suffix, .glb or .gltf), else .gltf + .bin + PNGs beside it.
    ``normal=False`` leaves the normal map out ("opengl", glTF's only convention, is True).
    Returns the files written, ``path`` first."""
    path = Path(path)
    if binary is None:
        suffix = path.suffix.lower()
        if suffix not in (".glb", ".gltf"):
            raise ValueError(f"cannot tell glTF from GLB by the suffix of {path.name!r}: "
                             "use .glb or .gltf, or pass binary=")
        binary = suffix == ".glb"
    path.parent.mkdir(parents=True, exist_ok=True)
    if binary:
        write_atomic(path, gltf_bytes(maps, geometry=geometry, normal=normal, detail=detail))
        return [path]
    name = path.stem.replace("{", "{{").replace("}", "}}") + "_{channel}.png"
    doc, data, pngs = build_gltf(maps, geometry=geometry, normal=normal, detail=detail,
                                 image_files=name)
    written = []
    for channel, png in pngs.items():  # the referenced files first, the .gltf last
        written.append(write_atomic(path.with_name(name.format(channel=channel)), png))
    bin_path = write_atomic(path.with_name(f"{path.stem}.bin"), data)
    doc.buffers[0].uri = quote(bin_path.name)
    write_text_atomic(path, doc.gltf_to_json() + "\n")
    return [path, *written, bin_path]
