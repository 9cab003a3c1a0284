"""Triangle meshes of the preview scene's shapes, with the preview's uv mapping, for exporters.

The shapes and their uv (texgraph.renderer.scene / geometry, object space, y up):

* ``sphere``: the unit sphere, lat-long: u = 0.5 + phi / 2 pi with phi = atan2(x, z) (u = 0.5
  faces +z), v = 1 - theta / pi with theta the angle from +y (v = 1 at the +y pole);
* ``plane``: [-1, 1]^2 at z = 0 facing +z, uv = ((x + 1) / 2, (y + 1) / 2);
* ``cube``: [-1, 1]^3, each face the whole uv square, u and v along the face axes of
  geometry._CUBE (u x v = the outward normal);
* ``torus``: around the y axis, major radius 1, minor 0.4: u = 0.5 + phi / 2 pi (u = 0.5 at
  +z), v = 0.5 + psi / 2 pi with psi the angle around the tube (v = 0.5 on the outside).

Every shape is a grid of (u, v) patches whose tangent T = dp/du, bitangent B = dp/dv and
outward normal N = T x B are orthonormal, so the arrays follow glTF's rules directly:
texcoords are (u, 1 - v) (glTF's t runs down the image, row 0 = v 1), tangents are
(T, w) with w = +1 so that cross(N, T) * w = B points along +v (the normal map's +y, OpenGL
convention), and triangles wind counter-clockwise seen from outside (glTF's front faces).
Seams carry duplicated vertices: the sphere and torus at u = 0 / 1 (and the torus at
v = 0 / 1), the sphere's poles one vertex per triangle (its u at the triangle's centre, so
no triangle is degenerate), and the cube's edges (each face has its own vertices).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("sphere", "plane", "cube", "torus")
MAJOR_RADIUS, MINOR_RADIUS = 1.0, 0.4  # the preview torus's defaults
_TWO_PI = 2.0 * np.pi

# cube faces +x, -x, +y, -y, +z, -z: (normal, u axis, v axis), as texgraph.renderer.geometry
_CUBE = np.array([
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]], [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
    [[0, 1, 0], [1, 0, 0], [0, 0, -1]], [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
    [[0, 0, 1], [1, 0, 0], [0, 1, 0]], [[0, 0, -1], [-1, 0, 0], [0, 1, 0]]], np.float64)


@dataclass
class Mesh:
    """Vertex arrays (N rows) and triangle indices (M = 3 x triangles), object space."""

    kind: str
    positions: np.ndarray   # (N, 3) float32
    normals: np.ndarray     # (N, 3) float32, unit, outward
    texcoords: np.ndarray   # (N, 2) float32, glTF (s, t) = (u, 1 - v)
    tangents: np.ndarray    # (N, 4) float32, unit xyz along +u, w = +-1 (module doc)
    indices: np.ndarray     # (M,) uint32, counter-clockwise front faces

    @property
    def uv(self) -> np.ndarray:
        """(N, 2) texgraph's (u, v) of each vertex (v up)."""
        return np.stack([self.texcoords[:, 0], 1.0 - self.texcoords[:, 1]], axis=1)


