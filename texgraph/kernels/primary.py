"""Primary visibility of the analytic shapes, pixel to hit, in row-parallel numba kernels.

A camera edit rebuilds the whole geometry pass, so the per-pixel work runs here in two
passes over image rows instead of NumPy over W H ray arrays. ``cast_rows`` generates each
pixel's ray from the camera's object-space frame, intersects it (the functions below) and
keeps per-ray (t, primitive, inside) plus a hit count per row; ``surface_rows`` packs the
covered rays of row i at point ``first[i]`` on (the prefix sum of the counts, so points stay
row-major) with shapesurface.surface's values, and writes pix2pt (shapesurface.py, next to
the surface formulas it inlines: numba keys a cached kernel by its own file's content only).

Rays: ``frame`` (4, 3) float64 rows = camera position, forward, right * sx_scale,
up * sy_scale in object space (geometry.object_frame). Pixel (i, j) of W x H has
sx = 2 (j + 0.5) / W - 1, sy = 1 - 2 (i + 0.5) / H, offset = sx right + sy up; perspective:
origin = position, D = forward + offset; orthographic: origin = position + offset,
D = forward: the same float64 operations in the same order as camera.py's ray arrays, so the
hits are bit for bit those of casting those arrays. With ray arrays ``ro``, ``rd`` ((M, 3)
or (1, 3); (0, 3) = use the frame) row i is rays [i W, (i + 1) W) (supersampled passes:
W = pixels per row x n^2). Hits: t along D / |D| (-1 for a miss), the primitive (cube face
0..5 = +x, -x, +y, -y, +z, -z; sphere index in a grid, row-major; else 0), and whether the
ray started inside the closed surface (the plane: seen from its back).

Kernels are ``kernel(lo, hi, ...)`` over rows [lo, hi) for texgraph.kernels.parallel.run,
with ``error_model="numpy"``: every division is guarded or by a non-zero length, and the
default model's ZeroDivisionError check per division only costs.
Array reads and writes stay in the kernels' own loop bodies and the helpers take scalars
(shapesurface's module doc says why).
"""

from __future__ import annotations

import math

from numba import njit

from texgraph.kernels.lowlevel import INLINE

SPHERE, GRID, PLANE, CUBE, TORUS = 0, 1, 2, 3, 4
KINDS = {"sphere": SPHERE, "sphere_grid": GRID, "plane": PLANE, "cube": CUBE, "torus": TORUS}

_EPS = 1e-9
_NEAR = 0.05  # torus: Newton takes over within this fraction of r of the tube
_SLOPE = 0.25  # ... when the ray's distance falls at least this fast (about 14 degrees)


@njit(**INLINE, error_model="numpy")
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


@njit(**INLINE, error_model="numpy")
def _plane(ox, oy, oz, dx, dy, dz):
    """(t, seen from the back) for the square [-1, 1]^2 at z = 0."""
    if abs(dz) > 1e-300:
        tp = -oz / dz
        if tp > _EPS and abs(ox + tp * dx) <= 1.0 and abs(oy + tp * dy) <= 1.0:
            return tp, dz > 0.0
    return -1.0, False


@njit(**INLINE, error_model="numpy")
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


@njit(**INLINE, error_model="numpy")
def _torus(ox, oy, oz, dx, dy, dz, big, small):
    """(t, inside) by sphere tracing the exact torus distance inside its bounding sphere and
    the slab |y| <= r; once within _NEAR r of the tube, approaching it at a slope steeper
    than _SLOPE, Newton's method on that distance along the ray finishes the root
    (``_newton``; after a refusal, tried again only four times closer)."""
    rb = big + small
    b = ox * dx + oy * dy + oz * dz
    c = ox * ox + oy * oy + oz * oz - rb * rb
    disc = b * b - c
    if disc < 0.0:
        return -1.0, False
    sq = math.sqrt(disc)
    t = max(-b - sq, 0.0)
    t_end = -b + sq
    if abs(dy) > 1e-300:
        ta, tb = (-small - oy) / dy, (small - oy) / dy
        t, t_end = max(t, min(ta, tb)), min(t_end, max(ta, tb))
    elif abs(oy) > small:
        return -1.0, False
    if t_end <= _EPS or t > t_end:
        return -1.0, False
    sign = 0.0  # +1 marching outside the tube, -1 inside it (the camera is in the tube)
    near = _NEAR * small
    for _ in range(400):
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        q = math.sqrt(px * px + pz * pz) - big
        dist = math.sqrt(q * q + py * py) - small
        if sign == 0.0:
            sign = 1.0 if dist >= 0.0 else -1.0
        dist *= sign
        if dist < 1e-7 * rb and t > _EPS:
            return t, sign < 0.0
        if dist < near and t > _EPS:
            tn = _newton(ox, oy, oz, dx, dy, dz, big, small, sign, t)
            if tn > 0.0:
                return tn, sign < 0.0
            near = 0.25 * dist
        t += dist if dist > 1e-7 * rb else 1e-7 * rb
        if t > t_end:
            return -1.0, False
    return -1.0, False


@njit(**INLINE, error_model="numpy")
def _tube(ox, oy, oz, dx, dy, dz, big, small, sign, t):
    """(f, df/dt) of f(t) = sign * (distance of o + t d to the torus surface)."""
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    rho = math.sqrt(px * px + pz * pz)
    q = rho - big
    e = math.sqrt(q * q + py * py)
    if not (rho > 1e-300 and e > 1e-300):
        return sign * (e - small), 0.0
    g = (q * (px * dx + pz * dz) / rho + py * dy) / e
    return sign * (e - small), sign * g


