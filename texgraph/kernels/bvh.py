"""Bounding-volume hierarchy over triangles: binned-SAH build, closest-hit ray casts.

Build (``build_bvh(positions, faces)``, iterative): top-down over the triangle centroids;
each node splits its longest centroid axis at the best of ``BINS`` - 1 bin boundaries by the
surface-area heuristic (cost = ``TRAVERSAL_COST`` + triangles x child area / node area, in
triangle tests), or becomes a leaf when that is no cheaper than testing its <= ``LEAF_MAX``
triangles. Nodes deeper than ``MAX_DEPTH`` are leaves whatever their size (the traversal
stack is bounded by it); identical centroids are split in the middle of the index range.
From ``PARALLEL_MIN`` triangles on, the top few levels are built first and the subtrees
below them in parallel on the kernel thread pool (each in its own node range, compacted
afterwards): the same tree as a serial build, its nodes numbered differently.

Flat arrays, depth first, the two children of a node stored next to each other:

* ``bounds`` (M, 6) float64: [min x y z, max x y z] of node m, widened outward by a relative
  2^-20 (+ 1e-30) so that it holds the float32-rounded vertices the traversal tests.
* ``child`` (M,) int32: internal node: the left child (the right one is child + 1); leaf:
  its first entry in ``order``.
* ``count`` (M,) int32: 0 for an internal node, else the leaf's triangle count.
* ``order`` (F,) int32: triangle ids in leaf order; ``tris`` (F, 9) float32 their vertices
  v0, v1, v2 in that order (contiguous for the traversal).

Cast (``cast_bvh(lo, hi, bounds, child, count, tris, order, ro, rd, out_t, out_tri, out_u,
out_v)``, for ``texgraph.kernels.parallel.run`` over rays): ray i starts at ro[i] (or ro[0])
along rd[i] (or rd[0]), not necessarily normalised. Two-sided Moller-Trumbore in float64
from the float32 vertices, barycentric tolerance 1e-9 (no leaks between triangles sharing an
edge). Writes the distance along the *normalised* direction to the nearest hit with t > 1e-9
(-1 for a miss), the triangle id (-1) and the barycentrics (u, v) of v1 and v2 (v0 has
1 - u - v).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import INLINE
from texgraph.kernels.parallel import run, threads

BINS = 8
LEAF_MAX = 8
TRAVERSAL_COST = 2.0  # a node visit, in triangle tests (SAH)
MAX_DEPTH = 60
PARALLEL_MIN = 1 << 15  # triangles; smaller meshes build on one thread
_BARY_EPS = 1e-9
_T_MIN = 1e-9
_INFLATE = 2.0 ** -20


@njit(cache=True, nogil=True)
def _tri_boxes(lo, hi, pos, faces, box):
    """box[f] = (min xyz, max xyz, centroid of the box xyz) of triangle f, f in [lo, hi)."""
    for f in range(lo, hi):
        for k in range(3):
            a = pos[faces[f, 0], k]
            b = pos[faces[f, 1], k]
            c = pos[faces[f, 2], k]
            mn = min(a, b, c)
            mx = max(a, b, c)
            box[f, k] = mn
            box[f, 3 + k] = mx
            box[f, 6 + k] = 0.5 * (mn + mx)


@njit(cache=True, nogil=True)
def _area(box):
    dx, dy, dz = box[3] - box[0], box[4] - box[1], box[5] - box[2]
    if dx < 0.0:
        return 0.0
    return dx * dy + dy * dz + dz * dx


@njit(**INLINE)
def _union(a, i, b, j, out, m):
    """out[m] = a[i] grown by b[j]: rows of two (min xyz, max xyz) boxes (12 values)."""
    for g in (0, 6):
        for k in range(g, g + 3):
            out[m, k] = min(a[i, k], b[j, k])
            out[m, k + 3] = max(a[i, k + 3], b[j, k + 3])


@njit(cache=True, nogil=True)
def _range_boxes(box, lo, hi, out):
    """out[:6] = box of the triangles in rows lo..hi-1 of box, out[6:] = box of their
    centroids."""
    out[0:3], out[3:6], out[6:9], out[9:12] = 1e300, -1e300, 1e300, -1e300
    for j in range(lo, hi):
        for k in range(3):
            out[k] = min(out[k], box[j, k])
            out[3 + k] = max(out[3 + k], box[j, 3 + k])
            out[6 + k] = min(out[6 + k], box[j, 6 + k])
            out[9 + k] = max(out[9 + k], box[j, 6 + k])


@njit(cache=True, nogil=True)
def _build(box, order, bounds, child, count, root, lo0, hi0, depth0, next_node, stop_depth):
    """Build the subtree of node ``root`` over order[lo0:hi0] (at depth ``depth0``), its
    descendants taking node slots from ``next_node`` on; returns the next free slot. A node
    at ``stop_depth`` that would split is left pending: count = -(its triangle count),
    child = its first entry (build_bvh builds those subtrees in parallel). ``box`` is
    (F, 9): triangle box min, max and box centre, row j for triangle order[j] (the
    partition moves both, so the passes over a node read its rows in sequence). Each stack
    entry carries its node's triangle box and centroid box, taken from the parent's bins."""
    size = MAX_DEPTH + 2
    st = np.empty((size, 4), np.int64)  # node, lo, hi, depth
    st_box = np.empty((size, 12))  # triangle box, centroid box
    bins = np.empty((BINS, 12))  # triangle box, centroid box of each bin
    bin_n = np.empty(BINS, np.int64)
    lbox = np.empty((BINS, 12))  # boxes of bins [0, i] ...
    left_n = np.empty(BINS, np.int64)
    rbox = np.empty((BINS, 12))  # ... and of bins [i, nb)
    right_n = np.empty(BINS, np.int64)
    st[0, 0], st[0, 1], st[0, 2], st[0, 3] = root, lo0, hi0, depth0
    _range_boxes(box, lo0, hi0, st_box[0])
    sp = 1
    n_nodes = next_node
    while sp > 0:
        sp -= 1
        node, lo, hi, depth = st[sp, 0], st[sp, 1], st[sp, 2], st[sp, 3]
        b = st_box[sp, :6]
        c = st_box[sp, 6:]
        for k in range(3):
            pad = _INFLATE * max(abs(b[k]), abs(b[3 + k]), b[3 + k] - b[k]) + 1e-30
            bounds[node, k] = b[k] - pad
            bounds[node, 3 + k] = b[3 + k] + pad
        n = hi - lo
        axis = 0
        for k in (1, 2):
            if c[3 + k] - c[k] > c[3 + axis] - c[axis]:
                axis = k
        extent = c[3 + axis] - c[axis]
        if n <= 1 or depth >= MAX_DEPTH or (n <= LEAF_MAX and not extent > 0.0):
            child[node], count[node] = lo, n
            continue
        if depth >= stop_depth and n > LEAF_MAX:
            child[node], count[node] = lo, -n
            continue
        mid = -1
        if extent > 0.0:
            nb = min(BINS, n)
            scale = nb * (1.0 - 1e-9) / extent
            base = c[axis]
            for i in range(nb):
                bin_n[i] = 0
                for k in range(3):
                    bins[i, k], bins[i, 3 + k], bins[i, 6 + k], bins[i, 9 + k] = (
                        1e300, -1e300, 1e300, -1e300)
            for j in range(lo, hi):
                i = min(int((box[j, 6 + axis] - base) * scale), nb - 1)
                bin_n[i] += 1
                for k in range(3):
                    bins[i, k] = min(bins[i, k], box[j, k])
                    bins[i, 3 + k] = max(bins[i, 3 + k], box[j, 3 + k])
                    bins[i, 6 + k] = min(bins[i, 6 + k], box[j, 6 + k])
                    bins[i, 9 + k] = max(bins[i, 9 + k], box[j, 6 + k])
            for k in range(12):
                lbox[0, k], rbox[nb - 1, k] = bins[0, k], bins[nb - 1, k]
            left_n[0], right_n[nb - 1] = bin_n[0], bin_n[nb - 1]
            for i in range(1, nb):
                _union(lbox, i - 1, bins, i, lbox, i)
                left_n[i] = left_n[i - 1] + bin_n[i]
                _union(rbox, nb - i, bins, nb - 1 - i, rbox, nb - 1 - i)
                right_n[nb - 1 - i] = right_n[nb - i] + bin_n[nb - 1 - i]
            best, best_i = 1e308, -1
            for i in range(1, nb):  # split i: bins [0, i) left, [i, nb) right
                if left_n[i - 1] == 0 or right_n[i] == 0:
                    continue
                cost = _area(lbox[i - 1]) * left_n[i - 1] + _area(rbox[i]) * right_n[i]
                if cost < best:
                    best, best_i = cost, i
            if n <= LEAF_MAX and (best_i < 0 or TRAVERSAL_COST + best / max(_area(b), 1e-300) >= n):
                child[node], count[node] = lo, n
                continue
            if best_i > 0:
                i, j = lo, hi - 1
                while i <= j:  # partition: bins < best_i first
                    if min(int((box[i, 6 + axis] - base) * scale), nb - 1) < best_i:
                        i += 1
                    else:
                        order[i], order[j] = order[j], order[i]
                        for k in range(9):
                            box[i, k], box[j, k] = box[j, k], box[i, k]
                        j -= 1
                if lo < i < hi:
                    mid = i
                    for k in range(12):
                        st_box[sp + 1, k], st_box[sp, k] = lbox[best_i - 1, k], rbox[best_i, k]
        left = n_nodes
        n_nodes += 2
        child[node], count[node] = left, 0
        if mid < 0:  # identical centroids (or no useful split): halve the index range
            mid = (lo + hi) // 2
            _range_boxes(box, mid, hi, st_box[sp])
            _range_boxes(box, lo, mid, st_box[sp + 1])
        st[sp, 0], st[sp, 1], st[sp, 2], st[sp, 3] = left + 1, mid, hi, depth + 1
        st[sp + 1, 0], st[sp + 1, 1], st[sp + 1, 2], st[sp + 1, 3] = left, lo, mid, depth + 1
        sp += 2
    return n_nodes


@njit(cache=True, nogil=True)
def _gather(lo, hi, pos, faces, order, tris):
    """tris[j] = the vertices of triangle order[j], j in [lo, hi)."""
    for j in range(lo, hi):
        f = order[j]
        for a in range(3):
            for k in range(3):
                tris[j, 3 * a + k] = pos[faces[f, a], k]


class BVH:
    """A built hierarchy (module doc); ``nbytes`` counts its arrays."""

    def __init__(self, bounds, child, count, order, tris):
        self.bounds, self.child, self.count, self.order, self.tris = (
            bounds, child, count, order, tris)

    @property
    def n_nodes(self) -> int:
        return int(self.child.shape[0])

    @property
    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in (self.bounds, self.child, self.count, self.order,
                                          self.tris)))

    def cast(self, ro, rd, out_t, out_tri, out_u, out_v) -> None:
        """Closest hits of all rays (cast_bvh), split over the kernel thread pool."""
        run(cast_bvh, out_t.shape[0], self.bounds, self.child, self.count, self.tris,
            self.order, ro, rd, out_t, out_tri, out_u, out_v)


def build_bvh(positions: np.ndarray, faces: np.ndarray) -> BVH:
    """The BVH of triangles ``faces`` (F, 3) over ``positions`` (V, 3) (module doc)."""
    pos = np.ascontiguousarray(positions, np.float64)
    fc = np.ascontiguousarray(faces, np.int32)
    n = fc.shape[0]
    if n == 0:
        raise ValueError("a BVH needs at least one triangle")
    box = np.empty((n, 9))
    run(_tri_boxes, n, pos, fc, box)
    order = np.arange(n, dtype=np.int32)
    workers = threads()
    top = min(6, max(1, workers * 4 - 1).bit_length()) if n >= PARALLEL_MIN else MAX_DEPTH
    slots = 2 * n + 256  # < 128 top nodes + a region of 2 k slots per k-triangle subtree
    bounds = np.empty((slots, 6))
    child = np.empty(slots, np.int32)
    count = np.empty(slots, np.int32)
    m = _build(box, order, bounds, child, count, 0, 0, n, 0, 1, top)
    pend = np.flatnonzero(count[:m] < 0)
    if len(pend):
        bounds, child, count = _subtrees(box, order, bounds, child, count, m, pend, top)
    else:
        bounds, child, count = bounds[:m].copy(), child[:m].copy(), count[:m].copy()
    tris = np.empty((n, 9), np.float32)
    run(_gather, n, pos, fc, order, tris)
    return BVH(bounds, child, count, order, tris)


def _subtrees(box, order, bounds, child, count, m, pend, depth):
    """Build the pending subtrees (largest first, over the kernel thread pool), each into
    its own node region, then close the gaps between the regions."""
    first = child[pend].astype(np.int64)
    size = -count[pend].astype(np.int64)
    start = m + 2 * first
    end = np.empty_like(start)

    def one(s):
        end[s] = _build(box, order, bounds, child, count, int(pend[s]), int(first[s]),
                        int(first[s] + size[s]), depth, int(start[s]), MAX_DEPTH + 1)

    _each(one, list(np.argsort(-size)))
    by_start = np.argsort(start)
    keep = [np.arange(m)] + [np.arange(start[s], end[s]) for s in by_start]
    idx = np.concatenate(keep)
    new_start = m + np.concatenate([[0], np.cumsum((end - start)[by_start])[:-1]])
    b, c, k = bounds[idx], child[idx].astype(np.int64), count[idx]
    inner = (k == 0) & (c >= m)
    region = np.searchsorted(start[by_start], c[inner], side="right") - 1
    c[inner] += (new_start - start[by_start])[region]
    return b, c.astype(np.int32), k


def _each(fn, items) -> None:
    """fn(item) for every item: the first on the calling thread, the others on the kernel
    pool (as parallel.run shares its chunks; serially inside a pool task)."""
    from texgraph.kernels import parallel

    if threads() == 1 or len(items) < 2 or getattr(parallel._local, "inside", False):
        for it in items:
            fn(it)
        return
    futures = [parallel._get_pool().submit(fn, it) for it in items[1:]]
    fn(items[0])
    for f in futures:
        f.result()


@njit(**INLINE)
def _slab(bounds, m, ox, oy, oz, ix, iy, iz, t_max):
    """Entry distance of the ray into box m, or inf when it misses or enters beyond t_max."""
    t0x = (bounds[m, 0] - ox) * ix
    t1x = (bounds[m, 3] - ox) * ix
    t0y = (bounds[m, 1] - oy) * iy
    t1y = (bounds[m, 4] - oy) * iy
    t0z = (bounds[m, 2] - oz) * iz
    t1z = (bounds[m, 5] - oz) * iz
    tn = max(min(t0x, t1x), min(t0y, t1y), min(t0z, t1z), 0.0)
    tf = min(max(t0x, t1x), max(t0y, t1y), max(t0z, t1z), t_max)
    return tn if tn <= tf else math.inf


@njit(**INLINE)
def _inv(d):
    if d == 0.0:
        return 1e300
    return 1.0 / d


@njit(cache=True, nogil=True)
def cast_bvh(lo, hi, bounds, child, count, tris, order, ro, rd, out_t, out_tri, out_u, out_v):
    st = np.empty(MAX_DEPTH + 4, np.int64)
    st_t = np.empty(MAX_DEPTH + 4)
    for i in range(lo, hi):
        jo = i if ro.shape[0] > 1 else 0
        jd = i if rd.shape[0] > 1 else 0
        dx, dy, dz = rd[jd, 0], rd[jd, 1], rd[jd, 2]
        inv_len = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        dx, dy, dz = dx * inv_len, dy * inv_len, dz * inv_len
        ox, oy, oz = ro[jo, 0], ro[jo, 1], ro[jo, 2]
        ix, iy, iz = _inv(dx), _inv(dy), _inv(dz)
        best, hit, bu, bv = math.inf, -1, 0.0, 0.0
        sp = 0
        node = 0
        # int64 node indices throughout: a literal 0 or the int32 child entry would each
        # compile another specialisation of _slab
        go = _slab(bounds, np.int64(0), ox, oy, oz, ix, iy, iz, best) < math.inf
        while go:
            n = count[node]
            if n > 0:
                first = child[node]
                for j in range(first, first + n):
                    e1x = float(tris[j, 3]) - tris[j, 0]
                    e1y = float(tris[j, 4]) - tris[j, 1]
                    e1z = float(tris[j, 5]) - tris[j, 2]
                    e2x = float(tris[j, 6]) - tris[j, 0]
                    e2y = float(tris[j, 7]) - tris[j, 1]
                    e2z = float(tris[j, 8]) - tris[j, 2]
                    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x
                    det = e1x * px + e1y * py + e1z * pz
                    if det == 0.0:
                        continue
                    inv = 1.0 / det
                    tx, ty, tz = ox - tris[j, 0], oy - tris[j, 1], oz - tris[j, 2]
                    u = (tx * px + ty * py + tz * pz) * inv
                    if u < -_BARY_EPS or u > 1.0 + _BARY_EPS:
                        continue
                    qx, qy, qz = ty * e1z - tz * e1y, tz * e1x - tx * e1z, tx * e1y - ty * e1x
                    v = (dx * qx + dy * qy + dz * qz) * inv
                    if v < -_BARY_EPS or u + v > 1.0 + _BARY_EPS:
                        continue
                    t = (e2x * qx + e2y * qy + e2z * qz) * inv
                    if _T_MIN < t < best:
                        best, hit, bu, bv = t, j, u, v
            else:
                left = child[node]
                tl = _slab(bounds, np.int64(left), ox, oy, oz, ix, iy, iz, best)
                tr = _slab(bounds, left + 1, ox, oy, oz, ix, iy, iz, best)
                if tl < math.inf or tr < math.inf:
                    near, far, t_far = left, left + 1, tr
                    if tr < tl:
                        near, far, t_far = left + 1, left, tl
                    if t_far < math.inf:
                        st[sp], st_t[sp] = far, t_far
                        sp += 1
                    node = near
                    continue
            go = False
            while sp > 0:  # the next pending node still nearer than the best hit
                sp -= 1
                if st_t[sp] <= best:
                    node, go = st[sp], True
                    break
        if hit >= 0:
            out_t[i], out_tri[i], out_u[i], out_v[i] = best, order[hit], bu, bv
        else:
            out_t[i], out_tri[i], out_u[i], out_v[i] = -1.0, -1, 0.0, 0.0
