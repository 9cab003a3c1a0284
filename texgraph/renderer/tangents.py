"""Per-vertex tangents for meshes: MikkTSpace's ``genTangSpaceDefault`` reproduced per
triangle corner (the convention normal maps baked by other tools assume; mesh.py's module
doc says how and where it differs), and area-weighted smooth normals. The work is done by
the numba kernels of texgraph.kernels.tangents; this module fixes dtypes and layout."""

from __future__ import annotations

import numpy as np

from texgraph.kernels.tangents import mikktspace, smooth_normals_kernel


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, np.float64)


def _faces(faces: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(faces, np.int64)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v / |v| where |v| > 0 else 0, |v|), along the last axis."""
    n = np.sqrt(_dot(v, v))
    return v / np.where(n > 0, n, 1.0)[..., None], n


def _smooth_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (a vertex whose sum cancels takes one adjacent face's;
    one no face uses is 0), (V, 3) float64."""
    out = np.empty((len(positions), 3))
    smooth_normals_kernel(_f64(positions), _faces(faces), out)
    return out


def generate_tangents(positions: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                      uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MikkTSpace tangents (module doc) -> ``(tangents (V', 4), faces' (F, 3) int32, remap
    (V',))``: new vertex i copies old vertex ``remap[i]`` (V' > V only where a vertex is used
    by triangles of both uv orientations). ``normals`` unit length, uv v up, all finite."""
    return mikktspace(_f64(positions), _faces(faces), _f64(normals), _f64(uv))
