"""PNG scanline un-filtering (RFC 2083 / PNG spec section 9) for the 16-bit decoder.

Pillow decodes 16-bit RGB, RGBA and grey+alpha PNGs to 8 bits, so ``texgraph.images.png16`` parses
those files itself; this kernel reverses the per-row filters (None, Sub, Up, Average, Paeth).
All arithmetic is on bytes modulo 256, as the spec defines it.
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
