"""How the noise kernels move a block of samples in and out of their stack arrays.

A kernel works on blocks of ``BLOCK`` samples (``gradient_noise``'s Layout): ``load_block`` /
``load_points`` bring a block's points in through the node's affine transform, cleaned
(``clean``: NaN -> 0, clamped to +-1e280 so that coordinate * frequency stays finite),
``pad_points`` rounds a short block up to whole vectors, ``store_block`` writes results out.

All index the block's slices from 0 (``lowlevel`` module doc, Slices).
"""

from __future__ import annotations

from numba import njit

from texgraph.kernels.lowlevel import INLINE, rows
from texgraph.kernels.octave_fade import _FM

BLOCK = 256
VEC = 64  # samples: a multiple of every vector loop's width (LLVM's, times its unroll)
_VLIM = 1e280  # inputs are clamped here so that coordinate * frequency stays finite


@njit(**INLINE, fastmath=_FM)
def clean(v):
    """Finite coordinate: NaN -> 0, clamped to +-_VLIM."""
    v = v if v == v else 0.0
    return min(max(v, -_VLIM), _VLIM)


@njit(**INLINE, fastmath=_FM)
def load_block(p, xf, b0, m, bx, by, bz):
    """Rows [b0, b0 + m) of p (C-contiguous (N, >= 3)) through the affine ``xf`` (3, 4) into
    bx, by, bz; cleaned before (so a NaN coordinate reads as 0 without spreading to the
    others) and after. Three columns (every caller's) are read as one flat slice."""
    flat, k = rows(p, b0, b0 + m), p.shape[1]
    if k == 3:  # the literal stride: whole-vector loads and shuffles
        for j in range(m):
            _load1(flat[3 * j], flat[3 * j + 1], flat[3 * j + 2], xf, j, bx, by, bz)
    else:
        for j in range(m):
            _load1(flat[k * j], flat[k * j + 1], flat[k * j + 2], xf, j, bx, by, bz)


@njit(**INLINE, fastmath=_FM)
def _load1(x, y, z, xf, j, bx, by, bz):
    x, y, z = clean(x), clean(y), clean(z)
    bx[j] = clean(xf[0, 0] * x + xf[0, 1] * y + xf[0, 2] * z + xf[0, 3])
    by[j] = clean(xf[1, 0] * x + xf[1, 1] * y + xf[1, 2] * z + xf[1, 3])
    bz[j] = clean(xf[2, 0] * x + xf[2, 1] * y + xf[2, 2] * z + xf[2, 3])


@njit(**INLINE)
def store_block(out, b0, m, v):
    """out[b0:b0 + m] = v[:m], through a slice indexed from 0."""
    ob = out[b0:b0 + m]
    for j in range(m):
        ob[j] = v[j]


@njit(**INLINE)
def load_points(p, w, ws, xf, b0, m, bx, by, bz, bw, four):
    """``load_block``, and (``four``) w[b0 + j] (ws = 1) or w[0] (ws = 0) cleaned into bw[j]."""
    load_block(p, xf, b0, m, bx, by, bz)
    if four and ws:
        wb = w[b0:b0 + m]
        for j in range(m):
            bw[j] = clean(wb[j])
    elif four:
        for j in range(m):
            bw[j] = clean(w[0])


@njit(**INLINE)
def pad_points(m, bx, by, bz, bw):
    """Where a block of m samples' octave loops end, mm: m rounded up to whole vectors, with
    the points past m zeroed. A short last block would otherwise take other code paths (an
    epilogue loop), whose roundings differ, so a sample's bits would depend on where its
    block ends (region bakes must not)."""
    mm = min(BLOCK, -(-m // VEC) * VEC)
    for j in range(m, mm):
        bx[j], by[j], bz[j], bw[j] = 0.0, 0.0, 0.0, 0.0
    return mm
