"""Mesh-loading kernels: MikkTSpace tangents, area-weighted vertex normals, zero-area triangles.

Arrays: ``positions`` (V, 3), ``normals`` (V, 3, unit), ``uv`` (V, 2, v up), all float64 and
finite; ``faces`` (F, 3) int64, every index in [0, V). ``texgraph.renderer.tangents`` calls
them; texgraph/renderer/mesh.py's module doc states the conventions and how the result
differs from the reference.

MikkTSpace's ``genTangSpaceDefault`` per triangle corner (:func:`mikktspace`):

1. :func:`weld_kernel`: vertices equal in (position, normal, uv) rounded to float32 (-0 equal
   to +0) form one group, as MikkTSpace welds them.
2. :func:`corner_kernel` (over triangles, on the kernel thread pool): the uv orientation
   (uv area > 0), whether the triangle counts (|uv area|, |dP/du| and |dP/dv| above FLT_MIN)
   and, for each corner, dP/du (made to point along +u whatever the orientation) projected
   on the corner's normal and normalised, times the corner's angle between its two edges
   projected the same way.
3. :func:`accumulate_kernel`: a triangle that does not count takes the orientation most
   corners around it have; the corners' sums per (group, orientation).
4. :func:`split_kernel`: one output vertex per (vertex, orientation) used, its tangent the
   normalised sum of its group (any unit vector across its normal where that sum is zero),
   w = +1 for a positive uv area.

Sums run in float64 (the reference runs in float32; the tests hold the result to 1e-5).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import INLINE
from texgraph.kernels.parallel import run

_FLT_MIN = float(np.finfo(np.float32).tiny)
_FNV_PRIME = np.uint64(0x100000001B3)
_FNV_BASIS = np.uint64(0xCBF29CE484222325)
_MIX1 = np.uint64(0xFF51AFD7ED558CCD)
_MIX2 = np.uint64(0xC4CEB9FE1A85EC53)
_S33 = np.uint64(33)


@njit(cache=True, nogil=True)
def weld_kernel(positions, normals, uv, group):
    """group[v] = the group of v's (position, normal, uv) compared as float32 bits, groups
    numbered in order of appearance; returns their number. Open-addressing hash table,
    serial."""
    n = positions.shape[0]
    keys = np.empty((n, 8), np.float32)
    for v in range(n):
        for k in range(3):
            keys[v, k] = np.float32(positions[v, k]) + np.float32(0.0)  # -0 -> +0
            keys[v, 3 + k] = np.float32(normals[v, k]) + np.float32(0.0)
        keys[v, 6] = np.float32(uv[v, 0]) + np.float32(0.0)
        keys[v, 7] = np.float32(uv[v, 1]) + np.float32(0.0)
    bits = keys.view(np.uint32)
    size = 16
    while size < 2 * n:
        size *= 2
    mask = size - 1
    table = np.full(size, -1, np.int64)  # slot -> group
    first = np.empty(n, np.int64)  # group -> its first vertex
    groups = 0
    for v in range(n):
        h = _FNV_BASIS
        for k in range(8):
            h = (h ^ np.uint64(bits[v, k])) * _FNV_PRIME
        h = (h ^ (h >> _S33)) * _MIX1  # murmur3's finaliser: every bit reaches the mask
        h = (h ^ (h >> _S33)) * _MIX2
        h = h ^ (h >> _S33)
        slot = np.int64(h & np.uint64(mask))
        while True:
            g = table[slot]
            if g < 0:
                table[slot] = groups
                first[groups] = v
                group[v] = groups
                groups += 1
                break
            r = first[g]
            same = True
            for k in range(8):
                if bits[r, k] != bits[v, k]:
                    same = False
                    break
            if same:
                group[v] = g
                break
            slot = (slot + 1) & mask
    return groups


@njit(**INLINE)
def _unit3(x, y, z):
    """(x, y, z) / its length, unchanged where the length is 0."""
    n = math.sqrt(x * x + y * y + z * z)
    if n > 0.0:
        r = 1.0 / n
        return x * r, y * r, z * r
    return x, y, z


@njit(**INLINE)
def _flat(nx, ny, nz, x, y, z):
    """(x, y, z) minus its component along the unit normal n."""
    d = nx * x + ny * y + nz * z
    return x - d * nx, y - d * ny, z - d * nz


@njit(**INLINE)
def _across(nx, ny, nz, x, y, z):
    """(x, y, z) minus its component along the unit normal n, normalised."""
    x, y, z = _flat(nx, ny, nz, x, y, z)
    return _unit3(x, y, z)


@njit(cache=True, nogil=True)
def corner_kernel(lo, hi, positions, faces, normals, uv, orient, good, contrib):
    """Triangles lo..hi-1 (module doc, step 2): orient[f], good[f] and contrib[f, c] (3,) =
    corner c's angle x its projected dP/du (0 where the triangle does not count)."""
    for f in range(lo, hi):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        t21u, t21v = uv[i1, 0] - uv[i0, 0], uv[i1, 1] - uv[i0, 1]
        t31u, t31v = uv[i2, 0] - uv[i0, 0], uv[i2, 1] - uv[i0, 1]
        d1x, d1y, d1z = (positions[i1, 0] - positions[i0, 0], positions[i1, 1]
                         - positions[i0, 1], positions[i1, 2] - positions[i0, 2])
        d2x, d2y, d2z = (positions[i2, 0] - positions[i0, 0], positions[i2, 1]
                         - positions[i0, 1], positions[i2, 2] - positions[i0, 2])
        area = t21u * t31v - t21v * t31u
        sx, sy, sz = t31v * d1x - t21v * d2x, t31v * d1y - t21v * d2y, t31v * d1z - t21v * d2z
        los = math.sqrt(sx * sx + sy * sy + sz * sz)
        ux, uy, uz = t21u * d2x - t31u * d1x, t21u * d2y - t31u * d1y, t21u * d2z - t31u * d1z
        lot = math.sqrt(ux * ux + uy * uy + uz * uz)
        orient[f] = area > 0.0
        good[f] = abs(area) > _FLT_MIN and los > _FLT_MIN and lot > _FLT_MIN
        if not good[f]:
            contrib[f, :, :] = 0.0
            continue
        sign = 1.0 if area > 0.0 else -1.0  # dP/du whichever the uv orientation
        sx, sy, sz = sx / los * sign, sy / los * sign, sz / los * sign
        for c in range(3):
            a, b, e = faces[f, c], faces[f, (c + 2) % 3], faces[f, (c + 1) % 3]
            nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
            px, py, pz = _across(nx, ny, nz, sx, sy, sz)
            ax, ay, az = _flat(nx, ny, nz, positions[b, 0] - positions[a, 0],
                               positions[b, 1] - positions[a, 1],
                               positions[b, 2] - positions[a, 2])
            bx, by, bz = _flat(nx, ny, nz, positions[e, 0] - positions[a, 0],
                               positions[e, 1] - positions[a, 1],
                               positions[e, 2] - positions[a, 2])
            den = (math.sqrt(ax * ax + ay * ay + az * az)
                   * math.sqrt(bx * bx + by * by + bz * bz))
            cos_w = (ax * bx + ay * by + az * bz) / den if den > 0.0 else 0.0  # 0: a zero edge
            w = math.acos(min(max(cos_w, -1.0), 1.0))  # the corner's angle
            contrib[f, c, 0] = w * px
            contrib[f, c, 1] = w * py
            contrib[f, c, 2] = w * pz


