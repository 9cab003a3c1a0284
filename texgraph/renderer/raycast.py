"""Numba ray-intersection kernels (object space, rays given per pixel or broadcast).

``CASTERS[geometry type](lo, hi, prm, ro, rd, out_t, out_prim, out_inside)``: for ray i
(origin ro[i] or ro[0], direction rd[i] or rd[0], not necessarily normalised) writes the
distance along the *normalised* direction to the nearest hit (-1 for a miss), the primitive
(cube face 0..5 = +x, -x, +y, -y, +z, -z; sphere index in a grid, row-major; else 0) and
whether the ray started inside the (closed) surface. Types: sphere, plane, cube, torus
(prm = R, r), sphere_grid (prm = rows, cols, spacing).
"""

from __future__ import annotations

import math

from numba import njit

_EPS = 1e-9


@njit(cache=True, nogil=True)
def _sphere(ox, oy, oz, dx, dy, dz, cx, cy, cz):
    """(t, inside) for the unit sphere at c; t = -1 on a miss."""
    px, py, pz = ox - cx, oy - cy, oz - cz
    b = px * dx + py * dy + pz * dz
    c = px * px + py * py + pz * pz - 1.0
    disc = b * b - c
    if disc < 0.0:
        return -1.0, False
    sq = math.sqrt(disc)
    t0 = -b - sq
    if t0 > _EPS:
        return t0, False
    t1 = -b + sq
    if t1 > _EPS:
        return t1, True
    return -1.0, False


@njit(cache=True, nogil=True)
def _cube(ox, oy, oz, dx, dy, dz):
    """(t, face, inside) for the box [-1, 1]^3."""
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    tn, tf = -1e300, 1e300
    an, af = -1, -1
    for k in range(3):
        if abs(d[k]) < 1e-300:
            if abs(o[k]) > 1.0:
                return -1.0, -1, False
            continue
        t1 = (-1.0 - o[k]) / d[k]
        t2 = (1.0 - o[k]) / d[k]
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > tn:
            tn, an = t1, k
        if t2 < tf:
            tf, af = t2, k
    if tn > tf or tf <= _EPS:
        return -1.0, -1, False
    if tn > _EPS:  # entering: through the face the ray comes from
        return tn, 2 * an + (1 if d[an] > 0.0 else 0), False
    return tf, 2 * af + (0 if d[af] > 0.0 else 1), True


@njit(cache=True, nogil=True)
def _torus(ox, oy, oz, dx, dy, dz, big, small):
    """(t, inside) by sphere tracing the exact torus distance inside its bounding sphere."""
    rb = big + small
    b = ox * dx + oy * dy + oz * dz
    c = ox * ox + oy * oy + oz * oz - rb * rb
    disc = b * b - c
    if disc < 0.0:
        return -1.0, False
    sq = math.sqrt(disc)
    t = max(-b - sq, 0.0)
    t_end = -b + sq
    if t_end <= _EPS:
        return -1.0, False
    sign = 0.0  # +1 marching outside the tube, -1 inside it (the camera is in the tube)
    for _ in range(400):
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        q = math.sqrt(px * px + pz * pz) - big
        dist = math.sqrt(q * q + py * py) - small
        if sign == 0.0:
            sign = 1.0 if dist >= 0.0 else -1.0
        dist *= sign
        if dist < 1e-7 * rb and t > _EPS:
            return t, sign < 0.0
        t += dist if dist > 1e-7 * rb else 1e-7 * rb
        if t > t_end:
            return -1.0, False
    return -1.0, False