def _grid_indices(cols: int, rows: int, offset: int = 0) -> np.ndarray:
    """Two CCW triangles per cell of a (rows + 1) x (cols + 1) vertex grid laid out row-major
    with u along a row and v increasing from row to row (CCW in the (u, v) plane is CCW seen
    from N = T x B)."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = (r * (cols + 1) + c).ravel() + offset
    b, d = a + 1, a + cols + 1
    e = d + 1
    return np.stack([a, b, e, a, e, d], axis=1).ravel()


def _uv_grid(cols: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.linspace(0.0, 1.0, cols + 1), np.linspace(0.0, 1.0, rows + 1))
    return u.ravel(), v.ravel()


def _sphere(segments: int, rings: int):
    # interior rings as a grid; each pole gets one vertex per segment, at the segment's centre u
    u, v = _uv_grid(segments, rings - 2)
    v = 1.0 / rings + v * (rings - 2) / rings
    pole_u = (np.arange(segments) + 0.5) / segments
    u = np.concatenate([pole_u, u, pole_u])
    v = np.concatenate([np.zeros(segments), v, np.ones(segments)])
    theta, phi = np.pi * (1.0 - v), _TWO_PI * (u - 0.5)
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    st[[*range(segments), *range(len(v) - segments, len(v))]] = 0.0  # exactly on the poles
    n = np.stack([st * sp, ct, st * cp], axis=1)
    t = np.stack([cp, np.zeros_like(u), -sp], axis=1)
    b = np.stack([-ct * sp, st, -ct * cp], axis=1)
    first = segments  # index of the first grid vertex
    grid = _grid_indices(segments, rings - 2, first)
    j = np.arange(segments)
    bottom = np.stack([j, first + j + 1, first + j], axis=1).ravel()  # v = 0 pole (-y)
    top_row = first + (rings - 2) * (segments + 1)
    top_pole = first + (rings - 1) * (segments + 1)
    top = np.stack([top_row + j, top_row + j + 1, top_pole + j], axis=1).ravel()
    return n, n, t, b, u, v, np.concatenate([bottom, grid, top])


def _plane(cells: int):
    u, v = _uv_grid(cells, cells)
    ones, zeros = np.ones_like(u), np.zeros_like(u)
    p = np.stack([2.0 * u - 1.0, 2.0 * v - 1.0, zeros], axis=1)
    n = np.stack([zeros, zeros, ones], axis=1)
    t = np.stack([ones, zeros, zeros], axis=1)
    b = np.stack([zeros, ones, zeros], axis=1)
    return p, n, t, b, u, v, _grid_indices(cells, cells)


def _cube(cells: int):
    u, v = _uv_grid(cells, cells)
    per_face = len(u)
    parts = []
    for face, (nrm, tu, tv) in enumerate(_CUBE):
        p = nrm + (2.0 * u - 1.0)[:, None] * tu + (2.0 * v - 1.0)[:, None] * tv
        parts.append((p, np.tile(nrm, (per_face, 1)), np.tile(tu, (per_face, 1)),
                      np.tile(tv, (per_face, 1)), _grid_indices(cells, cells, face * per_face)))
    p, n, t, b, idx = (np.concatenate(a) for a in zip(*parts, strict=True))
    return p, n, t, b, np.tile(u, 6), np.tile(v, 6), idx


def _torus(segments: int, sides: int):
    u, v = _uv_grid(segments, sides)
    phi, psi = _TWO_PI * (u - 0.5), _TWO_PI * (v - 0.5)
    sp, cp, ss, cs = np.sin(phi), np.cos(phi), np.sin(psi), np.cos(psi)
    ring = MAJOR_RADIUS + MINOR_RADIUS * cs
    p = np.stack([ring * sp, MINOR_RADIUS * ss, ring * cp], axis=1)
    n = np.stack([cs * sp, ss, cs * cp], axis=1)
    t = np.stack([cp, np.zeros_like(u), -sp], axis=1)
    b = np.stack([-ss * sp, cs, -ss * cp], axis=1)
    return p, n, t, b, u, v, _grid_indices(segments, sides)


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def mesh(kind: str = "sphere", detail: int = 64) -> Mesh:
    """The mesh of preview shape ``kind``. ``detail`` is the number of segments around the
    sphere and the torus (half as many rings / tube sides); the plane and the cube faces are
    split into ``max(1, detail // 16)`` cells per edge (their uv is linear: more cells only
    help per-vertex effects). The sphere at 64 has 64 x 32 segments: 2,143 vertices and
    3,968 triangles."""
    if kind not in KINDS:
        raise ValueError(f"geometry must be one of {', '.join(KINDS)}, got {kind!r}")
    detail = int(detail)
    if detail < 4:
        raise ValueError(f"detail must be at least 4, got {detail}")
    cells = max(1, detail // 16)
    build = {"sphere": lambda: _sphere(detail, max(3, detail // 2)),
             "plane": lambda: _plane(cells), "cube": lambda: _cube(cells),
             "torus": lambda: _torus(detail, max(3, detail // 2))}[kind]
    p, n, t, b, u, v, idx = build()
    n, t = _unit(n), _unit(t)
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), b) < 0.0, -1.0, 1.0)
    f32 = np.float32
    return Mesh(kind=kind, positions=np.ascontiguousarray(p, f32),
                normals=np.ascontiguousarray(n, f32),
                texcoords=np.ascontiguousarray(np.stack([u, 1.0 - v], axis=1), f32),
                tangents=np.ascontiguousarray(np.concatenate([t, w[:, None]], axis=1), f32),
                indices=np.ascontiguousarray(idx, np.uint32))
