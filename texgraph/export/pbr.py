"""Phong / Blinn-Phong channels -> the metallic-roughness PBR maps every exporter writes.

The mapping (docs/export.md):

* base colour = kd (linear RGB), metallic = 0 (a Phong material is a dielectric with a
  coloured specular layer), occlusion = 1;
* roughness from the specular exponent n: Blinn-Phong's lobe cos^n(theta_h) matches a
  Beckmann / GGX lobe of slope alpha with n = 2 / alpha^2 - 2, and glTF's roughness is
  sqrt(alpha), so roughness = (2 / (n + 2)) ** (1/4) (n = 0 -> 1, n = 32 -> 0.49,
  n = 1000 -> 0.21);
* ks -> KHR_materials_specular's specular colour (the strength factor 1), and the original
  Phong values travel in ``extras``;
* emission = Ie, alpha = opacity: OPAQUE when opacity is 1 at every texel, MASK when it is
  only ever 0 or 1, BLEND otherwise;
* the tangent-space normal map (+x along +u, +y along +v: glTF's / OpenGL's convention)
  combines the graph's normal channel with its height channel as the renderer's bump does
  (Blinn 1978: N' = N - s (dh/ds_T T + dh/ds_B B)), the arc lengths taken for a texture that
  spans ``surface_size`` x ``surface_size`` surface units (2: the preview plane [-1, 1]^2, on
  which it is exact).

Texel rows run top to bottom: row 0 is v = 1 (``texgraph.bake``'s grid), which is also where
glTF's texcoord t = 0 is (t = 1 - v).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from texgraph import api
from texgraph.core.channels import CHANNELS

MAX_SHININESS = 1.0e4


def roughness_from_shininess(n):
    """glTF roughness sqrt(alpha) for a Blinn-Phong exponent n (alpha^2 = 2 / (n + 2))."""
    n = np.clip(np.nan_to_num(np.asarray(n, np.float64), nan=0.0), 0.0, MAX_SHININESS)
    return (2.0 / (n + 2.0)) ** 0.25


def shininess_from_roughness(r):
    """The inverse: n = 2 / r^4 - 2 (r clipped to the exponents texgraph accepts)."""
    r = np.clip(np.asarray(r, np.float64), roughness_from_shininess(MAX_SHININESS), 1.0)
    return 2.0 / r ** 4 - 2.0


def alpha_mode(opacity: np.ndarray) -> str:
    """OPAQUE (1 everywhere), MASK (only 0 and 1) or BLEND, from the opacity texels."""
    if np.all(opacity >= 1.0):
        return "OPAQUE"
    if np.all((opacity <= 0.0) | (opacity >= 1.0)):
        return "MASK"
    return "BLEND"


def height_normals(height: np.ndarray, strength: float = 1.0, surface_size: float = 2.0,
                   tileable: bool = False) -> np.ndarray:
    """(H, W, 3) unit tangent-space normals of a bump height field (H, W) in surface units.

    Central differences in the texture (one-sided at the border unless ``tileable``, where
    they wrap), per unit of arc length: a texel is ``surface_size / W`` wide."""
    h = np.asarray(height, np.float64)
    rows, cols = h.shape
    if tileable:
        du = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / 2.0
        dv = (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)) / 2.0  # row 0 is the top: +v
    else:
        du = np.gradient(h, axis=1) if cols > 1 else np.zeros_like(h)
        dv = -np.gradient(h, axis=0) if rows > 1 else np.zeros_like(h)
    gu = du / (surface_size / cols) * strength
    gv = dv / (surface_size / rows) * strength
    n = np.stack([-gu, -gv, np.ones_like(h)], axis=-1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(np.float32)


def combine_normals(normal: np.ndarray | None, bumped: np.ndarray | None) -> np.ndarray | None:
    """A normal-map channel with a bump on top, in tangent space (the bump tilts the mapped
    normal in the mapped frame, as the renderer applies one after the other)."""
    if normal is None:
        return bumped
    nm = np.asarray(normal, np.float64).copy()
    nm[..., 2] = np.maximum(nm[..., 2], 0.0)  # the renderer clamps z < 0 to 0
    length = np.linalg.norm(nm, axis=-1, keepdims=True)
    nm = np.where(length > 1e-12, nm / np.maximum(length, 1e-12), (0.0, 0.0, 1.0))
    if bumped is None:
        return nm.astype(np.float32)
    # the bump's tangent offsets (-s gu, -s gv) / z, applied in the mapped normal's frame
    b = np.asarray(bumped, np.float64)
    gu, gv = -b[..., 0] / b[..., 2], -b[..., 1] / b[..., 2]
    t = np.zeros_like(nm)
    t[..., 0] = 1.0
    t = t - nm * nm[..., :1]
    t /= np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
    bt = np.cross(nm, t)
    out = nm - gu[..., None] * t - gv[..., None] * bt
    return (out / np.linalg.norm(out, axis=-1, keepdims=True)).astype(np.float32)


@dataclass
class PbrMaps:
    """One material's maps at ``width`` x ``height`` (row 0 at the top; linear values)."""

    name: str
    width: int
    height: int
    base_color: np.ndarray          # (H, W, 3) kd in [0, 1]
    roughness: np.ndarray           # (H, W) in [0, 1]
    metallic: np.ndarray            # (H, W) zeros
    specular_color: np.ndarray      # (H, W, 3) ks in [0, 1]
    emission: np.ndarray            # (H, W, 3) >= 0 (may exceed 1)
    opacity: np.ndarray             # (H, W) in [0, 1]
    shininess: np.ndarray           # (H, W) the Phong exponent n
    normal: np.ndarray | None       # (H, W, 3) unit, tangent space; None: flat
    height_map: np.ndarray | None   # (H, W) the bump height, surface units; None: unset
    alpha_mode: str = "OPAQUE"
    set_channels: tuple[str, ...] = ()  # the channels the graph sets
    tileable: bool = False  # the graph repeats in u and v (export.tiles): textures tile
    extras: dict = field(default_factory=dict)

    def constant(self, name: str, tol: float = 0.0):
        """The value of map ``name`` when it is the same at every texel (a float or an RGB
        list), else None: constant maps become factors instead of textures."""
        a = getattr(self, name)
        if a is None:
            return None
        flat = a.reshape(-1, a.shape[-1]) if a.ndim == 3 else a.reshape(-1)
        first = flat[0]
        if np.all(np.abs(flat - first) <= tol):
            return [float(x) for x in first] if np.ndim(first) else float(first)
        return None


