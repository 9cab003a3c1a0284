"""Engine-ready texture sets from ``PbrMaps``: one image per map, named
``<name>_<channel>.<ext>`` (``name`` the graph's, made file-safe), and a manifest.

| channel | file | encoding |
|---|---|---|
| basecolor | PNG 8-bit sRGB, RGB (RGBA with opacity as alpha unless OPAQUE) | kd |
| roughness, metallic | PNG 8-bit linear grey | (2 / (n + 2)) ** 0.25; 0 |
| orm | PNG 8-bit linear RGB: R occlusion = 1, G roughness, B metallic | glTF / Unreal packing |
| normal | PNG 8-bit linear RGB (N + 1) / 2, OpenGL (+y up, glTF) or DirectX (green flipped) | |
| height | PNG 16-bit linear, value = offset + texel * scale (+ EXR float) | surface units |
| emission | PNG 8-bit sRGB (+ EXR float with openexr when above 1 anywhere) | Ie |
| specular | PNG 8-bit sRGB | ks (KHR_materials_specular colour) |
| opacity | PNG 8-bit linear grey | |

Maps a graph does not set (a flat normal, no height, no emission) are left out unless
``complete``. Every PNG is written atomically; the set's manifest.json lists each file with
its encoding.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from texgraph.core.fileio import write_atomic, write_text_atomic
from texgraph.images.imagecodec import encode_png

from .pbr import PbrMaps

CHANNELS = ("basecolor", "roughness", "metallic", "orm", "normal", "height", "emission",
            "specular", "opacity")
NORMAL_CONVENTIONS = ("opengl", "directx")
PATTERN = "{name}_{channel}"


def file_stem(name: str) -> str:
    """A file-safe version of a graph name: letters, digits, - and _ (others become _)."""
    stem = re.sub(r"[^\w\-]+", "_", name, flags=re.ASCII).strip("_")
    return stem or "material"


def orm(maps: PbrMaps) -> np.ndarray:
    """(H, W, 3) occlusion (1), roughness, metallic: glTF's metallicRoughnessTexture reads G
    and B of this, and engines that pack occlusion read R."""
    return np.stack([np.ones_like(maps.roughness), maps.roughness, maps.metallic], axis=-1)


def normal_texels(maps: PbrMaps, convention: str = "opengl") -> np.ndarray:
    """(H, W, 3) in [0, 1]: (N + 1) / 2, green flipped for DirectX."""
    if convention not in NORMAL_CONVENTIONS:
        raise ValueError(f"normal convention must be one of {', '.join(NORMAL_CONVENTIONS)}, "
                         f"got {convention!r}")
    n = maps.normal if maps.normal is not None else np.broadcast_to(
        np.array([0.0, 0.0, 1.0], np.float32), (maps.height, maps.width, 3))
    n = np.array(n, np.float32)
    if convention == "directx":
        n[..., 1] = -n[..., 1]
    return (n + 1.0) * 0.5


def height_range(maps: PbrMaps) -> tuple[float, float]:
    """(offset, scale) of the 16-bit height texels: value = offset + texel * scale."""
    h = maps.height_map
    lo, hi = float(h.min()), float(h.max())
    return lo, (hi - lo if hi > lo else 1.0)


def texture_png(maps: PbrMaps, channel: str, normal: str = "opengl") -> tuple[bytes, dict]:
    """PNG bytes and the manifest entry of one channel of the set."""
    if channel == "basecolor":
        px = maps.base_color
        if maps.alpha_mode != "OPAQUE":
            px = np.concatenate([px, maps.opacity[..., None]], axis=-1)
        return encode_png(px, 8, True), {"encoding": "srgb", "bits": 8,
                                         "alpha": maps.alpha_mode != "OPAQUE"}
    if channel in ("roughness", "metallic", "opacity"):
        return encode_png(getattr(maps, channel), 8, False), {"encoding": "linear", "bits": 8}
    if channel == "orm":
        return encode_png(orm(maps), 8, False), {"encoding": "linear", "bits": 8,
                                                 "packing": "R occlusion, G roughness, B metallic"}
    if channel == "normal":
        return encode_png(normal_texels(maps, normal), 8, False), {
            "encoding": "(N+1)/2", "bits": 8, "convention": normal}
    if channel == "height":
        lo, span = height_range(maps)
        return encode_png((maps.height_map - lo) / span, 16, False), {
            "encoding": "linear", "bits": 16, "offset": lo, "scale": span, "unit": "surface units"}
    if channel == "emission":
        return encode_png(maps.emission, 8, True), {"encoding": "srgb", "bits": 8,
                                                    "clipped": bool(np.any(maps.emission > 1.0))}
    if channel == "specular":
        return encode_png(maps.specular_color, 8, True), {"encoding": "srgb", "bits": 8}
    raise ValueError(f"unknown texture channel {channel!r}; one of {', '.join(CHANNELS)}")


def gltf_specular_png(maps: PbrMaps) -> bytes:
    """KHR_materials_specular's texture pair as one RGBA PNG: RGB the specular colour
    ks / max(ks) (sRGB, specularColorTexture), A the strength max(ks) (linear,
    specularTexture). Then F0 = 0.04 ks as before, and f90 = max(ks), so ks = 0 reflects
    nothing at grazing angles either (with strength 1 it would keep f90 = 1)."""
    ks = maps.specular_color.astype(np.float64)
    strength = ks.max(axis=-1)
    colour = np.where(strength[..., None] > 0.0, ks / np.maximum(strength[..., None], 1e-12), 1.0)
    return encode_png(np.concatenate([colour, strength[..., None]], axis=-1), 8, True)


def set_channels(maps: PbrMaps, complete: bool = False) -> list[str]:
    """The channels a set holds: all with ``complete``, else without the maps that carry
    nothing (no normal or height set, emission black everywhere, opacity 1 everywhere)."""
    if complete:
        return [c for c in CHANNELS if c != "height" or maps.height_map is not None]
    out = ["basecolor", "roughness", "metallic", "orm"]
    if maps.normal is not None:
        out.append("normal")
    if maps.height_map is not None:
        out.append("height")
    if np.any(maps.emission > 0.0):
        out.append("emission")
    out.append("specular")
    if maps.alpha_mode != "OPAQUE":
        out.append("opacity")
    return out


def _exr(path: Path, array: np.ndarray) -> bool:
    """Write float32 ``array`` as OpenEXR when the ``openexr`` package is present."""
    try:
        import OpenEXR
    except ImportError:
        return False
    a = np.ascontiguousarray(array, np.float32)
    channels = {"Y": a} if a.ndim == 2 else {"RGB": a}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    tmp = path.with_name(path.name + ".part")
    with OpenEXR.File(header, channels) as f:
        f.write(str(tmp))
    tmp.replace(path)
    return True


def write_texture_set(maps: PbrMaps, folder, *, normal: str = "opengl", complete: bool = False,
                      exr: bool = True, pattern: str = PATTERN) -> dict:
    """Write the set into ``folder``; returns the manifest (also written as manifest.json)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = file_stem(maps.name)
    manifest = {"name": maps.name, "width": maps.width, "height": maps.height,
                "alpha_mode": maps.alpha_mode, "normal_convention": normal,
                "pattern": pattern + ".png", "channels": {}, **maps.extras}
    for channel in set_channels(maps, complete):
        data, entry = texture_png(maps, channel, normal)
        path = folder / f"{pattern.format(name=stem, channel=channel)}.png"
        write_atomic(path, data)
        entry["file"] = path.name
        float_map = {"height": maps.height_map, "emission": maps.emission}.get(channel)
        wants_float = channel == "height" or (channel == "emission" and entry["clipped"])
        if exr and float_map is not None and wants_float:
            exr_path = path.with_suffix(".exr")
            if _exr(exr_path, float_map):
                entry["exr"] = exr_path.name
        manifest["channels"][channel] = entry
    write_text_atomic(folder / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    return manifest