@njit(cache=True, nogil=True)
def _grid(ox, oy, oz, dx, dy, dz, rows, cols, spacing):
    """(t, sphere index, inside): only spheres whose cell the ray crosses within |z| <= 1."""
    c0, c1, r0, r1 = 0, cols - 1, 0, rows - 1
    if abs(dz) > 0.05:
        ta, tb = (-1.0 - oz) / dz, (1.0 - oz) / dz
        xa, xb = ox + ta * dx, ox + tb * dx
        ya, yb = oy + ta * dy, oy + tb * dy
        half_c, half_r = (cols - 1) / 2.0, (rows - 1) / 2.0
        c0 = max(c0, int(math.floor((min(xa, xb) - 1.0) / spacing + half_c)))
        c1 = min(c1, int(math.ceil((max(xa, xb) + 1.0) / spacing + half_c)))
        r0 = max(r0, int(math.floor(half_r - (max(ya, yb) + 1.0) / spacing)))
        r1 = min(r1, int(math.ceil(half_r - (min(ya, yb) - 1.0) / spacing)))
    best, idx, inside = -1.0, -1, False
    for r in range(r0, r1 + 1):
        cy = ((rows - 1) / 2.0 - r) * spacing
        for c in range(c0, c1 + 1):
            cx = (c - (cols - 1) / 2.0) * spacing
            t, ins = _sphere(ox, oy, oz, dx, dy, dz, cx, cy, 0.0)
            if t > 0.0 and (best < 0.0 or t < best):
                best, idx, inside = t, r * cols + c, ins
    return best, idx, inside


@njit(forceinline=True, nogil=True)
def _ray(ro, rd, i):
    """Ray i: origin ro[i] or ro[0], direction rd[i] or rd[0] normalised."""
    jo = i if ro.shape[0] > 1 else 0
    jd = i if rd.shape[0] > 1 else 0
    dx, dy, dz = rd[jd, 0], rd[jd, 1], rd[jd, 2]
    inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    return ro[jo, 0], ro[jo, 1], ro[jo, 2], dx * inv, dy * inv, dz * inv


@njit(forceinline=True, nogil=True)
def _store(i, t, prim, inside, out_t, out_prim, out_inside):
    out_t[i] = t
    out_prim[i] = prim if t > 0.0 else -1
    out_inside[i] = 1 if (t > 0.0 and inside) else 0


# One kernel per kind, so a preview compiles (cold cache) only the intersection it uses.
@njit(cache=True, nogil=True)
def cast_sphere(lo, hi, prm, ro, rd, out_t, out_prim, out_inside):
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = _ray(ro, rd, i)
        t, inside = _sphere(ox, oy, oz, dx, dy, dz, 0.0, 0.0, 0.0)
        _store(i, t, 0, inside, out_t, out_prim, out_inside)


@njit(cache=True, nogil=True)
def cast_plane(lo, hi, prm, ro, rd, out_t, out_prim, out_inside):
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = _ray(ro, rd, i)
        t, inside = -1.0, False
        if abs(dz) > 1e-300:
            tp = -oz / dz
            if tp > _EPS and abs(ox + tp * dx) <= 1.0 and abs(oy + tp * dy) <= 1.0:
                t, inside = tp, dz > 0.0  # "inside" = seen from the back
        _store(i, t, 0, inside, out_t, out_prim, out_inside)


@njit(cache=True, nogil=True)
def cast_cube(lo, hi, prm, ro, rd, out_t, out_prim, out_inside):
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = _ray(ro, rd, i)
        t, prim, inside = _cube(ox, oy, oz, dx, dy, dz)
        _store(i, t, prim, inside, out_t, out_prim, out_inside)


@njit(cache=True, nogil=True)
def cast_torus(lo, hi, prm, ro, rd, out_t, out_prim, out_inside):
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = _ray(ro, rd, i)
        t, inside = _torus(ox, oy, oz, dx, dy, dz, prm[0], prm[1])
        _store(i, t, 0, inside, out_t, out_prim, out_inside)


@njit(cache=True, nogil=True)
def cast_grid(lo, hi, prm, ro, rd, out_t, out_prim, out_inside):
    rows, cols, spacing = int(prm[0]), int(prm[1]), prm[2]
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = _ray(ro, rd, i)
        t, prim, inside = _grid(ox, oy, oz, dx, dy, dz, rows, cols, spacing)
        _store(i, t, prim, inside, out_t, out_prim, out_inside)


CASTERS = {"sphere": cast_sphere, "plane": cast_plane, "cube": cast_cube, "torus": cast_torus,
           "sphere_grid": cast_grid}
