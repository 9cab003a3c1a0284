"""The per-hit surface kernel of the mesh geometry pass (texgraph/renderer/meshpass.py, whose
module doc states the conventions: barycentrics refined in float64, outward side, shading
normal, the triangle's uv Jacobian and its inverse on the plane, footprints as pbrt's ray
differentials, the tangent frame, and the projected uv of ``spherical`` / ``box``).

``surface_kernel(lo, hi, ...)`` fills rows [lo, hi) of the output arrays; it is run in
chunks on the kernel threads (texgraph.kernels.parallel.run)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import INLINE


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


@njit(**INLINE, error_model="numpy")
def plane_step(px, py, pz, fx, fy, fz, ax, ay, az, bx, by, bz, max_dp):
    """dp of the neighbour ray (origin a, direction b) on the plane through p with normal f,
    |dp| clamped to max_dp; returns (dp, |dp|). On scalars only (shapesurface's module doc:
    no array arguments in the per-hit helpers)."""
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
def _step(px, py, pz, fx, fy, fz, ox, oy, oz, dx, dy, dz, diffs, k, max_dp):
    """geometry._footprint for one point: ``plane_step`` of the neighbour ray
    (o + diffs[k], d + diffs[k + 1])."""
    return plane_step(px, py, pz, fx, fy, fz, ox + diffs[k, 0], oy + diffs[k, 1],
                      oz + diffs[k, 2], dx + diffs[k + 1, 0], dy + diffs[k + 1, 1],
                      dz + diffs[k + 1, 2], max_dp)


@njit(cache=True, nogil=True)
def _clamp(x, limit):
    return min(max(x, -limit), limit)


@njit(cache=True, nogil=True)
def _sphere_uv(x, y, z, c):
    """Spherical projection of (x, y, z) about c = (cx, cy, cz, H): (u, v, off the axis)."""
    qx, qy, qz = x - c[0], y - c[1], z - c[2]
    rho = math.sqrt(qx * qx + qz * qz)
    r = math.sqrt(rho * rho + qy * qy)
    if not r > 1e-300:
        return 0.5, 0.5, False
    v = 1.0 - math.acos(min(max(qy / r, -1.0), 1.0)) / math.pi
    if not rho > 1e-12 * r:
        return 0.5, v, False
    return 0.5 + math.atan2(qx, qz) / (2.0 * math.pi), v, True


@njit(cache=True, nogil=True)
def _box_uv(x, y, z, c, fx, fy, fz):
    """Box projection of (x, y, z) on the face of the axis nearest (fx, fy, fz): the
    analytic cube's face maps (geometry._CUBE), scaled by 1 / 2H about c = (cx, cy, cz, H)."""
    qx, qy, qz = (x - c[0]) / c[3], (y - c[1]) / c[3], (z - c[2]) / c[3]
    ax, ay, az = abs(fx), abs(fy), abs(fz)
    if ax >= ay and ax >= az:
        a, b = (-qz, qy) if fx >= 0.0 else (qz, qy)
    elif ay >= az:
        a, b = (qx, -qz) if fy >= 0.0 else (qx, qz)
    else:
        a, b = (qx, qy) if fz >= 0.0 else (-qx, qy)
    return 0.5 + 0.5 * a, 0.5 + 0.5 * b


@njit(cache=True, nogil=True)
def _projected(mode, c, pos, i0, i1, i2, hx, hy, hz, fx, fy, fz):
    """(u, v of the hit, du1, dv1, du2, dv2 of the triangle's projected vertices)."""
    if mode == 2:
        u, v = _box_uv(hx, hy, hz, c, fx, fy, fz)
        u0, v0 = _box_uv(pos[i0, 0], pos[i0, 1], pos[i0, 2], c, fx, fy, fz)
        u1, v1 = _box_uv(pos[i1, 0], pos[i1, 1], pos[i1, 2], c, fx, fy, fz)
        u2, v2 = _box_uv(pos[i2, 0], pos[i2, 1], pos[i2, 2], c, fx, fy, fz)
        return u, v, u1 - u0, v1 - v0, u2 - u0, v2 - v0
    u, v, _ = _sphere_uv(hx, hy, hz, c)
    us = np.empty(3)
    vs = np.empty(3)
    on = np.empty(3, np.bool_)
    total = 0.0
    count = 0
    for k, j in enumerate((i0, i1, i2)):
        uk, vk, ok = _sphere_uv(pos[j, 0], pos[j, 1], pos[j, 2], c)
        if ok:
            uk += math.floor(u - uk + 0.5)  # unwrapped to within 1/2 of the hit's u
            total += uk
            count += 1
        us[k], vs[k], on[k] = uk, vk, ok
    for k in range(3):
        if not on[k]:
            us[k] = total / count if count else u
    return u, v, us[1] - us[0], vs[1] - vs[0], us[2] - us[0], vs[2] - vs[0]


@njit(cache=True, nogil=True)
def surface_kernel(lo, hi, pos, faces, uvs, has_uv, nrms, has_nrm, tans, has_tan, mode, cx,
                    cy, cz, rad, pix, tri, b1s, b2s, ro, rd, diffs, max_dp, max_duv, out_p,
                    out_uv, out_side, out_len, out_n, out_t, out_b, out_view, out_du, out_dv,
                    out_dx, out_dy, out_width):
    frame = np.array((cx, cy, cz, rad))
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
        if mode:
            out_uv[i, 0], out_uv[i, 1], du1, dv1, du2, dv2 = _projected(
                mode, frame, pos, i0, i1, i2, hx, hy, hz, fx, fy, fz)
            jac = du1 * dv2 - du2 * dv1
        elif has_uv:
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