@njit(**INLINE, error_model="numpy")
def _newton(ox, oy, oz, dx, dy, dz, big, small, sign, t0):
    """The root of f (``_tube``) ahead of t0, where 0 < f(t0) < _NEAR r: -1 unless the ray
    approaches steeply (f' < -_SLOPE) and Newton converges within the reach of that slope
    with f still positive half way (a root behind a thin sliver would fail that)."""
    f0, s0 = _tube(ox, oy, oz, dx, dy, dz, big, small, sign, t0)
    if not s0 < -_SLOPE:
        return -1.0
    tol = 1e-13 * (big + small + t0)
    t, f, s = t0, f0, s0
    for _ in range(8):
        step = f / s
        t -= step
        if abs(step) <= tol:
            if t < t0 or t > t0 + 2.0 * f0 / -s0:
                return -1.0
            mid, _ = _tube(ox, oy, oz, dx, dy, dz, big, small, sign, 0.5 * (t0 + t))
            return t if mid > 0.0 else -1.0
        f, s = _tube(ox, oy, oz, dx, dy, dz, big, small, sign, t)
        if not s < -0.5 * _SLOPE:
            return -1.0
    return -1.0


@njit(**INLINE, error_model="numpy")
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



@njit(**INLINE, error_model="numpy")
def _hit(kind, prm0, prm1, prm2, ox, oy, oz, dx, dy, dz):
    """(t, primitive, inside) of the unit-direction ray on shape ``kind`` (KINDS; prm: torus
    (R, r), grid (rows, cols, spacing))."""
    if kind == SPHERE:
        t, ins = _sphere(ox, oy, oz, dx, dy, dz, 0.0, 0.0, 0.0)
        return t, 0, ins
    if kind == PLANE:
        t, ins = _plane(ox, oy, oz, dx, dy, dz)
        return t, 0, ins
    if kind == CUBE:
        return _cube(ox, oy, oz, dx, dy, dz)
    if kind == TORUS:
        t, ins = _torus(ox, oy, oz, dx, dy, dz, prm0, prm1)
        return t, 0, ins
    return _grid(ox, oy, oz, dx, dy, dz, int(prm0), int(prm1), prm2)


@njit(**INLINE, error_model="numpy")
def ray_of(arrays, ro, rd, f, ortho, w, h, i, j):
    """Ray (origin, direction) of pixel (i, j): from the ray arrays ro / rd ((N, 3) or one
    row for all) when ``arrays``, else made here (``_pixel_ray``)."""
    if arrays:
        r = i * w + j
        jo = r if ro.shape[0] > 1 else 0
        jd = r if rd.shape[0] > 1 else 0
        return ro[jo, 0], ro[jo, 1], ro[jo, 2], rd[jd, 0], rd[jd, 1], rd[jd, 2]
    return _pixel_ray(f, ortho, w, h, i, j)


@njit(**INLINE, error_model="numpy")
def _pixel_ray(f, ortho, w, h, i, j):
    """(origin, D unnormalised) of pixel (i, j); f = the frame as a 12-tuple (module doc)."""
    gx = 2.0 * (j + 0.5) / w - 1.0
    gy = 1.0 - 2.0 * (i + 0.5) / h
    ex, ey, ez = gx * f[6] + gy * f[9], gx * f[7] + gy * f[10], gx * f[8] + gy * f[11]
    if ortho:
        return f[0] + ex, f[1] + ey, f[2] + ez, f[3], f[4], f[5]
    return f[0], f[1], f[2], f[3] + ex, f[4] + ey, f[5] + ez


@njit(**INLINE, error_model="numpy")
def _flat(a):
    """A (4, 3) float64 array as a 12-tuple (row-major)."""
    return (a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2], a[2, 0], a[2, 1], a[2, 2],
            a[3, 0], a[3, 1], a[3, 2])


@njit(**INLINE, error_model="numpy")
def _flat9(a):
    """A (3, 3) float64 array as a 9-tuple (row-major)."""
    return (a[0, 0], a[0, 1], a[0, 2], a[1, 0], a[1, 1], a[1, 2], a[2, 0], a[2, 1], a[2, 2])


@njit(cache=True, nogil=True, error_model="numpy")
def cast_rows(lo, hi, kind, prm, frame, ortho, w, h, ro, rd, out_t, out_prim, out_inside,
              counts):
    """Rows [lo, hi): per ray r = i W + j its (t, primitive, inside), and counts[i] = the
    number of hits in row i (module doc)."""
    f = _flat(frame)
    prm0, prm1, prm2 = prm[0], prm[1], prm[2]
    arrays = ro.shape[0] > 0
    for i in range(lo, hi):
        c = 0
        for j in range(w):
            r = i * w + j
            ox, oy, oz, dx, dy, dz = ray_of(arrays, ro, rd, f, ortho, w, h, i, j)
            inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)  # as raycast normalises
            t, k, ins = _hit(kind, prm0, prm1, prm2, ox, oy, oz, dx * inv, dy * inv,
                             dz * inv)
            hit = t > 0.0
            out_t[r] = t
            out_prim[r] = k if hit else -1
            out_inside[r] = 1 if (hit and ins) else 0
            c += 1 if hit else 0
        counts[i] = c
