"""Worley (cellular) noise in 3-D: distances to the nearest and second-nearest feature point
and a per-cell id.

Every unit lattice cell (X, Y, Z) holds one feature point at
``(X, Y, Z) + 0.5 + jitter * (r - 0.5)``, where the three components of ``r`` are 10-bit
fields of ``h = cell_hash(X, Y, Z, seed)`` (bits 0-9, 10-19, 20-29, each ``(k + 0.5) / 1024``).
The search covers the 27 cells around the sample's own; with ``jitter <= 1`` every point stays
inside its cell, which makes F1 exact; F2 can in rare configurations lie two cells away and be
missed (as in most implementations). ``id`` = ``mix(h ^ 0x5BD1E995) >> 8`` / 2**24 of the
nearest cell: a float in [0, 1) constant over each cell's region.

Cell indices are float64 ``floor`` values wrapped modulo ``period`` (> 0) or taken modulo 2**32;
the fraction and all distances are computed in F (float32 or float64) relative to the
sample's own cell, so large coordinates keep full precision.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels.gradient_noise import _FM, _ILIM
from texgraph.kernels.lowlevel import INLINE, cell_hash32, mix32_32, stack_array
from texgraph.kernels.noise_blocks import BLOCK, load_block

M32 = 0xFFFFFFFF


@njit(**INLINE, fastmath=_FM)
def mix32(h):
    """Chris Wellons' lowbias32 finaliser on the low 32 bits of an int64."""
    h ^= h >> 16
    h = (h * 0x7FEB352D) & M32
    h ^= h >> 15
    h = (h * 0x846CA68B) & M32
    h ^= h >> 16
    return h


@njit(**INLINE, fastmath=_FM)
def cell_hash(x, y, z, key):
    return mix32(((x & M32) * 0x8DA6B343 + (y & M32) * 0xD8163841 + (z & M32) * 0xCB1AB31F
                  + key) & M32)


@njit(**INLINE, fastmath=_FM)
def _axis(v, m, per, ci, fr, F):
    if per <= 0:
        for j in range(m):
            c = np.floor(v[j])
            fr[j] = F(v[j] - c)
            ci[j] = np.int64(min(max(c, -_ILIM), _ILIM)) & M32
    else:
        pf = float(per)
        ip = 1.0 / pf
        for j in range(m):
            c = np.floor(v[j])
            fr[j] = F(v[j] - c)
            ci[j] = np.int64(min(max(c - pf * np.floor(c * ip), 0.0), pf - 1.0))


@njit(**INLINE, fastmath=_FM)
def _wrap(c, per):
    if per <= 0:
        return c & M32
    c = c + per if c < 0 else c
    return c - per if c >= per else c


@njit(cache=True, nogil=True, fastmath=_FM)
def cells3(lo, hi, p, xf, seed, jitter, period, F, f1, f2, cid):
    """Rows [lo, hi) of p (N, 3) float64 through the affine xf (3, 4): F1, F2 (Euclidean
    distances, F) and the nearest cell's id in [0, 1) into f1, f2, cid (N,) F."""
    bx, by, bz = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64), \
        stack_array(BLOCK, np.float64)
    cx, cy, cz = stack_array(BLOCK, np.int32), stack_array(BLOCK, np.int32), \
        stack_array(BLOCK, np.int32)  # the low 32 bits: all the hash reads
    fx, fy, fz = stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F)
    d1, d2 = stack_array(BLOCK, F), stack_array(BLOCK, F)
    hid = stack_array(BLOCK, np.uint32)
    key = (seed * 0x9E3779B9) & M32
    jit = F(min(max(jitter, 0.0), 1.0))
    half, q, q0 = F(0.5), F(1.0 / 1024.0), F(0.5 / 1024.0)
    for b0 in range(lo, hi, BLOCK):
        m = min(BLOCK, hi - b0)
        load_block(p, xf, b0, m, bx, by, bz)
        _axis(bx, m, period, cx, fx, F)
        _axis(by, m, period, cy, fy, F)
        _axis(bz, m, period, cz, fz, F)
        for j in range(m):
            d1[j] = F(1e30)
            d2[j] = F(1e30)
            hid[j] = 0
        for dz in range(-1, 2):
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    ox, oy, oz = F(dx) + half, F(dy) + half, F(dz) + half
                    for j in range(m):
                        h = cell_hash32(_wrap(cx[j] + dx, period),
                                        _wrap(cy[j] + dy, period), _wrap(cz[j] + dz, period),
                                        key)
                        rx = F(h & 1023) * q + q0 - half
                        ry = F((h >> 10) & 1023) * q + q0 - half
                        rz = F((h >> 20) & 1023) * q + q0 - half
                        px = ox + jit * rx - fx[j]
                        py = oy + jit * ry - fy[j]
                        pz = oz + jit * rz - fz[j]
                        d = px * px + py * py + pz * pz
                        near = d < d1[j]
                        d2[j] = d1[j] if near else min(d2[j], d)
                        hid[j] = h if near else hid[j]
                        d1[j] = d if near else d1[j]
        o1, o2, oc = f1[b0:b0 + m], f2[b0:b0 + m], cid[b0:b0 + m]
        for j in range(m):
            o1[j] = np.sqrt(d1[j])
            o2[j] = np.sqrt(d2[j])
            oc[j] = F(mix32_32(hid[j] ^ 0x5BD1E995) >> 8) * F(1.0 / 16777216.0)
