"""The geometry pass: cast camera rays, keep the covered pixels, build their EvalContext.

Per covered pixel (row-major order) we compute, in object space, the exact surface point p,
uv, the unit tangent frame (T = dp/du / |dp/du|, B = dp/dv / |dp/dv|, N = T x B, outward) and
|dp/du|, |dp/dv|. All parameterisations are orthogonal, so T, B, N are orthonormal. Footprints
come from ray differentials: the rays through the next pixel right / down are intersected with
the hit's tangent plane (pbrt's method), giving dp per pixel step and, through the tangents,
duv per pixel step. At the sphere poles |dp/du| -> 0: T stays the analytic unit vector
(cos phi, 0, -sin phi) and du is clamped, so nothing is infinite there.

Meshes (``mesh``, texgraph/renderer/meshpass.py): a BVH cast, then one kernel per covered
ray for p, uv, the interpolated normal, the tangent frame and the footprints, which are the
same ray differentials on the hit triangle's plane, mapped to uv by the triangle's inverse
uv Jacobian (the analytic shapes' dp . T / |dp/du| holds only for orthogonal maps).

With ``supersample`` n > 1 the pass holds every covered sub-sample ray instead (n x n
stratified-jittered rays per pixel, pixel-major, see camera.py); ``pix2pt`` then maps each of
the W H n^2 rays to its point and the footprints are those of one sub-pixel step.

The pass depends only on (geometry shape, camera, width, height, supersample; for a mesh its
content digest, not its source text); it is kept in a small LRU so a light or material edit
re-renders without geometry work, and its context ``key`` is derived from that description
(no array hashing), so the engine cache hits too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from texgraph.core.context import EvalContext
from texgraph.kernels import primary, shapesurface
from texgraph.kernels.parallel import run
from texgraph.renderer import meshpass
from texgraph.renderer.camera import CameraSetup, rotation_matrix, screen_samples, setup_camera
from texgraph.renderer.passmemory import Blocks, scratch
from texgraph.renderer.scene import Mesh, SphereGrid, Torus

MAX_DUV = 0.5  # a footprint wider than half the texture covers all of it anyway
MAX_DP = 4.0  # object-space footprint clamp (grazing rays hit the tangent plane far away)
_ROW_CHUNK = 16  # rows per parallel chunk of the pixel kernels (a row is W rays)

# cube faces +x, -x, +y, -y, +z, -z: (normal, u axis, v axis) with u x v = normal
_CUBE = np.array([
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]], [[-1, 0, 0], [0, 0, 1], [0, 1, 0]],
    [[0, 1, 0], [1, 0, 0], [0, 0, -1]], [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
    [[0, 0, 1], [1, 0, 0], [0, 1, 0]], [[0, 0, -1], [-1, 0, 0], [0, 1, 0]]], np.float64)


@dataclass(eq=False)
class GeometryPass:
    """Covered pixels of one (geometry, camera, W, H). World-space arrays are per point."""

    key: str
    width: int
    height: int
    camera: CameraSetup
    ctx: EvalContext  # object-space samples at time 0
    pix2pt: np.ndarray  # (W H n^2,) int32: point index of each ray, -1 where uncovered
    normal: np.ndarray  # (N, 3) float32 geometric normal, turned towards the viewer
    side: np.ndarray  # (N,) float32 +1 front, -1 back (normal = side * outward normal)
    tangent: np.ndarray  # (N, 3) float32 world T
    bitangent: np.ndarray  # (N, 3) float32 world B
    view: np.ndarray  # (N, 3) float32 unit vector towards the camera
    position: np.ndarray  # (N, 3) float64 world position
    len_u: np.ndarray  # (N,) float32 |dp/du|
    len_v: np.ndarray  # (N,) float32 |dp/dv|
    prim: np.ndarray  # (N,) int32 sphere index (sphere_grid) or cube face
    supersample: int = 1  # n: n x n rays per pixel
    uv_source: str = "analytic"  # a mesh's: "file", "spherical" or "box" (meshpass.uv_source)
    mesh_name: str = ""
    _extra: dict = field(default_factory=dict)
    _lock: threading.RLock = field(default_factory=threading.RLock)  # builds may nest

    @property
    def n(self) -> int:
        return self.ctx.n

    def memo(self, key, build, tag=None):
        """``build()`` kept on the pass under ``key`` (built once, under the pass's lock).
        The slot holds one value: it is rebuilt when ``tag`` differs (==) from the stored one."""
        with self._lock:
            hit = self._extra.get(key)
            if hit is None or hit[0] != tag:
                hit = self._extra[key] = (tag, build())
            return hit[1]

    def stack(self, step: float) -> EvalContext:
        """``ctx.differential_stack(step)`` (3N samples), cached per step."""
        return self.memo(("stack", step), lambda: self.ctx.differential_stack(step))

    def step(self, step: float) -> np.ndarray:
        """``ctx.differential_step(step)`` (N,) float64, cached per step."""
        return self.memo(("step", step), lambda: self.ctx.differential_step(step))

    def ray_dirs(self) -> np.ndarray:
        """(W H n^2, 3) float32 unit world directions of the camera rays (backgrounds)."""
        return self.memo("dirs", self._ray_dirs)

    def _ray_dirs(self) -> np.ndarray:
        _, d = self.camera.rays(self.width, self.height, self.supersample)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        d = np.broadcast_to(d, (self.pix2pt.shape[0], 3))
        return np.ascontiguousarray(d, np.float32)

    @property
    def nbytes(self) -> int:
        """Bytes held: the samples, the per-point arrays and what ``memo`` built (the
        differential stacks: 3N rows and their 2N tail, ray directions)."""
        arrays = [self.pix2pt, self.normal, self.side, self.tangent, self.bitangent,
                  self.view, self.position, self.len_u, self.len_v, self.prim]
        total = _ctx_bytes(self.ctx) + sum(a.nbytes for a in arrays)
        with self._lock:
            built = [v for _, v in self._extra.values()]
        for v in built:
            if isinstance(v, EvalContext):
                total += _ctx_bytes(v) + (_ctx_bytes(v.tail) if v.tail is not None else 0)
            elif isinstance(v, np.ndarray) and v.base is None:
                total += v.nbytes
        return int(total)


def _ctx_bytes(ctx: EvalContext) -> int:
    return sum(getattr(ctx, f).nbytes for f in ("uv", "p", "duv_dx", "duv_dy", "dp_width",
                                                 "dpdu", "dpdv") if getattr(ctx, f).base is None)


def geometry_key(geometry, camera, width: int, height: int, supersample: int = 1) -> str:
    """Deterministic name of a geometry pass (sphere_grid overrides do not change it; a mesh
    is named by its content digest and load options, not by its source text)."""
    return _key(geometry, camera, width, height, supersample)


def geometry_family(geometry, width: int, height: int, supersample: int = 1) -> str:
    """The name shared by the passes of one geometry and size under any camera: the lineage
    whose last few versions the caches keep (an orbit makes a new pass every frame)."""
    return _key(geometry, None, width, height, supersample, "family:")


def _key(geometry, camera, width, height, supersample, prefix="render:") -> str:
    if isinstance(geometry, Mesh):
        shape = meshpass.mesh_key(geometry)
    else:
        shape = geometry.model_dump(mode="json", exclude={"cells"})
    desc = {"v": 1, "geometry": shape, "size": [width, height]}
    if camera is not None:
        desc["camera"] = camera.model_dump(mode="json")
    if supersample != 1:
        desc["supersample"] = [int(supersample), 0]  # (n, jitter seed)
    text = json.dumps(desc, sort_keys=True)
    return prefix + hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def _grid_centres(g: SphereGrid) -> np.ndarray:
    r, c = np.meshgrid(np.arange(g.rows), np.arange(g.cols), indexing="ij")
    cx = (c.ravel() - (g.cols - 1) / 2.0) * g.spacing
    cy = ((g.rows - 1) / 2.0 - r.ravel()) * g.spacing
    return np.stack([cx, cy, np.zeros_like(cx)], axis=1)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows of v multiplied by the 3 x 3 matrix m (m @ v_i), without BLAS (slow for k = 3)."""
    if np.array_equal(m, np.eye(3)):
        return v
    return v[:, 0:1] * m[:, 0] + v[:, 1:2] * m[:, 1] + v[:, 2:3] * m[:, 2]


def _footprint(p, n, o, d, do, dd):
    """dp of the neighbour ray (o + do, d + dd) on the tangent plane (p, n), clamped."""
    o2 = o + do
    d2 = d + dd
    den = _dot(d2, n)
    tiny = 1e-6 * np.linalg.norm(d2, axis=1)
    den = np.where(np.abs(den) < tiny, np.where(den < 0, -tiny, tiny), den)
    t2 = _dot(p - o2, n) / den
    dp = o2 + t2[:, None] * d2 - p
    length = np.linalg.norm(dp, axis=1)
    scale = np.where(length > MAX_DP, MAX_DP / np.maximum(length, 1e-300), 1.0)
    return dp * scale[:, None]


def _shape_params(geometry) -> tuple[np.ndarray, np.ndarray]:
    """(prm, centres) of an analytic shape for the kernels (raycast, shapesurface)."""
    prm = np.zeros(3)
    centres = np.zeros((1, 3))
    if isinstance(geometry, Torus):
        prm[:2] = geometry.major_radius, geometry.minor_radius
    elif isinstance(geometry, SphereGrid):
        prm[:] = geometry.rows, geometry.cols, geometry.spacing
        centres = _grid_centres(geometry)
    return prm, centres


def object_frame(cs: CameraSetup, rt: np.ndarray) -> tuple:
    """(position, forward, right, up) of the camera in object space (rt: world to object),
    right and up scaled so that screen point (sx, sy) is forward + sx right + sy up."""
    return (rt @ cs.position, rt @ cs.forward, rt @ (cs.sx_scale * cs.right),
            rt @ (cs.sy_scale * cs.up))


def _object_rays(cs: CameraSetup, rt: np.ndarray, width: int, height: int, ss: int):
    """``cs.rays`` in object space: the camera's frame is turned (rt: world to object), not
    each of the W H n^2 rays."""
    gx, gy = screen_samples(width, height, ss)
    position, forward, right, up = object_frame(cs, rt)
    offset = gx[:, None] * right + gy[:, None] * up
    if cs.ortho:
        return np.ascontiguousarray(position + offset), np.ascontiguousarray(forward[None, :])
    return np.ascontiguousarray(position[None, :]), np.ascontiguousarray(forward + offset)


def build_pass(geometry, camera, width: int, height: int, supersample: int = 1,
               key: str | None = None) -> GeometryPass:
    """The pass of (geometry, camera, W, H, n); ``key`` is its geometry_key if known."""
    ss = int(supersample)
    cs = setup_camera(camera, geometry, width, height)
    rot = rotation_matrix(geometry.rotation)
    rt = rot.T
    m = width * height * ss * ss
    if key is None:
        key = geometry_key(geometry, camera, width, height, ss)
    diffs = np.ascontiguousarray([rt @ v for v in cs.differentials(width, height, ss)])
    if isinstance(geometry, Mesh):
        ro, rd = _object_rays(cs, rt, width, height, ss)
        gp = _mesh_pass(geometry, cs, rot, ro, rd, m, diffs, width, height, ss, key)
    else:
        gp = _shape_pass(geometry, cs, np.ascontiguousarray(rot), diffs, width, height, ss,
                         key)
    gp.ctx = dataclasses.replace(gp.ctx, family=geometry_family(geometry, width, height, ss))
    return gp


def _shape_pass(geometry, cs, rot, diffs, width, height, ss, key) -> GeometryPass:
    """An analytic shape's pass: texgraph/kernels/primary.py's row kernels cast every ray
    and pack the covered ones (row i at the prefix sum of the rows' hit counts) straight
    into the pass's arrays. Pixel-centre rays (n = 1) are generated in the kernels, from the
    camera's object-space frame; jittered sub-samples come as ray arrays (a row of the image
    is then W n^2 rays)."""
    m = width * height * ss * ss
    frame = np.ascontiguousarray(object_frame(cs, rot.T))
    if ss == 1:
        ro = rd = np.empty((0, 3))
    else:
        ro, rd = _object_rays(cs, rot.T, width, height, ss)
    w = width * ss * ss
    prm, centres = _shape_params(geometry)
    kind = shapesurface.KINDS[geometry.type]
    with scratch(m) as (t, prim, inside):
        counts = np.empty(height, np.int64)
        run(primary.cast_rows, height, kind, prm, frame, cs.ortho, w, height, ro, rd, t, prim,
            inside, counts, min_chunk=_ROW_CHUNK)
        first = np.zeros(height, np.int64)
        np.cumsum(counts[:-1], out=first[1:])
        n = int(first[-1] + counts[-1])
        *outs, pix2pt, prim_pt = shapesurface.outputs(n, m, BLOCKS.take)
        run(shapesurface.surface_rows, height, kind, prm, centres, _CUBE, rot, frame, cs.ortho, w,
            height, ro, rd, t, prim, inside, first, diffs, MAX_DP, MAX_DUV, pix2pt, prim_pt,
            *outs, min_chunk=_ROW_CHUNK)
    return _finish(key, width, height, cs, ss, m, pix2pt, prim_pt, *outs[:-1],
                   outs[-1][:, 0], outs[-1][:, 1])


def _mesh_pass(geometry, cs, rot, ro, rd, m, diffs, width, height, ss, key) -> GeometryPass:
    """A mesh's pass: BVH cast, then meshpass.surface (one kernel: frames, and footprints as
    _footprint computes them, on the hit triangle's plane, through its inverse uv Jacobian)."""
    md = meshpass.mesh_data(geometry)
    if ss == 1:  # pixel centres: rasterised (texgraph/kernels/raster.py), else the BVH
        t, tri, b1, b2 = meshpass.raster(md, cs.ortho, object_frame(cs, rot.T), width, height)
    else:
        t, tri, b1, b2 = meshpass.cast(md, ro, rd, m)
    pix = np.flatnonzero(t > 0.0)
    uv = meshpass.uv_source(geometry, md)
    sf = meshpass.surface(md, pix, tri, b1, b2, ro, rd, diffs, MAX_DP, MAX_DUV, uv)
    gp = _pack(key, width, height, cs, ss, rot, m, pix, sf.uv, sf.p, sf.duv_dx, sf.duv_dy,
               sf.dp_width, sf.dpdu, sf.dpdv, sf.normal, sf.side, sf.tangent, sf.bitangent,
               sf.view, sf.p, sf.len_u, sf.len_v, tri[pix])
    gp.uv_source = uv
    gp.mesh_name = md.name
    return gp


def _pack(key, width, height, cs, ss, rot, m, pix, uv, q, duv_dx, duv_dy, dp_width, dpdu, dpdv,
          normal, side, tu, tv, view, p, lu, lv, prim) -> GeometryPass:
    """The GeometryPass of the covered rays ``pix`` (object-space arrays, turned to world)."""
    f32 = np.float32

    def world(v, dtype=f32):
        return np.ascontiguousarray(_apply(rot, v), dtype)

    pix2pt = np.full(m, -1, np.int32)
    pix2pt[pix] = np.arange(len(pix), dtype=np.int32)
    return _finish(key, width, height, cs, ss, m, pix2pt, prim, np.ascontiguousarray(q),
                   np.ascontiguousarray(uv), duv_dx, duv_dy, dp_width,
                   np.ascontiguousarray(dpdu, f32), np.ascontiguousarray(dpdv, f32),
                   world(normal), side, world(tu), world(tv), world(view),
                   world(p, np.float64), lu, lv)


def _finish(key, width, height, cs, ss, m, pix2pt, prim, q, uv, duv_dx, duv_dy, dp_width, dpdu,
            dpdv, normal, side, tu, tv, view, p, lu, lv) -> GeometryPass:
    """The GeometryPass of the covered rays (``pix2pt``: each ray's point or -1; the rest
    per point, contiguous, as shapesurface.outputs makes them: normal, tu, tv, view and p in
    world space)."""
    f32 = np.float32
    n = uv.shape[0]
    ctx = EvalContext(uv, q, duv_dx, duv_dy, dp_width, dpdu, dpdv, 0.0,
                      (height, width) if n == m and ss == 1 else None, key)
    return GeometryPass(key, width, height, cs, ctx, pix2pt, normal, side.astype(f32, copy=False),
                        tu, tv, view, p, lu.astype(f32, copy=False), lv.astype(f32, copy=False),
                        prim.astype(np.int32, copy=False), ss)


class _LRU:
    """Geometry passes by key, bounded by total bytes (always keeps the newest) and to the
    last ``versions`` cameras of each geometry and size (``geometry_family``): an orbit's
    frames free the passes they supersede instead of filling the budget with them."""

    def __init__(self, max_bytes: int = 512 << 20, versions: int = 4):
        self.max_bytes = max_bytes
        self.versions = versions
        self._items: OrderedDict[str, GeometryPass] = OrderedDict()
        self._families: dict[str, OrderedDict[str, None]] = {}
        self._lock = threading.Lock()

    def get(self, geometry, camera, width: int, height: int, supersample: int = 1
            ) -> tuple[GeometryPass, bool]:
        key = geometry_key(geometry, camera, width, height, supersample)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key], True
        gp = build_pass(geometry, camera, width, height, supersample, key)
        family = gp.ctx.family
        with self._lock:
            self._items[key] = gp
            self._items.move_to_end(key)
            line = self._families.setdefault(family, OrderedDict())
            line[key] = None
            line.move_to_end(key)
            while len(line) > self.versions:
                self._items.pop(line.popitem(last=False)[0], None)
            while len(self._items) > 1 and sum(
                    g.nbytes for g in self._items.values()) > self.max_bytes:
                self._items.popitem(last=False)
            for f in [f for f, ln in self._families.items()
                      if not any(k in self._items for k in ln)]:
                del self._families[f]
        return gp, False

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._families.clear()


CACHE = _LRU()
BLOCKS = Blocks(keep=CACHE.versions + 2)  # the analytic passes' memory (passmemory)
