"""A small PNG codec for 16-bit images, which Pillow reads only at 8 bits per channel.

Pillow 13 opens a 16-bit grey PNG as mode ``I;16`` but a 16-bit RGB, RGBA or grey+alpha PNG
as 8-bit ``RGB``/``RGBA`` (it keeps the high byte). ``texgraph`` decodes every 16-bit PNG here
instead, so all four colour types keep their full precision. Supported: colour types 0, 2, 4
and 6 at bit depth 16, Adam7 interlacing, ``tRNS`` colour keys (which add an alpha channel),
CRC checks. Ancillary chunks (gAMA, iCCP, sRGB...) are ignored: the colour space is chosen by
the caller. The encoder writes any 8- or 16-bit image with a per-row filter choice (the
"minimum sum of absolute differences" heuristic from the PNG spec).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from texgraph.kernels.parallel import run
from texgraph.kernels.pngfilter import filter_rows, unfilter_rows

SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}
_CTYPE = {1: 0, 2: 4, 3: 2, 4: 6}
# Adam7 passes: (x0, y0, dx, dy)
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
          (0, 1, 1, 2))


class PNGError(ValueError):
    pass


def read_header(data: bytes) -> tuple[int, int, int, int, int]:
    """(width, height, bit depth, colour type, interlace) from the IHDR chunk."""
    if len(data) < 33 or data[:8] != SIGNATURE or data[12:16] != b"IHDR":
        raise PNGError("not a PNG file (missing signature or IHDR)")
    w, h, depth, ctype, _comp, _filt, interlace = struct.unpack(">IIBBBBB", data[16:29])
    return w, h, depth, ctype, interlace


def _chunks(data: bytes):
    pos = 8
    while True:
        if pos + 12 > len(data):
            raise PNGError("truncated PNG (no IEND chunk)")
        length, ctype = struct.unpack(">I4s", data[pos:pos + 8])
        end = pos + 12 + length
        if end > len(data):
            raise PNGError(f"truncated PNG (chunk {ctype!r} runs past the end)")
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[end - 4:end])
        if zlib.crc32(ctype + body) != crc:
            raise PNGError(f"corrupt PNG (CRC mismatch in chunk {ctype!r})")
        yield ctype, body
        if ctype == b"IEND":
            return
        pos = end


def _passes(w: int, h: int, interlace: int):
    if not interlace:
        yield 0, 0, 1, 1, w, h
        return
    for x0, y0, dx, dy in _ADAM7:
        pw = (w - x0 + dx - 1) // dx if w > x0 else 0
        ph = (h - y0 + dy - 1) // dy if h > y0 else 0
        if pw and ph:
            yield x0, y0, dx, dy, pw, ph


def decode16(data: bytes) -> np.ndarray:
    """Decode a 16-bit PNG to uint16 (H, W, C), C = 1..4 (grey, grey+alpha, RGB, RGBA)."""
    w, h, depth, ctype, interlace = read_header(data)
    if depth != 16 or ctype not in _CHANNELS:
        raise PNGError(f"decode16 handles 16-bit colour types 0/2/4/6, got {depth}-bit "
                       f"type {ctype}")
    if w == 0 or h == 0 or interlace > 1:
        raise PNGError("invalid PNG header (zero size or unknown interlace method)")
    nch = _CHANNELS[ctype]
    bpp = 2 * nch
    idat, trns = [], None
    for kind, body in _chunks(data):
        if kind == b"IDAT":
            idat.append(body)
        elif kind == b"tRNS":
            trns = body
    passes = list(_passes(w, h, interlace))
    expected = sum(ph * (1 + pw * bpp) for *_, pw, ph in passes)
    try:
        raw = zlib.decompressobj().decompress(b"".join(idat), expected)
    except zlib.error as exc:
        raise PNGError(f"corrupt PNG image data ({exc})") from None
    if len(raw) < expected:
        raise PNGError("truncated PNG image data")
    buf = np.frombuffer(raw, np.uint8)
    img = np.empty((h, w, nch), np.uint16)
    start = 0
    for x0, y0, dx, dy, pw, ph in passes:
        stride = pw * bpp
        rows = np.empty((ph, stride), np.uint8)
        bad = unfilter_rows(0, ph, buf, start, stride, bpp, rows)
        if bad >= 0:
            raise PNGError(f"corrupt PNG (invalid filter type in row {bad})")
        img[y0::dy, x0::dx] = rows.view(">u2").reshape(ph, pw, nch)
        start += ph * (1 + stride)
    if trns is not None and ctype in (0, 2) and len(trns) == 2 * nch:
        key = np.frombuffer(trns, ">u2")
        alpha = np.where(np.all(img == key, axis=2), 0, 65535).astype(np.uint16)
        img = np.concatenate([img, alpha[:, :, None]], axis=2)
    return img


def _filter_rows(rows: np.ndarray, bpp: int, prev: np.ndarray | None = None) -> np.ndarray:
    """Filter (H, stride) uint8 rows; each row takes the filter with the least sum |signed|
    (texgraph.kernels.pngfilter.filter_rows). ``prev``: the raw row above the first (a strip
    of a larger image), else zeros."""
    rows = np.ascontiguousarray(rows, np.uint8)
    out = np.empty((rows.shape[0], rows.shape[1] + 1), np.uint8)
    above = np.zeros(rows.shape[1], np.uint8) if prev is None else np.ascontiguousarray(
        prev.reshape(-1), np.uint8)
    per_chunk = max(1, 8192 // max(1, rows.shape[1]))  # rows of at least ~8 KiB per chunk
    run(filter_rows, rows.shape[0], rows, above, bpp, out, min_chunk=per_chunk)
    return out


def encode(codes: np.ndarray, extra_chunks: tuple[tuple[bytes, bytes], ...] = ()) -> bytes:
    """Encode uint8 or uint16 (H, W[, C]) codes, C = 1..4, as a non-interlaced PNG."""
    if codes.ndim == 2:
        codes = codes[:, :, None]
    h, w, nch = codes.shape
    if codes.dtype == np.uint8:
        depth, raw = 8, np.ascontiguousarray(codes)
    elif codes.dtype == np.uint16:
        depth, raw = 16, np.ascontiguousarray(codes.astype(">u2"))
    else:
        raise PNGError(f"encode needs uint8 or uint16 codes, got {codes.dtype}")
    if nch not in _CTYPE or h < 1 or w < 1:
        raise PNGError(f"cannot encode an image of shape {codes.shape}")
    bpp = nch * depth // 8
    rows = raw.view(np.uint8).reshape(h, w * bpp)
    body = zlib.compress(_filter_rows(rows, bpp).tobytes(), 6)
    return (header(w, h, depth, nch, extra_chunks) + chunk(b"IDAT", body)
            + chunk(b"IEND", b""))


def chunk(kind: bytes, payload: bytes) -> bytes:
    """One PNG chunk: length, type, payload, CRC-32 of type + payload."""
    return (struct.pack(">I", len(payload)) + kind + payload
            + struct.pack(">I", zlib.crc32(kind + payload)))


def header(w: int, h: int, depth: int, nch: int,
           extra_chunks: tuple[tuple[bytes, bytes], ...] = ()) -> bytes:
    """The signature, IHDR (non-interlaced) and ``extra_chunks`` of a W x H PNG."""
    ihdr = struct.pack(">IIBBBBB", w, h, depth, _CTYPE[nch], 0, 0, 0)
    return SIGNATURE + chunk(b"IHDR", ihdr) + b"".join(chunk(k, v) for k, v in extra_chunks)
