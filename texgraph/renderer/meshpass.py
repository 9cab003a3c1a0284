"""Triangle meshes in the geometry pass: loading, ray casts, and the surface at each hit.

``geometry.build_pass`` casts a ``mesh`` geometry's object-space rays with :func:`cast` (the
numba BVH of texgraph/kernels/bvh.py, built once per mesh digest) and turns the covered ones
into surface samples with :func:`surface`: one kernel (texgraph/kernels/meshsurface.py) per
covered ray for the point, uv, frame and footprints (geometry._footprint's ray differentials,
on the hit triangle's plane).

Conventions (object space = the MeshData's: with ``normalize`` the mesh is centred and scaled
into the unit sphere; docs/scene.md, "Meshes"):

* A hit is a triangle id and barycentrics (b1, b2) of its vertices v1, v2 (v0 has b0 = 1 - b1
  - b2), refined in float64. p = b0 p0 + b1 p1 + b2 p2; uv likewise (texgraph's v-up uv).
* Outward = the side the vertex normals point to (the winding's right-hand normal when the
  file has no normals). A ray hitting the other side hit the back face (``side`` -1).
* Shading normal N: the normalised interpolated vertex normal, else the face normal.
* uv Jacobian of the triangle: with e1 = p1 - p0, e2 = p2 - p0 and the uv edges (du1, dv1),
  (du2, dv2), det = du1 dv2 - du2 dv1: dp/du = (dv2 e1 - dv1 e2) / det, dp/dv = (du1 e2 - du2
  e1) / det (exact on the flat triangle). Its inverse on the triangle's plane (face normal n):
  du = dp . (dp/dv x n) / c, dv = dp . (n x dp/du) / c, c = (dp/du x dp/dv) . n, maps the
  footprints dp to duv. A zero-area uv triangle (|det| <= 1e-12 of the squared uv edge
  lengths; every triangle when the mesh has no uv, whose uv are then 0) has dp/du = dp/dv =
  0 and inverse 0: footprint 0 in uv, never NaN.
* Tangent frame: T = the interpolated tangent (the file's or the generated MikkTSpace one),
  else dp/du of the triangle, Gram-Schmidt'ed against N; B = w N x T (w the tangent's sign,
  else the sign of (N x dp/du) . dp/dv). Without a usable tangent (degenerate uv),
  an arbitrary orthonormal frame around N (Duff et al. 2017). len_u = |dp/du|, len_v =
  |dp/dv|.
* Projected uv (``uv_projection`` ``spherical`` / ``box``, or ``auto`` on a mesh without uv):
  about the centre c of the mesh's bounding box, whose largest half side is H. ``spherical``
  is the analytic sphere's map of the direction q = p - c: u = 1/2 + atan2(q_x, q_z) / 2 pi,
  v = 1 - acos(q_y / |q|) / pi.
  ``box`` picks per triangle the axis its outward face normal is closest to and maps the
  other two coordinates as the analytic cube's face does: uv = 1/2 + (q . a_u, q . a_v) / 2H
  (so a cube mesh gets the analytic cube's uv, and any mesh's box faces span at most [0, 1]).
  The point's uv is the projection of the hit point; the Jacobian, footprints and tangent
  frame come from the triangle's vertices projected alike (spherical: their u unwrapped to
  within 1/2 of the point's, so the u = 0 / 1 seam does not widen the footprint; a vertex on
  the axis takes the mean u of the others). File tangents are ignored (they belong to the
  file's uv).
"""

from __future__ import annotations

import contextlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from texgraph.kernels.bvh import BVH, build_bvh
from texgraph.kernels.meshsurface import surface_kernel
from texgraph.kernels.parallel import run, threads
from texgraph.kernels.raster import project_kernel, raster_kernel
from texgraph.renderer.meshdata import MeshData
from texgraph.renderer.scene import Mesh, SceneError

ACCEL_BYTES = 1 << 30  # BVH bytes kept (the newest is always kept)
_URI_MEMO = 4  # data: URI meshes remembered by their string (skips decoding + hashing)


def with_mesh(geometry: Mesh, mesh: MeshData) -> Mesh:
    """A copy of ``geometry`` that renders ``mesh`` instead of loading ``source`` (Python API
    and tests; ``mesh.digest`` must identify its content, it keys every cache)."""
    g = geometry.model_copy()
    g._mesh = mesh
    return g


