"""Per-vertex tangents for meshes: MikkTSpace's ``genTangSpaceDefault`` reproduced per
triangle corner (the convention normal maps baked by other tools assume; mesh.py's module
doc says how and where it differs), and area-weighted smooth normals."""

from __future__ import annotations

import numpy as np


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v / |v| where |v| > 0 else 0, |v|), along the last axis."""
    n = np.sqrt(_dot(v, v))
    return v / np.where(n > 0, n, 1.0)[..., None], n


def _smooth_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (a vertex whose sum cancels takes one adjacent face's)."""
    p = positions[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = np.zeros_like(positions)
    out[faces.ravel()] = np.repeat(_unit(fn)[0], 3, axis=0)
    acc, n = _unit(np.stack([np.bincount(faces.ravel(), np.repeat(fn[:, k], 3), len(positions))
                             for k in range(3)], axis=1))
    return np.where((n > 0)[:, None], acc, out)


def _weld(rows: np.ndarray) -> np.ndarray:
    """Index of each row among the distinct rows, compared as float32 as MikkTSpace does."""
    k = np.ascontiguousarray(rows.astype(np.float32) + np.float32(0.0))  # -0 -> +0
    bits, h = k.view(np.uint32).astype(np.uint64), np.zeros(len(k), np.uint64)
    for j in range(bits.shape[1]):  # FNV-style hash, verified below
        h = (h ^ bits[:, j]) * np.uint64(0x100000001B3)
    _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
    if np.array_equal(k[first][inverse.reshape(-1)], k):
        return inverse.reshape(-1)
    return np.unique(k.view(np.dtype((np.void, k.shape[1] * 4))).ravel(),
                     return_inverse=True)[1].reshape(-1)  # a hash collision: compare bytes


def generate_tangents(positions: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                      uv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MikkTSpace tangents (module doc) -> ``(tangents (V', 4), faces' (F, 3) int32, remap
    (V',))``: new vertex i copies old vertex ``remap[i]`` (V' > V only where a vertex is used
    by triangles of both uv orientations). ``normals`` unit length, uv v up."""
    faces = np.asarray(faces, np.int64)
    weld = _weld(np.hstack([positions, normals, uv]))
    groups = 2 * (int(weld.max()) + 1)
    fc = [np.ascontiguousarray(faces[:, c]) for c in range(3)]
    p, n = [positions[i] for i in fc], [normals[i] for i in fc]
    t21, t31 = uv[fc[1]] - uv[fc[0]], uv[fc[2]] - uv[fc[0]]
    d1, d2 = p[1] - p[0], p[2] - p[0]
    area = t21[:, 0] * t31[:, 1] - t21[:, 1] * t31[:, 0]
    vos, los = _unit(t31[:, 1:] * d1 - t21[:, 1:] * d2)
    lot = _unit(t21[:, :1] * d2 - t31[:, :1] * d1)[1]
    tiny = np.finfo(np.float32).tiny
    good = (np.abs(area) > tiny) & (los > tiny) & (lot > tiny)
    orient = area > 0
    vos *= np.where(orient, 1.0, -1.0)[:, None]  # dP/du whichever the uv orientation
    if not good.all():  # zero uv area: join the orientation most corners around it have
        wf = weld[faces]
        vote = np.bincount(wf[good].ravel(), np.repeat(np.where(orient[good], 1.0, -1.0), 3),
                           groups // 2)
        orient = np.where(good, orient, vote[wf].sum(axis=1) > 0)
    acc = np.zeros((groups, 3))
    for c in range(3):  # corner c: dP/du and both edges projected on its normal, angle weight
        nc = n[c]
        proj = _unit(vos - _dot(nc, vos)[:, None] * nc)[0]
        e1, e2 = p[(c + 2) % 3] - p[c], p[(c + 1) % 3] - p[c]
        e1 = _unit(e1 - _dot(nc, e1)[:, None] * nc)[0]
        e2 = _unit(e2 - _dot(nc, e2)[:, None] * nc)[0]
        weight = np.arccos(np.clip(_dot(e1, e2), -1.0, 1.0)) * good
        g = 2 * weld[fc[c]] + orient
        for k in range(3):
            acc[:, k] += np.bincount(g, weight * proj[:, k], groups)
    key = faces * 2 + orient[:, None]  # (old vertex, orientation) -> new vertex
    mark = np.zeros(2 * len(positions), bool)
    mark[key] = True
    used = np.flatnonzero(mark)
    tangents = np.empty((len(used), 4))
    tangents[:, :3] = _unit(acc)[0][2 * weld[used // 2] + used % 2]
    tangents[:, 3] = np.where(used % 2 == 1, 1.0, -1.0)
    zero = ~(_dot(tangents[:, :3], tangents[:, :3]) > 0.5)
    if zero.any():  # no uv gradient around the vertex: any unit vector across its normal
        nz = normals[used[zero] // 2]
        a = np.where((np.abs(nz[:, 0]) > 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
        tangents[zero, :3] = _unit(a - _dot(a, nz)[:, None] * nz)[0]
    return tangents, (np.cumsum(mark) - 1)[key].astype(np.int32), used // 2


# -- validation ------------------------------------------------------------------------------
