"""Primary visibility of a triangle mesh by rasterisation: the closest hit of each pixel
centre's camera ray, as ``bvh.cast_bvh`` finds it, in time proportional to the triangles'
screen footprints instead of a tree walk per ray.

The camera is given in the mesh's object space: origin ``o``, forward ``f`` and the scaled
right / up vectors ``r``, ``u`` of the pixel grid (texgraph.renderer.camera: the ray of
screen point (sx, sy) is o + t (f + sx r + sy u) in perspective, o + sx r + sy u + t f
orthographic; sx = 2 (j + 1/2) / W - 1, sy = 1 - 2 (i + 1/2) / H). ``project_kernel`` puts
every vertex on the screen (pixel coordinates and depth along f); ``raster_kernel`` takes
the pixel centres in each triangle's screen box (MARGIN wider), in the rows [lo, hi) it
owns, and runs the same two-sided Moller-Trumbore test as the BVH leaves (float64, barycentric
tolerance ``BARY_EPS``, t > ``T_MIN`` along the normalised direction) on the pixel rays it
covers, keeping the nearest. A triangle with a vertex at or behind the camera plane
(perspective) projects without bound: its box is the whole screen. Rows are independent,
so bands of rows run in parallel.
"""

from __future__ import annotations

import math

from numba import njit

from texgraph.kernels.bvh import _BARY_EPS as BARY_EPS
from texgraph.kernels.bvh import _T_MIN as T_MIN

NEAR = 1e-9  # depth (in units of |f|) at or below which a vertex is behind the camera
# pixels whose centre lies within MARGIN pixels of a triangle's screen box are tested: far
# wider than the test's barycentric tolerance at any triangle size on screen
MARGIN = 1e-3


@njit(cache=True, nogil=True)
def project_kernel(lo, hi, pos, ortho, o, f, r, u, width, height, out):
    """Rows [lo, hi) of ``out`` (V, 3): pixel column x, pixel row y (pixel centres at
    integers) and depth along f of each vertex (x, y meaningless when depth <= NEAR in
    perspective)."""
    ff = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
    rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    for k in range(lo, hi):
        dx, dy, dz = pos[k, 0] - o[0], pos[k, 1] - o[1], pos[k, 2] - o[2]
        depth = (dx * f[0] + dy * f[1] + dz * f[2]) / ff
        sx = (dx * r[0] + dy * r[1] + dz * r[2]) / rr
        sy = (dx * u[0] + dy * u[1] + dz * u[2]) / uu
        if not ortho:
            if depth <= NEAR:
                out[k, 0], out[k, 1], out[k, 2] = 0.0, 0.0, depth
                continue
            sx, sy = sx / depth, sy / depth
        out[k, 0] = (sx + 1.0) * width / 2.0 - 0.5
        out[k, 1] = (1.0 - sy) * height / 2.0 - 0.5
        out[k, 2] = depth


@njit(cache=True, nogil=True)
def raster_kernel(lo, hi, pos, faces, screen, ortho, o, f, r, u, width, height, out_t,
                  out_tri, out_u, out_v):
    """Closest hits for the pixels of rows [lo, hi) (row-major outputs of W H entries:
    t along the normalised ray, -1 on a miss; triangle; barycentrics of vertices 1 and 2)."""
    for i in range(lo * width, hi * width):
        out_t[i], out_tri[i], out_u[i], out_v[i] = -1.0, -1, 0.0, 0.0
    for k in range(faces.shape[0]):
        a, b, c = faces[k, 0], faces[k, 1], faces[k, 2]
        behind = 0
        for v in (a, b, c):
            if not ortho and screen[v, 2] <= NEAR:
                behind += 1
        if behind == 3:
            continue
        if behind:
            x0, x1, y0, y1 = 0, width - 1, lo, hi - 1
        else:
            xs_lo = min(screen[a, 0], screen[b, 0], screen[c, 0])
            xs_hi = max(screen[a, 0], screen[b, 0], screen[c, 0])
            ys_lo = min(screen[a, 1], screen[b, 1], screen[c, 1])
            ys_hi = max(screen[a, 1], screen[b, 1], screen[c, 1])
            if xs_hi < -1.0 or xs_lo > width or ys_hi < lo - 1.0 or ys_lo > hi:
                continue  # off the screen or the band (before int() of a huge value)
            x0 = max(0, int(math.ceil(xs_lo - MARGIN)))
            x1 = min(width - 1, int(math.floor(xs_hi + MARGIN)))
            y0 = max(lo, int(math.ceil(ys_lo - MARGIN)))
            y1 = min(hi - 1, int(math.floor(ys_hi + MARGIN)))
        p0x, p0y, p0z = pos[a, 0], pos[a, 1], pos[a, 2]
        e1x, e1y, e1z = pos[b, 0] - p0x, pos[b, 1] - p0y, pos[b, 2] - p0z
        e2x, e2y, e2z = pos[c, 0] - p0x, pos[c, 1] - p0y, pos[c, 2] - p0z
        for y in range(y0, y1 + 1):
            sy = 1.0 - 2.0 * (y + 0.5) / height
            for x in range(x0, x1 + 1):
                sx = 2.0 * (x + 0.5) / width - 1.0
                if ortho:
                    ox = o[0] + sx * r[0] + sy * u[0]
                    oy = o[1] + sx * r[1] + sy * u[1]
                    oz = o[2] + sx * r[2] + sy * u[2]
                    dx, dy, dz = f[0], f[1], f[2]
                else:
                    ox, oy, oz = o[0], o[1], o[2]
                    dx = f[0] + sx * r[0] + sy * u[0]
                    dy = f[1] + sx * r[1] + sy * u[1]
                    dz = f[2] + sx * r[2] + sy * u[2]
                inv_len = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
                dx, dy, dz = dx * inv_len, dy * inv_len, dz * inv_len
                px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
                det = e1x * px + e1y * py + e1z * pz
                if det == 0.0:
                    continue
                inv = 1.0 / det
                tx, ty, tz = ox - p0x, oy - p0y, oz - p0z
                bu = (tx * px + ty * py + tz * pz) * inv
                if bu < -BARY_EPS or bu > 1.0 + BARY_EPS:
                    continue
                qx, qy, qz = ty * e1z - tz * e1y, tz * e1x - tx * e1z, tx * e1y - ty * e1x
                bv = (dx * qx + dy * qy + dz * qz) * inv
                if bv < -BARY_EPS or bu + bv > 1.0 + BARY_EPS:
                    continue
                t = (e2x * qx + e2y * qy + e2z * qz) * inv
                j = y * width + x
                if t > T_MIN and (out_t[j] < 0.0 or t < out_t[j]):
                    out_t[j], out_tri[j], out_u[j], out_v[j] = t, k, bu, bv
