"""The per-hit surface work of the analytic shapes' geometry pass (sphere, sphere grid,
plane, cube, torus; texgraph/renderer/geometry.py states the conventions: exact surface
point, uv, orthonormal frame T = dp/du / |dp/du|, B = dp/dv / |dp/dv|, N outward, and
footprints from ray differentials on the tangent plane, duv = (dp . T / |dp/du|,
dp . B / |dp/dv|), clamped).

``surface(...)`` computes one hit's values from scalars and tuples only; the row kernel
``surface_rows(lo, hi, ...)`` (rays and rows as in texgraph/kernels/primary.py, whose
``cast_rows`` found the hits) reads the arrays and writes the results in its own loop body.
Why: passing an array to a numba call costs an atomic reference count increment and
decrement per array per call, even when inlined by LLVM; at 14 output arrays that was most
of the time per hit (and the threads contended on those counters). The helpers are inlined
at numba's level (``inline="always"``): as separate functions, returning their tuples cost
about as much again as their arithmetic. What they inline from other modules (primary's
``ray_of``, meshsurface's ``plane_step``) is covered by the kernel cache's source digest
(compile_cache), not by numba's own per-file key.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import INLINE
from texgraph.kernels.meshsurface import _clamp, plane_step
from texgraph.kernels.primary import CUBE, GRID, KINDS, PLANE, SPHERE, _flat, _flat9, ray_of

__all__ = ["KINDS", "outputs", "surface", "surface_rows"]
_TWO_PI = 2.0 * math.pi


@njit(**INLINE, error_model="numpy")
def _sphere_frame(x, y, z):
    """Unit-sphere frame at the direction (x, y, z): (q, u, v, T, B, |dp/du|, |dp/dv|); N = q.
    cos phi, sin phi = z / rho, x / rho (rho = hypot(x, z)), as cos(atan2(x, z)) and
    sin(atan2(x, z)) within an ulp, two transcendentals fewer; phi = 0 at the poles."""
    m = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / m, y / m, z / m
    cos_t = min(max(y, -1.0), 1.0)
    sin_t = math.sqrt(x * x + z * z)  # x, z <= 1: no overflow for hypot to avoid
    phi = math.atan2(x, z)
    cp, sp = _cos_sin(x, z, sin_t)
    return ((x, y, z), 0.5 + phi / _TWO_PI, 1.0 - math.acos(cos_t) / math.pi,
            (cp, 0.0, -sp), (-cos_t * sp, sin_t, -cos_t * cp), _TWO_PI * sin_t, math.pi)


@njit(**INLINE, error_model="numpy")
def _cos_sin(a, b, h):
    """(cos, sin) of atan2(a, b) given h = hypot(a, b); (1, 0) when h = 0, as atan2(0, 0)."""
    if h > 0.0:
        return b / h, a / h
    return 1.0, 0.0


@njit(**INLINE, error_model="numpy")
def _frame(kind, big, small, cen, cn, ct, cb, px, py, pz):
    """(context p, hit p, u, v, N, T, B, |dp/du|, |dp/dv|) of the shape at the ray's hit p;
    ``cen`` a grid sphere's centre, (cn, ct, cb) a cube face's (normal, u axis, v axis);
    torus radii (big, small)."""
    if kind == SPHERE or kind == GRID:
        cx, cy, cz = cen
        q, u, v, t, b, lu, lv = _sphere_frame(px - cx, py - cy, pz - cz)
        return q, (q[0] + cx, q[1] + cy, q[2] + cz), u, v, q, t, b, lu, lv
    if kind == PLANE:
        q = (px, py, 0.0)
        return (q, q, (px + 1.0) / 2.0, (py + 1.0) / 2.0, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0),
                (0.0, 1.0, 0.0), 2.0, 2.0)
    if kind == CUBE:
        n, t, b = cn, ct, cb
        a = min(max(px * t[0] + py * t[1] + pz * t[2], -1.0), 1.0)
        c = min(max(px * b[0] + py * b[1] + pz * b[2], -1.0), 1.0)
        q = (n[0] + a * t[0] + c * b[0], n[1] + a * t[1] + c * b[1], n[2] + a * t[2] + c * b[2])
        return q, q, (a + 1.0) / 2.0, (c + 1.0) / 2.0, n, t, b, 2.0, 2.0
    rho = math.sqrt(px * px + pz * pz)  # torus about y (hits are O(R + r): no hypot)
    phi = math.atan2(px, pz)
    psi = math.atan2(py, rho - big)
    cp, sp = _cos_sin(px, pz, rho)
    cs, ss = _cos_sin(py, rho - big, math.sqrt(py * py + (rho - big) * (rho - big)))
    ring = big + small * cs
    q = (ring * sp, small * ss, ring * cp)
    return (q, q, 0.5 + phi / _TWO_PI, 0.5 + psi / _TWO_PI, (cs * sp, ss, cs * cp),
            (cp, 0.0, -sp), (-ss * sp, cs, -ss * cp), _TWO_PI * ring, _TWO_PI * small)


@njit(**INLINE, error_model="numpy")
def _turn(rot, v, s):
    """s * rot @ v (object to world); rot a row-major 9-tuple."""
    return (s * (rot[0] * v[0] + rot[1] * v[1] + rot[2] * v[2]),
            s * (rot[3] * v[0] + rot[4] * v[1] + rot[5] * v[2]),
            s * (rot[6] * v[0] + rot[7] * v[1] + rot[8] * v[2]))


@njit(**INLINE, error_model="numpy")
def _duv(e, t, b, inv_u, inv_v, max_duv):
    """(dp . T / |dp/du|, dp . B / |dp/dv|) clamped to max_duv."""
    return (_clamp((e[0] * t[0] + e[1] * t[1] + e[2] * t[2]) * inv_u, max_duv),
            _clamp((e[0] * b[0] + e[1] * b[1] + e[2] * b[2]) * inv_v, max_duv))


@njit(**INLINE, error_model="numpy")
def surface(kind, big, small, cen, cn, ct, cb, rot, dif, max_dp, max_duv, o, r, th, ins):
    """One hit: the ray (origin o, D = r unnormalised) hits at distance th along D / |D|
    (``ins`` 1 from inside); shape as ``_frame``; ``rot`` object to world (9-tuple), ``dif``
    the 12 floats (do_x, dD_x, do_y, dD_y) of camera.differentials in object space.
    Returns (context p (a grid sphere's local point), (u, v), duv_dx, duv_dy, object-space
    width, dp/du, dp/dv (object space), then in world space the normal turned towards the
    viewer, side (-1 from inside), T, B, view (-d), the hit point, (|dp/du|, |dp/dv|))."""
    ox, oy, oz = o
    rx, ry, rz = r
    rl = math.sqrt(rx * rx + ry * ry + rz * rz)
    dx, dy, dz = rx / rl, ry / rl, rz / rl
    q, p, u, v, n, t, b, lu, lv = _frame(kind, big, small, cen, cn, ct, cb, ox + th * dx,
                                         oy + th * dy, oz + th * dz)
    side = -1.0 if ins == 1 else 1.0
    inv_u, inv_v = 1.0 / max(lu, 1e-12), 1.0 / max(lv, 1e-12)
    ex, ey, ez, wx = plane_step(p[0], p[1], p[2], n[0], n[1], n[2], ox + dif[0], oy + dif[1],
                           oz + dif[2], rx + dif[3], ry + dif[4], rz + dif[5], max_dp)
    fx = _duv((ex, ey, ez), t, b, inv_u, inv_v, max_duv)
    ex, ey, ez, wy = plane_step(p[0], p[1], p[2], n[0], n[1], n[2], ox + dif[6], oy + dif[7],
                           oz + dif[8], rx + dif[9], ry + dif[10], rz + dif[11], max_dp)
    fy = _duv((ex, ey, ez), t, b, inv_u, inv_v, max_duv)
    return (q, (u, v), fx, fy, max(wx, wy), (lu * t[0], lu * t[1], lu * t[2]),
            (lv * b[0], lv * b[1], lv * b[2]), _turn(rot, n, side), side, _turn(rot, t, 1.0),
            _turn(rot, b, 1.0), _turn(rot, (dx, dy, dz), -1.0), _turn(rot, p, 1.0), (lu, lv))


@njit(cache=True, nogil=True, error_model="numpy")
def surface_rows(lo, hi, kind, prm, centres, cube, rot, frame, ortho, w, h, ro, rd, t_hit,
                 prim, inside, first, diffs, max_dp, max_duv, pix2pt, out_prim, out_q, out_uv,
                 out_dx, out_dy, out_width, out_dpdu, out_dpdv, out_normal, out_side, out_t,
                 out_b, out_view, out_pos, out_lens):
    """Rows [lo, hi): the covered rays of row i become points first[i], first[i] + 1, ...
    (shapesurface.surface's values into the outputs, shapesurface.outputs order); pix2pt
    gets each ray's point index or -1, out_prim each point's primitive."""
    f = _flat(frame)
    rt = _flat9(rot)
    dif = _flat(diffs)
    big, small = prm[0], prm[1]
    arrays = ro.shape[0] > 0
    zero = (0.0, 0.0, 0.0)
    for i in range(lo, hi):
        n = first[i]
        for j in range(w):
            r = i * w + j
            if not t_hit[r] > 0.0:
                pix2pt[r] = -1
                continue
            ox, oy, oz, rx, ry, rz = ray_of(arrays, ro, rd, f, ortho, w, h, i, j)
            k = prim[r]
            cen, cn, ct, cb = zero, zero, zero, zero
            if kind == GRID:
                cen = (centres[k, 0], centres[k, 1], centres[k, 2])
            elif kind == CUBE:
                cn = (cube[k, 0, 0], cube[k, 0, 1], cube[k, 0, 2])
                ct = (cube[k, 1, 0], cube[k, 1, 1], cube[k, 1, 2])
                cb = (cube[k, 2, 0], cube[k, 2, 1], cube[k, 2, 2])
            q, uv, fx, fy, wd, du, dv, nw, side, tw, bw, vw, pw, lens = surface(
                kind, big, small, cen, cn, ct, cb, rt, dif, max_dp, max_duv, (ox, oy, oz),
                (rx, ry, rz), t_hit[r], inside[r])
            pix2pt[r] = n
            out_prim[n] = k
            for c in range(3):
                out_q[n, c] = q[c]
                out_dpdu[n, c] = du[c]
                out_dpdv[n, c] = dv[c]
                out_normal[n, c] = nw[c]
                out_t[n, c] = tw[c]
                out_b[n, c] = bw[c]
                out_view[n, c] = vw[c]
                out_pos[n, c] = pw[c]
            for c in range(2):
                out_uv[n, c] = uv[c]
                out_dx[n, c] = fx[c]
                out_dy[n, c] = fy[c]
                out_lens[n, c] = lens[c]
            out_width[n] = wd
            out_side[n] = side
            n += 1


def outputs(n: int, m: int = 0, take=None) -> tuple:
    """The kernel's output arrays for n hits, in its argument order (GeometryPass dtypes),
    then pix2pt (m,) int32 and the points' primitives (n,) int32: views of one block of
    bytes, ``take(nbytes)`` (default: a new one). Why one: a block can be handed to the next
    pass whole (texgraph/renderer/passmemory.py) instead of a dozen arrays each
    returned to the system and faulted in again (tens of ms per camera edit here)."""
    f32, f64, i32 = np.float32, np.float64, np.int32
    layout = [(f64, (n, 3)), (f64, (n, 2)), (f32, (n, 2)), (f32, (n, 2)), (f32, (n,)),
              (f32, (n, 3)), (f32, (n, 3)), (f32, (n, 3)), (f32, (n,)), (f32, (n, 3)),
              (f32, (n, 3)), (f32, (n, 3)), (f64, (n, 3)), (f32, (n, 2)), (i32, (m,)),
              (i32, (n,))]
    sizes = [-(-int(np.prod(shape)) * np.dtype(t).itemsize // 64) * 64 for t, shape in layout]
    block = np.empty(sum(sizes), np.uint8) if take is None else take(sum(sizes))
    out, at = [], 0
    for (t, shape), size in zip(layout, sizes, strict=True):
        count = int(np.prod(shape))
        out.append(block[at:at + count * np.dtype(t).itemsize].view(t).reshape(shape))
        at += size
    return tuple(out)
