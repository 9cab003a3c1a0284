"""Ray casting of given rays on the analytic shapes (object space).

``CASTERS[geometry type](lo, hi, prm, ro, rd, out_t, out_prim, out_inside)``: for ray i in
[lo, hi) (origin ro[i] or ro[0], direction rd[i] or rd[0], not necessarily normalised) writes
the distance along the *normalised* direction to the nearest hit (-1 for a miss), the
primitive (cube face 0..5 = +x, -x, +y, -y, +z, -z; sphere index in a grid, row-major; else
0) and whether the ray started inside the (closed) surface. Types: sphere, plane, cube,
torus (prm = R, r), sphere_grid (prm = rows, cols, spacing).

The intersections and the kernel are texgraph/kernels/primary.py's (``cast_rows``, here with
one ray per row); the geometry pass calls that kernel directly, on image rows, generating
pixel-centre rays itself. These wrappers serve tests and callers that hold ray arrays.
"""

from __future__ import annotations

import functools

import numpy as np

from texgraph.kernels import primary

_NO_FRAME = np.zeros((4, 3))


def _cast(kind: int, lo, hi, prm, ro, rd, out_t, out_prim, out_inside) -> None:
    ro = np.ascontiguousarray(ro, np.float64).reshape(-1, 3)
    rd = np.ascontiguousarray(rd, np.float64).reshape(-1, 3)
    counts = np.empty(len(out_t), np.int64)
    primary.cast_rows(lo, hi, kind, np.asarray(prm, np.float64), _NO_FRAME, False, 1,
                      len(out_t), ro, rd, out_t, out_prim, out_inside, counts)


CASTERS = {name: functools.partial(_cast, kind) for name, kind in primary.KINDS.items()}
