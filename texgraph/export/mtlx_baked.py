"""The ``baked`` MaterialX flavour: exact, every shader input from the baked texture set.

``pbr.pbr_maps`` bakes the graph and ``textures.write_texture_set`` writes the set into the
document's texture folder (``<stem>_textures/``, manifest.json included). The nodegraph then
reads it:

| shader input | source | node |
|---|---|---|
| base colour | ``<name>_basecolor.png`` (8-bit sRGB) | ``image`` color3, colorspace srgb_texture |
| roughness | ``<name>_roughness.png`` (8-bit linear) | ``image`` float |
| specular colour | ``<name>_specular.png`` (8-bit sRGB) | ``image`` color3, srgb_texture |
| emission | ``<name>_emission.png`` (8-bit sRGB; or ``*_emission_scaled.png``) | ``image`` color3 |
| opacity | ``<name>_opacity.png`` (8-bit linear, only when not OPAQUE) | ``image`` float |
| normal | ``<name>_normal.png`` ((N + 1) / 2, OpenGL) | ``image`` vector3 -> ``normalmap`` |

Emission above 1 is written as Ie / peak (``<name>_emission_scaled.png``), the peak becoming
standard_surface's ``emission`` weight and gltf_pbr's ``emissive_strength`` (the glTF export's
rule). A map that is the same at every texel (``PbrMaps.constant``) is a value instead of an image,
always: roughness from a constant shininess n is (2 / (n + 2))^(1/4) in float64, and black
emission or OPAQUE opacity leave their inputs at the shaders' defaults. The set still holds
those textures (it is complete for engines); the document just does not read them. Images
use MaterialX's defaults otherwise: periodic wrap (a tileable graph tiles) and linear
filtering.
"""

from __future__ import annotations

import numpy as np

from texgraph.core.fileio import write_atomic
from texgraph.images.imagecodec import encode_png

from .mtlx import Builder, Files, Surface, color3
from .pbr import pbr_maps, roughness_from_shininess
from .textures import file_stem, write_texture_set

SOURCES = {"base_color": "diffuse", "roughness": "shininess", "specular_color": "specular",
           "emission": "emission", "opacity": "opacity", "normal": "normal"}


def f32(v):
    """A float32 map value as the shortest decimal that rounds to it (0.04, not 0.0399999991)."""
    if isinstance(v, list):
        return [f32(x) for x in v]
    return float(str(np.float32(v)))


def build(graph, b: Builder, files: Files, size: int, time: float, tileable: bool) -> Surface:
    """Bake ``graph`` to the texture set and wire it to the shaders (module doc)."""
    maps = pbr_maps(graph, size, time, tileable=tileable)
    manifest = write_texture_set(maps, files.folder)
    for entry in manifest["channels"].values():
        files.written += [files.folder / entry[k] for k in ("file", "exr") if k in entry]
    files.written.append(files.folder / "manifest.json")
    baked: list[str] = []

    def image(channel: str, type: str, srgb: bool, input_name: str, path=None):
        path = path or files.folder / manifest["channels"][channel]["file"]
        baked.append(f"outputs.{SOURCES[input_name]}")
        return files.image(b, path, type, srgb, f"{channel}_image",
                           f"texgraph baked {channel} texture ({'sRGB' if srgb else 'linear'})")

    def const(name: str):
        v = maps.constant(name)
        return None if v is None else f32(v)

    base = const("base_color")
    base_color = color3(base) if base is not None else image("basecolor", "color3", True,
                                                             "base_color")
    n = maps.constant("shininess")
    roughness = (float(roughness_from_shininess(np.float64(n))) if n is not None
                 else image("roughness", "float", False, "roughness"))
    spec = const("specular_color")
    specular = color3(spec) if spec is not None else image("specular", "color3", True,
                                                           "specular_color")
    emission, strength = None, 1.0
    peak = float(maps.emission.max()) if maps.emission.size else 0.0
    glow = const("emission")
    if peak > 0.0 and glow is not None:
        emission = color3(glow)
    elif peak > 1.0:
        scaled = files.path(f"{file_stem(maps.name)}_emission_scaled.png")
        write_atomic(scaled, encode_png(maps.emission / np.float32(peak), 8, True))
        files.written.append(scaled)
        emission, strength = image("emission", "color3", True, "emission", scaled), peak
    elif peak > 0.0:
        emission = image("emission", "color3", True, "emission")
    opacity = 1.0
    if maps.alpha_mode != "OPAQUE":
        alpha = const("opacity")
        opacity = alpha if alpha is not None else image("opacity", "float", False, "opacity")
    normal = None
    if maps.normal is not None:
        texels = image("normal", "vector3", False, "normal")
        baked[-1:] = [f"outputs.{c}" for c in ("normal", "height") if c in graph.outputs]
        normal = b.node("normalmap", "vector3", "normalmap", **{"in": texels}, scale=1.0)
    return Surface(base_color, roughness, specular, emission, strength, opacity,
                   maps.alpha_mode, normal, {"native": {}, "baked": sorted(set(baked)),
                                             "approximations": []})
