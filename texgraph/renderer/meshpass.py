"""Triangle meshes in the geometry pass: loading, ray casts, and the surface at each hit.

``geometry.build_pass`` casts a ``mesh`` geometry's object-space rays with :func:`cast` (the
numba BVH of texgraph/kernels/bvh.py, built once per mesh digest) and turns the covered ones
into surface samples with :func:`surface`: one kernel per covered ray for the point, uv,
frame and footprints (geometry._footprint's ray differentials, on the hit triangle's plane).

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
  else the sign of (N x dp/du) . dp/dv). Without a usable tangent (no uv, degenerate uv),
  an arbitrary orthonormal frame around N (Duff et al. 2017). len_u = |dp/du|, len_v =
  |dp/dv|.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numba import njit

from texgraph.kernels.bvh import BVH, build_bvh
from texgraph.kernels.parallel import run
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
            "rotation": list(geometry.rotation)}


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
            max_duv: float) -> Surface:
    """The surface where rays ``pix`` hit triangles ``tri`` at barycentrics (b1, b2); ray
    origins ``ro`` and (unnormalised) directions ``rd`` are (M, 3) or (1, 3). ``diffs`` =
    (do_x, dD_x, do_y, dD_y), the ray changes per pixel step (camera.differentials, object
    space). Footprints as geometry._footprint computes them (pbrt's ray differentials on the
    triangle's plane, |dp| clamped to ``max_dp``), mapped to uv by the inverse Jacobian,
    each component clamped to +-``max_duv``."""
    n = len(pix)
    f32 = np.float32
    v3 = [np.empty((n, 3), f32) for _ in range(6)]
    p, uv, side, lens = np.empty((n, 3)), np.empty((n, 2)), np.empty(n, f32), np.empty((n, 2), f32)
    dx, dy, width = np.empty((n, 2), f32), np.empty((n, 2), f32), np.empty(n, f32)
    run(_surface_kernel, n, md.positions, md.faces,
        md.uv if md.uv is not None else np.zeros((1, 2)), md.uv is not None,
        md.normals if md.normals is not None else np.zeros((1, 3)), md.normals is not None,
        md.tangents if md.tangents is not None else np.zeros((1, 4)), md.tangents is not None,
        pix, tri, b1, b2, ro, rd, np.ascontiguousarray(diffs, np.float64), float(max_dp),
        float(max_duv), p, uv, side, lens, *v3, dx, dy, width)
    nrm, tu, tv, view, dpdu, dpdv = v3
    return Surface(p, uv, nrm, side, tu, tv, view, lens[:, 0], lens[:, 1], dpdu, dpdv, dx, dy,
                   width)


@njit(cache=True, nogil=True)
def _unit3(x, y, z):
    """(x, y, z) / |.| and |.|; (0, 0, 0, 0) for a zero or non-finite vector."""
    m = math.sqrt(x * x + y * y + z * z)
    if not (m > 1e-300 and m < 1e300):
        return 0.0, 0.0, 0.0, 0.0
    return x / m, y / m, z / m, m


@njit(cache=True, nogil=True)
def _lerp(a, i0, i1, i2, k, b0, b1, b2):
    return b0 * a[i0, k] + b1 * a[i1, k] + b2 * a[i2, k]


@njit(cache=True, nogil=True)
def _gram_schmidt(tx, ty, tz, nx, ny, nz):
    """Unit part of t orthogonal to unit n, and whether t had one (not parallel to n)."""
    k = tx * nx + ty * ny + tz * nz
    ux, uy, uz, m = _unit3(tx - k * nx, ty - k * ny, tz - k * nz)
    return ux, uy, uz, m > 1e-6 * math.sqrt(tx * tx + ty * ty + tz * tz)


@njit(cache=True, nogil=True)
def _step(px, py, pz, fx, fy, fz, ox, oy, oz, dx, dy, dz, diffs, k, max_dp):
    """geometry._footprint for one point: dp of the neighbour ray (o + diffs[k], d +
    diffs[k + 1]) on the plane (p, f), |dp| clamped to max_dp."""
    ax, ay, az = ox + diffs[k, 0], oy + diffs[k, 1], oz + diffs[k, 2]
    bx, by, bz = dx + diffs[k + 1, 0], dy + diffs[k + 1, 1], dz + diffs[k + 1, 2]
    den = bx * fx + by * fy + bz * fz
    tiny = 1e-6 * math.sqrt(bx * bx + by * by + bz * bz)
    if abs(den) < tiny:
        den = -tiny if den < 0.0 else tiny
    t = ((px - ax) * fx + (py - ay) * fy + (pz - az) * fz) / den
    qx, qy, qz = ax + t * bx - px, ay + t * by - py, az + t * bz - pz
    m = math.sqrt(qx * qx + qy * qy + qz * qz)
    if m > max_dp:
        s = max_dp / m
        qx, qy, qz = qx * s, qy * s, qz * s
    return qx, qy, qz, min(m, max_dp)


@njit(cache=True, nogil=True)
def _clamp(x, limit):
    return min(max(x, -limit), limit)


@njit(cache=True, nogil=True)
def _surface_kernel(lo, hi, pos, faces, uvs, has_uv, nrms, has_nrm, tans, has_tan, pix, tri,
                    b1s, b2s, ro, rd, diffs, max_dp, max_duv, out_p, out_uv, out_side, out_len,
                    out_n, out_t, out_b, out_view, out_du, out_dv, out_dx, out_dy, out_width):
    for i in range(lo, hi):
        r = pix[i]
        jo = r if ro.shape[0] > 1 else 0
        jd = r if rd.shape[0] > 1 else 0
        ox, oy, oz = ro[jo, 0], ro[jo, 1], ro[jo, 2]
        rx, ry, rz = rd[jd, 0], rd[jd, 1], rd[jd, 2]  # unnormalised, for the footprint
        dx, dy, dz, _ = _unit3(rx, ry, rz)
        f = tri[r]
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        x0, y0, z0 = pos[i0, 0], pos[i0, 1], pos[i0, 2]
        e1x, e1y, e1z = pos[i1, 0] - x0, pos[i1, 1] - y0, pos[i1, 2] - z0
        e2x, e2y, e2z = pos[i2, 0] - x0, pos[i2, 1] - y0, pos[i2, 2] - z0
        # barycentrics again in float64 (Moller-Trumbore), clamped onto the triangle
        b1, b2 = b1s[r], b2s[r]
        px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
        det = e1x * px + e1y * py + e1z * pz
        if det != 0.0:
            sx, sy, sz = ox - x0, oy - y0, oz - z0
            qx, qy, qz = sy * e1z - sz * e1y, sz * e1x - sx * e1z, sx * e1y - sy * e1x
            u = (sx * px + sy * py + sz * pz) / det
            v = (dx * qx + dy * qy + dz * qz) / det
            if math.isfinite(u) and math.isfinite(v):
                b1, b2 = u, v
        b1, b2 = max(b1, 0.0), max(b2, 0.0)
        if b1 + b2 > 1.0:
            s = b1 + b2
            b1, b2 = b1 / s, b2 / s
        b0 = 1.0 - b1 - b2
        hx, hy, hz = x0 + b1 * e1x + b2 * e2x, y0 + b1 * e1y + b2 * e2y, z0 + b1 * e1z + b2 * e2z
        out_p[i, 0], out_p[i, 1], out_p[i, 2] = hx, hy, hz
        out_view[i, 0], out_view[i, 1], out_view[i, 2] = -dx, -dy, -dz
        fx, fy, fz, _ = _unit3(e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z,
                               e1x * e2y - e1y * e2x)
        nx, ny, nz = fx, fy, fz
        if has_nrm:
            ax, ay, az, m = _unit3(_lerp(nrms, i0, i1, i2, 0, b0, b1, b2),
                                   _lerp(nrms, i0, i1, i2, 1, b0, b1, b2),
                                   _lerp(nrms, i0, i1, i2, 2, b0, b1, b2))
            if m > 0.0:
                nx, ny, nz = ax, ay, az
                if ax * fx + ay * fy + az * fz < 0.0:  # outward = the vertex normals' side
                    fx, fy, fz = -fx, -fy, -fz
        side = -1.0 if dx * fx + dy * fy + dz * fz > 0.0 else 1.0
        out_side[i] = side
        out_n[i, 0], out_n[i, 1], out_n[i, 2] = side * nx, side * ny, side * nz
        # uv and the triangle's uv Jacobian (dp/du, dp/dv) and its inverse on the plane
        du1 = dv1 = du2 = dv2 = jac = 0.0
        if has_uv:
            out_uv[i, 0] = _lerp(uvs, i0, i1, i2, 0, b0, b1, b2)
            out_uv[i, 1] = _lerp(uvs, i0, i1, i2, 1, b0, b1, b2)
            du1, dv1 = uvs[i1, 0] - uvs[i0, 0], uvs[i1, 1] - uvs[i0, 1]
            du2, dv2 = uvs[i2, 0] - uvs[i0, 0], uvs[i2, 1] - uvs[i0, 1]
            jac = du1 * dv2 - du2 * dv1
        else:
            out_uv[i, 0] = out_uv[i, 1] = 0.0
        ok = abs(jac) > 1e-12 * (du1 * du1 + dv1 * dv1 + du2 * du2 + dv2 * dv2)
        ux = uy = uz = vx = vy = vz = 0.0
        c = 1.0
        if ok:
            ux, uy, uz = ((dv2 * e1x - dv1 * e2x) / jac, (dv2 * e1y - dv1 * e2y) / jac,
                          (dv2 * e1z - dv1 * e2z) / jac)
            vx, vy, vz = ((du1 * e2x - du2 * e1x) / jac, (du1 * e2y - du2 * e1y) / jac,
                          (du1 * e2z - du2 * e1z) / jac)
            c = (uy * vz - uz * vy) * fx + (uz * vx - ux * vz) * fy + (ux * vy - uy * vx) * fz
            ok = c != 0.0 and math.isfinite(c)
            if not ok:
                ux = uy = uz = vx = vy = vz = 0.0
                c = 1.0
        out_du[i, 0], out_du[i, 1], out_du[i, 2] = ux, uy, uz
        out_dv[i, 0], out_dv[i, 1], out_dv[i, 2] = vx, vy, vz
        lu = math.sqrt(ux * ux + uy * uy + uz * uz)
        out_len[i, 0], out_len[i, 1] = lu, math.sqrt(vx * vx + vy * vy + vz * vz)
        # rows of the inverse Jacobian: du = dp . (dp/dv x f) / c, dv = dp . (f x dp/du) / c
        iux, iuy, iuz = (vy * fz - vz * fy) / c, (vz * fx - vx * fz) / c, (vx * fy - vy * fx) / c
        ivx, ivy, ivz = (fy * uz - fz * uy) / c, (fz * ux - fx * uz) / c, (fx * uy - fy * ux) / c
        qx, qy, qz, wx = _step(hx, hy, hz, fx, fy, fz, ox, oy, oz, rx, ry, rz, diffs, 0, max_dp)
        out_dx[i, 0] = _clamp(qx * iux + qy * iuy + qz * iuz, max_duv)
        out_dx[i, 1] = _clamp(qx * ivx + qy * ivy + qz * ivz, max_duv)
        qx, qy, qz, wy = _step(hx, hy, hz, fx, fy, fz, ox, oy, oz, rx, ry, rz, diffs, 2, max_dp)
        out_dy[i, 0] = _clamp(qx * iux + qy * iuy + qz * iuz, max_duv)
        out_dy[i, 1] = _clamp(qx * ivx + qy * ivy + qz * ivz, max_duv)
        out_width[i] = max(wx, wy)
        # tangent frame: file / generated tangent, else dp/du, else any frame around N
        good = False
        w = 1.0
        tx = ty = tz = 0.0
        if has_tan:
            tx, ty, tz, good = _gram_schmidt(_lerp(tans, i0, i1, i2, 0, b0, b1, b2),
                                             _lerp(tans, i0, i1, i2, 1, b0, b1, b2),
                                             _lerp(tans, i0, i1, i2, 2, b0, b1, b2), nx, ny, nz)
            w = -1.0 if _lerp(tans, i0, i1, i2, 3, b0, b1, b2) < 0.0 else 1.0
        if not good and ok:
            tx, ty, tz, good = _gram_schmidt(ux, uy, uz, nx, ny, nz)
            w = -1.0 if ((ny * uz - nz * uy) * vx + (nz * ux - nx * uz) * vy
                         + (nx * uy - ny * ux) * vz) < 0.0 else 1.0
        if not good:  # Duff et al., "Building an orthonormal basis, revisited" (2017)
            sg = 1.0 if nz >= 0.0 else -1.0
            a = -1.0 / (sg + nz)
            tx, ty, tz = 1.0 + sg * nx * nx * a, sg * nx * ny * a, -sg * nx
            w = 1.0
        out_t[i, 0], out_t[i, 1], out_t[i, 2] = tx, ty, tz
        out_b[i, 0] = w * (ny * tz - nz * ty)
        out_b[i, 1] = w * (nz * tx - nx * tz)
        out_b[i, 2] = w * (nx * ty - ny * tx)
