"""A PNG written strip by strip, for images too large to hold in memory (tiled bakes).

``PNGStripWriter`` takes the rows top to bottom in strips of any height: each strip is
filtered as ``png16.encode`` filters a whole image (the row above a strip's first row is kept
from the previous strip, so the filters and hence the pixels are the same) and fed to one
zlib stream whose output goes out in IDAT chunks as it is produced. Memory is one strip. The
file is written atomically (``fileio.open_atomic``): an interrupted write leaves no file.
"""

from __future__ import annotations

import contextlib
import zlib
from pathlib import Path

import numpy as np

from texgraph.core.fileio import open_atomic
from texgraph.images import png16

MAX_SIDE = (1 << 31) - 1  # the PNG format's limit on width and height
_IDAT_BYTES = 1 << 20


class PNGStripWriter:
    """``with PNGStripWriter(path, width, height, channels, bits, srgb) as w: w.write(codes)``
    with uint8 (bits 8) or uint16 (bits 16) codes of shape (rows, width, channels), rows
    summing to ``height``. ``srgb`` writes the sRGB chunk (the codes are sRGB-encoded)."""

    def __init__(self, path, width: int, height: int, channels: int, bits: int, srgb: bool):
        if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
            raise ValueError(f"a PNG is at most {MAX_SIDE} pixels a side, got {width}x{height}")
        if bits not in (8, 16) or channels not in (1, 2, 3, 4):
            raise ValueError(f"cannot write {channels} channels of {bits} bits as PNG")
        self.path, self.width, self.height = Path(path), int(width), int(height)
        self.channels, self.bits = int(channels), int(bits)
        self.bpp = self.channels * self.bits // 8
        self.rows = 0
        self._prev: np.ndarray | None = None
        self._z = zlib.compressobj(6)
        self._stack = contextlib.ExitStack()
        self._file = self._stack.enter_context(open_atomic(self.path))
        self._file.write(png16.header(self.width, self.height, self.bits, self.channels,
                                      ((b"sRGB", b"\x00"),) if srgb else ()))
        self._pending = bytearray()

    def write(self, codes: np.ndarray) -> None:
        codes = np.asarray(codes)
        if codes.ndim == 2:
            codes = codes[:, :, None]
        want = np.uint8 if self.bits == 8 else np.uint16
        if codes.dtype != want or codes.shape[1:] != (self.width, self.channels):
            raise ValueError(f"expected {want.__name__} rows of shape (n, {self.width}, "
                             f"{self.channels}), got {codes.dtype} {codes.shape}")
        if self.rows + codes.shape[0] > self.height:
            raise ValueError(f"{self.rows + codes.shape[0]} rows exceed the height {self.height}")
        raw = np.ascontiguousarray(codes if self.bits == 8 else codes.astype(">u2"))
        rows = raw.view(np.uint8).reshape(codes.shape[0], self.width * self.bpp)
        filtered = png16._filter_rows(rows, self.bpp, self._prev)
        self._prev = rows[-1:].copy()
        self.rows += codes.shape[0]
        self._emit(self._z.compress(filtered.tobytes()))

    def _emit(self, data: bytes, final: bool = False) -> None:
        self._pending += data
        while len(self._pending) >= _IDAT_BYTES or (final and self._pending):
            part = bytes(self._pending[:_IDAT_BYTES])
            del self._pending[:_IDAT_BYTES]
            self._file.write(png16.chunk(b"IDAT", part))

    def close(self) -> Path:
        """Finish the file (all ``height`` rows must have been written) and rename it."""
        if self.rows != self.height:
            self.abort()
            raise ValueError(f"{self.rows} of {self.height} rows written; no file left")
        self._emit(self._z.flush(), final=True)
        self._file.write(png16.chunk(b"IEND", b""))
        self._stack.close()
        return self.path

    def abort(self) -> None:
        """Drop the temporary file (``path`` is left as it was)."""
        with contextlib.suppress(RuntimeError):
            self._stack.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __enter__(self) -> PNGStripWriter:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()
