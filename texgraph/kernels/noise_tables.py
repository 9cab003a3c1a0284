"""Gradient-noise hash tables (the kernels are kernels/gradient_noise.py).

Tables
------
``tables(seed)`` -> (1028,) uint8: four 256-byte tables at T_PERM, T_CODE3, T_CODE4, T_SLICE
and 4 bytes of padding (``lowlevel.blut``'s gathers read past an entry). The tables: the
permutation p (Perlin's ``p[]``; his doubled 512-entry array is p indexed mod 256); the
gradient code of ``p[i] & 15``; the 4-D gradient code of ``q[i]`` (q = the inverse
permutation); the 4-D slice keys ``T[W] = (p[W] - p[0]) & 255``. Seed 0 is Ken Perlin's
reference permutation (ImprovedNoise, 2002); any other seed is numpy's
``Generator(PCG64(seed)).permutation(256)``.
"""

from __future__ import annotations

import functools

import numpy as np

KEN_PERM = (
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69,
    142, 8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219,
    203, 117, 35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175,
    74, 165, 71, 134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60, 211, 133, 230,
    220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1, 216, 80, 73, 209, 76,
    132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100, 109, 198, 173,
    186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163,
    70, 221, 153, 101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232,
    178, 185, 112, 104, 218, 246, 97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162,
    241, 81, 51, 145, 235, 249, 14, 239, 107, 49, 192, 214, 31, 181, 199, 106, 157, 184, 84, 204,
    176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222, 114, 67, 29, 24, 72, 243, 141,
    128, 195, 78, 66, 215, 61, 156, 180)


def _pack(v: int, k: int) -> int:
    """v in {-1, 0, 1} as the 2-bit two's-complement field k (bits 7 - 2k and 6 - 2k)."""
    return (int(v) & 3) << (6 - 2 * k)


def _gradient_codes() -> np.ndarray:
    """Perlin's reference ``grad(h, x, y, z)`` for h = 0..15 as packed (gx, gy, gz) fields."""
    codes = []
    for h in range(16):
        e = np.eye(3, dtype=np.int64)
        u = e[0] if h < 8 else e[1]
        v = e[1] if h < 4 else (e[0] if h in (12, 14) else e[2])
        g = (-u if h & 1 else u) + (-v if h & 2 else v)
        codes.append(_pack(g[0], 0) | _pack(g[1], 1) | _pack(g[2], 2))
    return np.array(codes, np.int64)


_CODES = _gradient_codes()
T_PERM, T_CODE3, T_CODE4, T_SLICE = 0, 256, 512, 768  # byte offsets of the four tables


@functools.lru_cache(maxsize=64)
def _tables(seed: int) -> np.ndarray:
    if seed == 0:
        perm = np.array(KEN_PERM, np.int64)
    else:
        perm = np.random.Generator(np.random.PCG64(seed)).permutation(256)
    inv = np.empty(256, np.int64)
    inv[perm] = np.arange(256)
    tab = np.zeros(1024 + 4, np.int64)  # 4 bytes of padding: lowlevel.blut's gathers
    tab[T_PERM:T_PERM + 256] = perm
    tab[T_CODE3:T_CODE3 + 256] = _CODES[perm & 15]
    tab[T_CODE4:T_CODE4 + 256] = _CODES[inv & 15] | np.where(inv & 16, _pack(-1, 3),
                                                             _pack(1, 3))
    tab[T_SLICE:T_SLICE + 256] = (perm - perm[0]) & 255
    tab = tab.astype(np.uint8)
    tab.flags.writeable = False
    return tab


def tables(seed: int) -> np.ndarray:
    """The (1028,) uint8 hash tables of ``seed`` (0 <= seed < 2**63), cached, read-only."""
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return _tables(seed)
