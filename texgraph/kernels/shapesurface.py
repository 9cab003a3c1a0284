"""The per-hit surface kernel of the analytic shapes' geometry pass (sphere, sphere grid,
plane, cube, torus; texgraph/renderer/geometry.py states the conventions: exact surface
point, uv, orthonormal frame T = dp/du / |dp/du|, B = dp/dv / |dp/dv|, N outward, and
footprints from ray differentials on the tangent plane, duv = (dp . T / |dp/du|,
dp . B / |dp/dv|), clamped).

``surface_kernel(lo, hi, ...)`` fills rows [lo, hi) of its outputs for the covered rays
``pix``; run in chunks on the kernel threads (texgraph.kernels.parallel.run). One pass over
each hit instead of a dozen NumPy passes over all of them: a camera edit is a new pass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.meshsurface import _clamp, _step

SPHERE, GRID, PLANE, CUBE, TORUS = 0, 1, 2, 3, 4
KINDS = {"sphere": SPHERE, "sphere_grid": GRID, "plane": PLANE, "cube": CUBE, "torus": TORUS}
_TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def _sphere_frame(x, y, z):
    """Unit-sphere frame at the direction (x, y, z): (q, u, v, T, B, |dp/du|, |dp/dv|); N = q."""
    m = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / m, y / m, z / m
    cos_t = min(max(y, -1.0), 1.0)
    sin_t = math.hypot(x, z)
    phi = math.atan2(x, z)
    cp, sp = math.cos(phi), math.sin(phi)
    return ((x, y, z), 0.5 + phi / _TWO_PI, 1.0 - math.acos(cos_t) / math.pi,
            (cp, 0.0, -sp), (-cos_t * sp, sin_t, -cos_t * cp), _TWO_PI * sin_t, math.pi)


@njit(cache=True, nogil=True)
def _frame(kind, prm, centres, cube, k, px, py, pz):
    """(context p, hit p, u, v, N, T, B, |dp/du|, |dp/dv|) of the shape at the ray's hit p;
    ``k`` the primitive (grid sphere, cube face)."""
    if kind == SPHERE or kind == GRID:
        cx = cy = cz = 0.0
        if kind == GRID:
            cx, cy, cz = centres[k, 0], centres[k, 1], centres[k, 2]
        q, u, v, t, b, lu, lv = _sphere_frame(px - cx, py - cy, pz - cz)
        return q, (q[0] + cx, q[1] + cy, q[2] + cz), u, v, q, t, b, lu, lv
    if kind == PLANE:
        q = (px, py, 0.0)
        return (q, q, (px + 1.0) / 2.0, (py + 1.0) / 2.0, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0),
                (0.0, 1.0, 0.0), 2.0, 2.0)
    if kind == CUBE:
        n = (cube[k, 0, 0], cube[k, 0, 1], cube[k, 0, 2])
        t = (cube[k, 1, 0], cube[k, 1, 1], cube[k, 1, 2])
        b = (cube[k, 2, 0], cube[k, 2, 1], cube[k, 2, 2])
        a = min(max(px * t[0] + py * t[1] + pz * t[2], -1.0), 1.0)
        c = min(max(px * b[0] + py * b[1] + pz * b[2], -1.0), 1.0)
        q = (n[0] + a * t[0] + c * b[0], n[1] + a * t[1] + c * b[1], n[2] + a * t[2] + c * b[2])
        return q, q, (a + 1.0) / 2.0, (c + 1.0) / 2.0, n, t, b, 2.0, 2.0
    big, small = prm[0], prm[1]  # torus about y
    phi = math.atan2(px, pz)
    psi = math.atan2(py, math.hypot(px, pz) - big)
    cp, sp, cs, ss = math.cos(phi), math.sin(phi), math.cos(psi), math.sin(psi)
    ring = big + small * cs
    q = (ring * sp, small * ss, ring * cp)
    return (q, q, 0.5 + phi / _TWO_PI, 0.5 + psi / _TWO_PI, (cs * sp, ss, cs * cp),
            (cp, 0.0, -sp), (-ss * sp, cs, -ss * cp), _TWO_PI * ring, _TWO_PI * small)


@njit(cache=True, nogil=True)
def _put(out, i, rot, v, s):
    """Row i of ``out`` = s * rot @ v (object to world)."""
    for c in range(3):
        out[i, c] = s * (rot[c, 0] * v[0] + rot[c, 1] * v[1] + rot[c, 2] * v[2])


@njit(cache=True, nogil=True)
def surface_kernel(lo, hi, kind, prm, centres, cube, rot, pix, t_hit, prim, inside, ro, rd,
                   diffs, max_dp, max_duv, out_q, out_uv, out_dx, out_dy, out_width, out_dpdu,
                   out_dpdv, out_normal, out_side, out_t, out_b, out_view, out_pos, out_lens):
    """Rows [lo, hi) of the pass (GeometryPass's fields): the context's p (a grid sphere's
    local point), uv, uv footprints per pixel step, object-space width, dp/du and dp/dv
    (object space); in world space (``rot``: object to world) the normal turned towards the
    viewer, T, B, view (-d) and the hit point; side (-1 from inside), |dp/du|, |dp/dv|."""
    for i in range(lo, hi):
        r = pix[i]
        jo = r if ro.shape[0] > 1 else 0
        jd = r if rd.shape[0] > 1 else 0
        ox, oy, oz = ro[jo, 0], ro[jo, 1], ro[jo, 2]
        rx, ry, rz = rd[jd, 0], rd[jd, 1], rd[jd, 2]
        rl = math.sqrt(rx * rx + ry * ry + rz * rz)
        dx, dy, dz = rx / rl, ry / rl, rz / rl
        th = t_hit[r]
        q, p, u, v, n, t, b, lu, lv = _frame(kind, prm, centres, cube, prim[r],
                                             ox + th * dx, oy + th * dy, oz + th * dz)
        side = -1.0 if inside[r] == 1 else 1.0
        for c in range(3):
            out_q[i, c] = q[c]
            out_dpdu[i, c], out_dpdv[i, c] = lu * t[c], lv * b[c]
        out_uv[i, 0], out_uv[i, 1] = u, v
        out_side[i] = side
        out_lens[i, 0], out_lens[i, 1] = lu, lv
        _put(out_normal, i, rot, n, side)
        _put(out_t, i, rot, t, 1.0)
        _put(out_b, i, rot, b, 1.0)
        _put(out_view, i, rot, (dx, dy, dz), -1.0)
        _put(out_pos, i, rot, p, 1.0)
        inv_u, inv_v = 1.0 / max(lu, 1e-12), 1.0 / max(lv, 1e-12)
        ex, ey, ez, wx = _step(p[0], p[1], p[2], n[0], n[1], n[2], ox, oy, oz, rx, ry, rz,
                               diffs, 0, max_dp)
        out_dx[i, 0] = _clamp((ex * t[0] + ey * t[1] + ez * t[2]) * inv_u, max_duv)
        out_dx[i, 1] = _clamp((ex * b[0] + ey * b[1] + ez * b[2]) * inv_v, max_duv)
        ex, ey, ez, wy = _step(p[0], p[1], p[2], n[0], n[1], n[2], ox, oy, oz, rx, ry, rz,
                               diffs, 2, max_dp)
        out_dy[i, 0] = _clamp((ex * t[0] + ey * t[1] + ez * t[2]) * inv_u, max_duv)
        out_dy[i, 1] = _clamp((ex * b[0] + ey * b[1] + ez * b[2]) * inv_v, max_duv)
        out_width[i] = max(wx, wy)


def outputs(n: int) -> tuple:
    """The kernel's output arrays for n hits, in its argument order (GeometryPass dtypes)."""
    f32 = np.float32
    v3 = [np.empty((n, 3), f32) for _ in range(7)]  # dpdu, dpdv, normal, (side), t, b, view
    return (np.empty((n, 3)), np.empty((n, 2)), np.empty((n, 2), f32), np.empty((n, 2), f32),
            np.empty(n, f32), v3[0], v3[1], v3[2], np.empty(n, f32), v3[3], v3[4], v3[5],
            np.empty((n, 3)), np.empty((n, 2), f32))
