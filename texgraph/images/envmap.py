"""Environment-map lookups by direction: lat-long (equirectangular) and cube crosses.

Directions are world-space (N, 3) vectors with +y up; they need not be normalised. A zero or
non-finite direction returns black. Results are linear RGB (N, 3) float32, bilinear at level
0 unless ``lod`` > 0 (a uniform blur: trilinear at that MIP level, for glossy reflections).

Lat-long (any aspect, usually 2:1): u = 0.5 + atan2(d.x, -d.z) / (2 pi),
v = 0.5 + asin(d.y) / pi, so the image centre looks along -z, +x is to its right (u = 0.75),
the top row is straight up. u repeats across the seam at +z; v clamps at the poles.

Cube cross, detected from the aspect: 4:3 horizontal, 3:4 vertical (face size f = W/4 or
W/3). Faces are drawn as seen from inside the cube::

    horizontal:       [+Y]              vertical:    [+Y]
                [-X]  [-Z]  [+X]  [+Z]         [-X]  [-Z]  [+X]
                      [-Y]                           [-Y]
                                                     [+Z]   (upside down)

Side faces have +y up; -Z has +x to the right, +X has +z, +Z has -x, -X has -z. +Y and -Y
have +x to the right and touch -Z along its top and bottom edge. In the vertical cross +Z
continues below -Y, so it is rotated 180 degrees (+x right, -y up). Lookups stay inside a
face (clamped half a texel from its edges), so empty cross regions never bleed in.
"""

from __future__ import annotations

import numpy as np

from texgraph.kernels.sample import sample

# Faces are coded 2 * axis + (component <= 0): 0..5 = +x, -x, +y, -y, +z, -z.
# (column, row) of each face in the cross, in face units:
_CROSS = {"horizontal": np.array([(2, 1), (0, 1), (1, 0), (1, 2), (3, 1), (1, 1)], np.float64),
          "vertical": np.array([(2, 1), (0, 1), (1, 0), (1, 2), (1, 3), (1, 1)], np.float64)}


def _directions(directions) -> tuple[np.ndarray, np.ndarray]:
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    ok = np.isfinite(length) & (length > 0.0)
    unit = np.where(ok[:, None], d / np.where(ok, length, 1.0)[:, None], [0.0, 0.0, -1.0])
    return unit, ok


def _lookup(image, uv, lod: float, wrap) -> np.ndarray:
    pyr = getattr(image, "mips", image)
    n = uv.shape[0]
    if lod > 0.0:
        dx = np.zeros((n, 2))
        dx[:, 0] = 2.0 ** float(lod) / pyr.width
        return sample(pyr, uv, dx, dx, "trilinear", wrap)
    return sample(pyr, uv, None, None, "bilinear", wrap)


def _latlong_uv(d: np.ndarray) -> np.ndarray:
    """uv (N, 2) of unit directions d (N, 3)."""
    u = 0.5 + np.arctan2(d[:, 0], -d[:, 2]) / (2.0 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[:, 1], -1.0, 1.0)) / np.pi
    return np.stack([u, v], axis=1)


def latlong_uv(directions) -> np.ndarray:
    """uv (N, 2) of directions in a lat-long map (see module doc)."""
    return _latlong_uv(_directions(directions)[0])


def sample_latlong(image, directions, lod: float = 0.0) -> np.ndarray:
    """Linear RGB (N, 3) float32 of a lat-long environment ``image`` towards ``directions``."""
    d, ok = _directions(directions)
    rgb = _lookup(image, _latlong_uv(d), lod, ("repeat", "clamp"))[:, :3]
    return np.where(ok[:, None], rgb, 0.0).astype(np.float32)


def cross_layout(width: int, height: int) -> tuple[str, int]:
    """("horizontal" | "vertical", face size) of a cube cross, from its aspect ratio."""
    if width * 3 == height * 4 and width % 4 == 0:
        return "horizontal", width // 4
    if width * 4 == height * 3 and width % 3 == 0:
        return "vertical", width // 3
    raise ValueError(f"a cube cross must be 4:3 (horizontal) or 3:4 (vertical) with whole "
                     f"faces, got {width}x{height}")


def _face_coords(d: np.ndarray, layout: str):
    """Face code per direction (see ``_CROSS``) and face coordinates s (right), t (up) in
    [0, 1]. Ties between components go to the first axis."""
    rows = np.arange(d.shape[0])
    ad = np.abs(d)
    axis = np.argmax(ad, axis=1)
    ma = np.maximum(ad[rows, axis], 1e-300)
    x, y, z = d[:, 0] / ma, d[:, 1] / ma, d[:, 2] / ma
    face = 2 * axis + ~(d[rows, axis] > 0)
    back_s, back_t = (-x, y) if layout == "horizontal" else (x, -y)  # +z: vertical is rotated
    s = np.choose(face, (z, -z, x, x, back_s, x))
    t = np.choose(face, (y, y, z, -z, back_t, y))
    return face, 0.5 * (s + 1.0), 0.5 * (t + 1.0)


def sample_cube_cross(image, directions, lod: float = 0.0) -> np.ndarray:
    """Linear RGB (N, 3) float32 of a cube-cross environment ``image`` towards ``directions``.
    ``lod`` > 0 blurs with the image's MIP chain (faces mix slightly at their edges)."""
    pyr = getattr(image, "mips", image)
    layout, f = cross_layout(pyr.width, pyr.height)
    d, ok = _directions(directions)
    face, s, t = _face_coords(d, layout)
    col, row = _CROSS[layout][face].T
    # pixel coordinates inside the face, kept half a texel from its edges
    px = col * f + np.clip(s * f, 0.5, f - 0.5)
    py = row * f + np.clip((1.0 - t) * f, 0.5, f - 0.5)
    uv = np.stack([px / pyr.width, 1.0 - py / pyr.height], axis=1)
    rgb = _lookup(pyr, uv, lod, "clamp")[:, :3]
    return np.where(ok[:, None], rgb, 0.0).astype(np.float32)
