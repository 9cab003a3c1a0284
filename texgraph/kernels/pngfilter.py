"""PNG scanline filtering and un-filtering (RFC 2083 / PNG spec section 9).

Pillow decodes 16-bit RGB, RGBA and grey+alpha PNGs to 8 bits, so ``texgraph.images.png16`` parses
those files itself; ``unfilter_rows`` reverses the per-row filters (None, Sub, Up, Average,
Paeth) and ``filter_rows`` chooses and applies them when writing (every texgraph PNG, the
16k-a-side files of tiled bakes included). All arithmetic is on bytes modulo 256, as the spec
defines it.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def unfilter_rows(lo, hi, raw, start, stride, bpp, out):
    """Un-filter rows [lo, hi) of one (sub-)image into ``out`` (rows, stride) uint8.

    ``raw`` is the inflated byte stream; row r's filter byte is at ``start + r*(stride+1)``.
    Row r reads the already un-filtered row r-1, so this kernel must run serially over the
    whole image (``lo = 0``): it is not split with ``parallel.run``. Returns -1 on success or
    the first row whose filter type is invalid.
    """
    for r in range(lo, hi):
        base = start + r * (stride + 1)
        ftype = raw[base]
        if ftype > 4:
            return r
        for x in range(stride):
            cur = np.int32(raw[base + 1 + x])
            a = np.int32(out[r, x - bpp]) if x >= bpp else np.int32(0)
            b = np.int32(out[r - 1, x]) if r > 0 else np.int32(0)
            if ftype == 1:
                cur += a
            elif ftype == 2:
                cur += b
            elif ftype == 3:
                cur += (a + b) >> 1
            elif ftype == 4:
                c = np.int32(out[r - 1, x - bpp]) if (r > 0 and x >= bpp) else np.int32(0)
                p = a + b - c
                pa = abs(p - a)
                pb = abs(p - b)
                pc = abs(p - c)
                if pa <= pb and pa <= pc:
                    cur += a
                elif pb <= pc:
                    cur += b
                else:
                    cur += c
            out[r, x] = np.uint8(cur & 255)
    return -1


@njit(cache=True, nogil=True)
def _predict(kind, a, b, c):
    if kind == 0:
        return 0
    if kind == 1:
        return a
    if kind == 2:
        return b
    if kind == 3:
        return (a + b) >> 1
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    if pa <= pb and pa <= pc:
        return a
    return b if pb <= pc else c


@njit(cache=True, nogil=True)
def filter_rows(lo, hi, rows, prev, bpp, out):
    """Filter rows [lo, hi) of (H, stride) uint8 ``rows`` into ``out`` (H, stride + 1): per
    row the filter (None, Sub, Up, Average, Paeth) whose bytes, read as signed, have the least
    sum of absolute values (the first on ties; PNG spec 12.8's heuristic), its type byte first.
    ``prev`` (stride,) is the row above row 0 (zeros for an image's first row). Rows are
    independent given the raw rows, so this may be split with ``parallel.run``."""
    stride = rows.shape[1]
    sums = np.zeros(5, np.int64)
    for r in range(lo, hi):
        above = rows[r - 1] if r > 0 else prev
        sums[:] = 0
        for x in range(stride):
            cur = np.int32(rows[r, x])
            a = np.int32(rows[r, x - bpp]) if x >= bpp else np.int32(0)
            b = np.int32(above[x])
            c = np.int32(above[x - bpp]) if x >= bpp else np.int32(0)
            for k in range(5):
                d = (cur - _predict(k, a, b, c)) & 255
                sums[k] += 256 - d if d > 127 else d
        best = np.int64(0)  # not a literal 0: that would compile _predict once more
        for k in range(1, 5):
            if sums[k] < sums[best]:
                best = k
        out[r, 0] = best
        for x in range(stride):
            cur = np.int32(rows[r, x])
            a = np.int32(rows[r, x - bpp]) if x >= bpp else np.int32(0)
            b = np.int32(above[x])
            c = np.int32(above[x - bpp]) if x >= bpp else np.int32(0)
            out[r, x + 1] = np.uint8((cur - _predict(best, a, b, c)) & 255)