def pbr_maps(graph, size: int | tuple[int, int], time: float = 0.0, *, bump_strength: float = 1.0,
             surface_size: float = 2.0, tileable: bool = False, supersample: int = 1,
             engine=None) -> PbrMaps:
    """Bake ``graph`` (a Graph, dict or path) at ``size`` and map it to PBR (module doc)."""
    g = api.load(graph) if not hasattr(graph, "outputs") else graph
    w, h = (size, size) if isinstance(size, int) else size
    names = ["diffuse", "specular", "shininess", "emission", "opacity"]
    bumps = "height" in g.outputs and bump_strength != 0.0
    names += [c for c in ("normal",) if c in g.outputs] + (["height"] if bumps else [])
    kw = {"engine": engine} if engine is not None else {}
    img = api.bake(g, w, h, time, names, supersample=supersample, **kw)
    for name in names:  # channels are clamped by the engine; be explicit about NaN here too
        img[name] = np.nan_to_num(img[name], nan=0.0, posinf=0.0, neginf=0.0)
    bumped = height_normals(img["height"], bump_strength, surface_size, tileable) if bumps else None
    normal = combine_normals(img.get("normal"), bumped)
    n = np.clip(img["shininess"], 0.0, MAX_SHININESS).astype(np.float32)
    opacity = np.clip(img["opacity"], 0.0, 1.0).astype(np.float32)
    maps = PbrMaps(
        name=g.name or "material", width=w, height=h,
        base_color=np.clip(img["diffuse"], 0.0, 1.0).astype(np.float32),
        roughness=roughness_from_shininess(n).astype(np.float32),
        metallic=np.zeros((h, w), np.float32),
        specular_color=np.clip(img["specular"], 0.0, 1.0).astype(np.float32),
        emission=np.maximum(img["emission"], 0.0).astype(np.float32),
        opacity=opacity, shininess=n, normal=normal,
        height_map=img["height"].astype(np.float32) if bumps else None,
        alpha_mode=alpha_mode(opacity), set_channels=tuple(c for c in CHANNELS if c in g.outputs),
        tileable=bool(tileable))
    maps.extras = {"texgraph": {
        "graph": maps.name, "time": float(time), "size": [w, h],
        "mapping": "roughness = (2 / (n + 2)) ** 0.25, metallic = 0, ks -> KHR_materials_specular",
        "phong": {k: v for k, v in (("kd", maps.constant("base_color")),
                                    ("ks", maps.constant("specular_color")),
                                    ("n", maps.constant("shininess"))) if v is not None},
        "bump": {"strength": bump_strength, "surface_size": surface_size} if bumps else None}}
    return maps