class _Cache:
    """A small thread-safe LRU bounded by entry count or bytes (keeps the newest)."""

    def __init__(self, max_items: int | None = None, max_bytes: int | None = None):
        self.max_items, self.max_bytes = max_items, max_bytes
        self.items: OrderedDict = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key):
        with self.lock:
            hit = self.items.get(key)
            if hit is not None:
                self.items.move_to_end(key)
            return hit

    def put(self, key, value, nbytes: int = 0):
        with self.lock:
            self.items[key] = (value, nbytes)
            self.items.move_to_end(key)
            while len(self.items) > 1 and (
                    (self.max_items is not None and len(self.items) > self.max_items)
                    or (self.max_bytes is not None
                        and sum(b for _, b in self.items.values()) > self.max_bytes)):
                self.items.popitem(last=False)
        return value

    def clear(self) -> None:
        with self.lock:
            self.items.clear()


_URIS = _Cache(max_items=_URI_MEMO)
_ACCEL = _Cache(max_bytes=ACCEL_BYTES)
_BOUNDS = _Cache(max_items=8)
PROJECTIONS = {"spherical": 1, "box": 2}  # kernel codes; 0 = the file's uv


def _root(base_dir):
    if base_dir is None:
        return contextlib.nullcontext()  # keep the caller's asset root (server, API)
    from texgraph.core.fileio import using_image_root

    return using_image_root(base_dir)


def mesh_data(geometry: Mesh) -> MeshData:
    """The MeshData a ``mesh`` geometry renders: the one given with :func:`with_mesh`, else
    ``texgraph.renderer.mesh.load_mesh`` (cached there by content; a data: URI also here by
    its text). Relative paths resolve in the scene file's folder, else the current asset
    root. Load errors become a SceneError on ``scene.geometry.source``."""
    if geometry._mesh is not None:
        return geometry._mesh
    src = geometry.source
    key = (src, geometry.uv_set, geometry.normalize, geometry.name)
    is_uri = src[:5].lower() == "data:"
    from texgraph.core import diagnostics

    if is_uri:
        hit = _URIS.get(key)
        if hit is not None:
            md, warnings = hit[0]
            for w in warnings:  # the load's repairs are told on every use, as on a load
                diagnostics.warn(w)
            return md
    from texgraph.renderer.mesh import load_mesh_report  # the loader needs trimesh

    try:
        with _root(geometry._base_dir):
            md, warnings = load_mesh_report(src, uv_set=geometry.uv_set,
                                            normalize=geometry.normalize, name=geometry.name)
    except (ValueError, OSError) as e:  # MeshError is a ValueError
        raise SceneError([("scene.geometry.source", str(e))]) from None
    for w in warnings:
        diagnostics.warn(w)
    if is_uri:
        _URIS.put(key, (md, warnings))
    return md


def mesh_key(geometry: Mesh) -> dict:
    """The geometry's part of a pass key: the content digest instead of the source text."""
    md = mesh_data(geometry)
    return {"type": "mesh", "digest": md.digest, "uv_set": geometry.uv_set,
            "normalize": geometry.normalize, "name": geometry.name,
            "rotation": list(geometry.rotation), "uv": uv_source(geometry, md)}


def uv_source(geometry: Mesh, md: MeshData) -> str:
    """Where the rendered uv come from: ``file``, or the projection (``spherical``, ``box``):
    ``auto`` projects spherically when the mesh has no uv."""
    if geometry.uv_projection == "auto":
        return "file" if md.uv is not None else "spherical"
    return geometry.uv_projection


def projection_frame(md: MeshData) -> tuple[float, float, float, float]:
    """(c_x, c_y, c_z, H) of the projections (module doc), once per mesh digest."""
    hit = _BOUNDS.get(md.digest)
    if hit is not None:
        return hit[0]
    p = md.positions
    lo, hi = (p.min(axis=0), p.max(axis=0)) if len(p) else (np.zeros(3), np.zeros(3))
    c, h = (lo + hi) / 2.0, float((hi - lo).max()) / 2.0
    frame = (float(c[0]), float(c[1]), float(c[2]), h if h > 1e-300 else 1.0)
    return _BOUNDS.put(md.digest, frame)


def bounding_radius(geometry: Mesh) -> float:
    """Radius of a sphere about the object origin that holds the mesh: 1 when normalized
    (the loader fits it into the unit sphere), else the largest vertex distance."""
    if geometry.normalize:
        return 1.0
    p = mesh_data(geometry).positions
    return max(float(np.sqrt(np.einsum("ij,ij->i", p, p).max())), 1e-12)


def accel(md: MeshData) -> BVH:
    """The BVH of a mesh, built once per digest (kept while ACCEL_BYTES allows)."""
    hit = _ACCEL.get(md.digest)
    if hit is not None:
        return hit[0]
    bvh = build_bvh(md.positions, md.faces)
    return _ACCEL.put(md.digest, bvh, bvh.nbytes)