@njit(cache=True, nogil=True)
def accumulate_kernel(faces, group, orient, good, contrib, acc):
    """Module doc, step 3: orient[f] of the triangles that do not count set by the vote of
    the counting triangles' corners in their corners' groups (ties: negative);
    acc[2 group + orientation] (2 G, 3) += the corners' contrib. Serial."""
    n_faces = faces.shape[0]
    bad = 0
    for f in range(n_faces):
        if not good[f]:
            bad += 1
    if bad:
        vote = np.zeros(acc.shape[0] // 2)
        for f in range(n_faces):
            if good[f]:
                s = 1.0 if orient[f] else -1.0
                for c in range(3):
                    vote[group[faces[f, c]]] += s
        for f in range(n_faces):
            if not good[f]:
                orient[f] = (vote[group[faces[f, 0]]] + vote[group[faces[f, 1]]]
                             + vote[group[faces[f, 2]]]) > 0.0
    for f in range(n_faces):
        if good[f]:
            o = 1 if orient[f] else 0
            for c in range(3):
                row = 2 * group[faces[f, c]] + o
                for k in range(3):
                    acc[row, k] += contrib[f, c, k]


@njit(cache=True, nogil=True)
def split_kernel(faces, orient, group, acc, normals):
    """Module doc, step 4 -> (tangents (V', 4), faces' (F, 3) int32, remap (V',) int64): new
    vertex i is old vertex remap[i] with one orientation, numbered by (old vertex,
    orientation). Serial."""
    n_faces, n_vert = faces.shape[0], normals.shape[0]
    slot = np.full(2 * n_vert, -1, np.int64)  # 2 vertex + orientation -> new vertex
    for f in range(n_faces):
        o = 1 if orient[f] else 0
        for c in range(3):
            slot[2 * faces[f, c] + o] = 0
    count = 0
    for s in range(2 * n_vert):
        if slot[s] == 0:
            slot[s] = count
            count += 1
    tangents = np.empty((count, 4))
    remap = np.empty(count, np.int64)
    for s in range(2 * n_vert):
        i = slot[s]
        if i < 0:
            continue
        v = s // 2
        remap[i] = v
        row = 2 * group[v] + s % 2
        tx, ty, tz = _unit3(acc[row, 0], acc[row, 1], acc[row, 2])
        if not tx * tx + ty * ty + tz * tz > 0.5:  # no uv gradient here: any vector across N
            nx, ny, nz = normals[v, 0], normals[v, 1], normals[v, 2]
            ax, ay = (0.0, 1.0) if abs(nx) > 0.9 else (1.0, 0.0)
            tx, ty, tz = _across(nx, ny, nz, ax, ay, 0.0)
        tangents[i, 0], tangents[i, 1], tangents[i, 2] = tx, ty, tz
        tangents[i, 3] = 1.0 if s % 2 == 1 else -1.0
    out = np.empty((n_faces, 3), np.int32)
    for f in range(n_faces):
        o = 1 if orient[f] else 0
        for c in range(3):
            out[f, c] = slot[2 * faces[f, c] + o]
    return tangents, out, remap


def mikktspace(positions, faces, normals, uv):
    """MikkTSpace tangents (module doc; arrays as there, C-contiguous) -> ``(tangents (V', 4)
    float64, faces' (F, 3) int32, remap (V',) int64)``: new vertex i copies old vertex
    ``remap[i]`` (V' > V only where a vertex is used by triangles of both uv orientations)."""
    n_faces = faces.shape[0]
    group = np.empty(positions.shape[0], np.int64)
    groups = weld_kernel(positions, normals, uv, group)
    orient = np.empty(n_faces, np.bool_)
    good = np.empty(n_faces, np.bool_)
    contrib = np.empty((n_faces, 3, 3))
    run(corner_kernel, n_faces, positions, faces, normals, uv, orient, good, contrib)
    acc = np.zeros((2 * groups, 3))
    accumulate_kernel(faces, group, orient, good, contrib, acc)
    return split_kernel(faces, orient, group, acc, normals)


@njit(cache=True, nogil=True)
def smooth_normals_kernel(positions, faces, out):
    """out[v] = the normalised sum of the adjacent faces' (p1 - p0) x (p2 - p0) (area
    weighted); where that sum is 0, the unit normal of the last adjacent face (0 for a vertex
    no face uses). Serial."""
    acc = np.zeros(out.shape)
    out[:, :] = 0.0
    for f in range(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        ax, ay, az = (positions[i1, 0] - positions[i0, 0], positions[i1, 1] - positions[i0, 1],
                      positions[i1, 2] - positions[i0, 2])
        bx, by, bz = (positions[i2, 0] - positions[i0, 0], positions[i2, 1] - positions[i0, 1],
                      positions[i2, 2] - positions[i0, 2])
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        ux, uy, uz = _unit3(cx, cy, cz)
        for c in range(3):
            v = faces[f, c]
            acc[v, 0] += cx
            acc[v, 1] += cy
            acc[v, 2] += cz
            out[v, 0], out[v, 1], out[v, 2] = ux, uy, uz
    for v in range(out.shape[0]):
        n = math.sqrt(acc[v, 0] ** 2 + acc[v, 1] ** 2 + acc[v, 2] ** 2)
        if n > 0.0:
            out[v, 0], out[v, 1], out[v, 2] = acc[v, 0] / n, acc[v, 1] / n, acc[v, 2] / n


@njit(cache=True, nogil=True)
def degenerate_kernel(lo, hi, positions, faces, out):
    """out[f] for triangles lo..hi-1: True where |e1 x e2| <= 1e-12 (longest edge)^2 (zero
    area relative to its size; e1 = p1 - p0, e2 = p2 - p0)."""
    for f in range(lo, hi):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        ax, ay, az = (positions[i1, 0] - positions[i0, 0], positions[i1, 1] - positions[i0, 1],
                      positions[i1, 2] - positions[i0, 2])
        bx, by, bz = (positions[i2, 0] - positions[i0, 0], positions[i2, 1] - positions[i0, 1],
                      positions[i2, 2] - positions[i0, 2])
        ex, ey, ez = (positions[i2, 0] - positions[i1, 0], positions[i2, 1] - positions[i1, 1],
                      positions[i2, 2] - positions[i1, 2])
        size2 = max(ax * ax + ay * ay + az * az, bx * bx + by * by + bz * bz,
                    ex * ex + ey * ey + ez * ez)
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        out[f] = math.sqrt(cx * cx + cy * cy + cz * cz) <= 1e-12 * size2