def cast(md: MeshData, ro: np.ndarray, rd: np.ndarray, m: int):
    """Closest hits of m object-space rays (origins ro (m|1, 3), directions rd (m|1, 3)):
    (t along the normalised direction, -1 on a miss; triangle id; b1; b2)."""
    t, tri, b1, b2 = np.empty(m), np.empty(m, np.int32), np.empty(m), np.empty(m)
    accel(md).cast(ro, rd, t, tri, b1, b2)
    return t, tri, b1, b2


def raster(md: MeshData, ortho: bool, frame, width: int, height: int):
    """``cast`` for the W x H pixel-centre rays of the camera ``frame`` = (position, forward,
    right, up) in object space (geometry.object_frame), by rasterisation: the same hits
    (texgraph/kernels/raster.py) without the BVH."""
    o, f, r, u = (np.ascontiguousarray(v, np.float64) for v in frame)
    screen = np.empty((md.n_vertices, 3))
    run(project_kernel, md.n_vertices, md.positions, bool(ortho), o, f, r, u, int(width),
        int(height), screen)
    m = width * height
    t, tri, b1, b2 = np.empty(m), np.empty(m, np.int32), np.empty(m), np.empty(m)
    bands = 2 * threads()  # each band walks every triangle: a few bands, for load balance
    run(raster_kernel, int(height), md.positions, md.faces, screen, bool(ortho), o, f, r, u,
        int(width), int(height), t, tri, b1, b2, min_chunk=max(1, height // bands))
    return t, tri, b1, b2


@dataclass(frozen=True)
class Surface:
    """Per covered ray (N of them), object space: module doc. float32 unless noted."""

    p: np.ndarray  # (N, 3) float64 hit point
    uv: np.ndarray  # (N, 2) float64
    normal: np.ndarray  # (N, 3) shading normal N turned towards the viewer (side * N)
    side: np.ndarray  # (N,) +1 front, -1 back face
    tangent: np.ndarray  # (N, 3) unit T
    bitangent: np.ndarray  # (N, 3) unit B
    view: np.ndarray  # (N, 3) unit vector towards the camera (-d)
    len_u: np.ndarray  # (N,) |dp/du|
    len_v: np.ndarray  # (N,) |dp/dv|
    dpdu: np.ndarray  # (N, 3)
    dpdv: np.ndarray  # (N, 3)
    duv_dx: np.ndarray  # (N, 2) uv step to the next pixel right
    duv_dy: np.ndarray  # (N, 2) ... down
    dp_width: np.ndarray  # (N,) max |dp| of the two steps


def surface(md: MeshData, pix, tri, b1, b2, ro, rd, diffs, max_dp: float,
            max_duv: float, uv: str = "file") -> Surface:
    """The surface where rays ``pix`` hit triangles ``tri`` at barycentrics (b1, b2); ray
    origins ``ro`` and (unnormalised) directions ``rd`` are (M, 3) or (1, 3). ``diffs`` =
    (do_x, dD_x, do_y, dD_y), the ray changes per pixel step (camera.differentials, object
    space). Footprints as geometry._footprint computes them (pbrt's ray differentials on the
    triangle's plane, |dp| clamped to ``max_dp``), mapped to uv by the inverse Jacobian,
    each component clamped to +-``max_duv``. ``uv``: :func:`uv_source`'s answer."""
    n = len(pix)
    mode = PROJECTIONS.get(uv, 0)
    frame = projection_frame(md) if mode else (0.0, 0.0, 0.0, 1.0)
    f32 = np.float32
    v3 = [np.empty((n, 3), f32) for _ in range(6)]
    p, uvs, side, lens = np.empty((n, 3)), np.empty((n, 2)), np.empty(n, f32), np.empty((n, 2), f32)
    dx, dy, width = np.empty((n, 2), f32), np.empty((n, 2), f32), np.empty(n, f32)
    run(surface_kernel, n, md.positions, md.faces,
        md.uv if md.uv is not None else np.zeros((1, 2)), md.uv is not None,
        md.normals if md.normals is not None else np.zeros((1, 3)), md.normals is not None,
        md.tangents if md.tangents is not None else np.zeros((1, 4)),
        md.tangents is not None and not mode, mode, *frame,
        pix, tri, b1, b2, ro, rd, np.ascontiguousarray(diffs, np.float64), float(max_dp),
        float(max_duv), p, uvs, side, lens, *v3, dx, dy, width)
    nrm, tu, tv, view, dpdu, dpdv = v3
    return Surface(p, uvs, nrm, side, tu, tv, view, lens[:, 0], lens[:, 1], dpdu, dpdv, dx, dy,
                   width)
