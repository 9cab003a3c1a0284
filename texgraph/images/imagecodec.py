"""Image codecs: sRGB transfer functions, PNG/JPEG decoding to integer codes, PNG encoding.

The public entry points are re-exported by ``texgraph.images.imageio`` (which also owns the size
limits); this module takes its limits as arguments.

Colour transfer (IEC 61966-2-1, the sRGB standard), on values in [0, 1]:

* decode  ``c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4``
* encode  ``l <= 0.0031308 ? 12.92 * l : 1.055 * l ** (1 / 2.4) - 0.055``

Values outside [0, 1] continue the same pieces (negative values stay on the linear piece);
NaN and -inf become 0, +inf becomes 1. 8-bit codes go through lookup tables:
``SRGB8_TO_LINEAR`` (256 float32 values) for decoding and the 255 linear-space rounding
thresholds for encoding, so ``linear_to_srgb8(SRGB8_TO_LINEAR[c]) == c`` for every code.
"""

from __future__ import annotations

import base64
import functools
import io
import struct
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps

from texgraph.core.fileio import write_atomic
from texgraph.images import png16


class ImageError(ValueError):
    """An image that cannot or may not be used (bad source, format, size or content)."""


def _finite(x) -> np.ndarray:
    a = np.asarray(x)
    a = a.astype(np.float32 if a.dtype == np.float32 else np.float64)
    return np.nan_to_num(a, nan=0.0, posinf=1.0, neginf=0.0)


def srgb_to_linear(c):
    """sRGB-encoded values -> linear (float64, or float32 for float32 input)."""
    x = _finite(c)
    hi = ((np.maximum(x, 0.04045) + 0.055) / 1.055) ** 2.4
    return np.where(x <= 0.04045, x / 12.92, hi).astype(x.dtype)


def linear_to_srgb(lin):
    """Linear values -> sRGB-encoded values (float64, or float32 for float32 input)."""
    x = _finite(lin)
    hi = 1.055 * np.maximum(x, 0.0031308) ** (1.0 / 2.4) - 0.055
    return np.where(x <= 0.0031308, 12.92 * x, hi).astype(x.dtype)


@functools.cache
def _lut(bits: int, srgb: bool) -> np.ndarray:
    codes = np.arange(1 << bits) / float((1 << bits) - 1)
    lut = srgb_to_linear(codes) if srgb else codes
    lut = lut.astype(np.float32)
    lut.setflags(write=False)
    return lut


SRGB8_TO_LINEAR = _lut(8, True)
# Linear value of each half-code boundary (float64): code k+1 starts at SRGB8_THRESHOLDS[k].
SRGB8_THRESHOLDS = srgb_to_linear((np.arange(255) + 0.5) / 255.0)
SRGB8_THRESHOLDS.setflags(write=False)


def linear_to_srgb8(lin) -> np.ndarray:
    """Linear values -> 8-bit sRGB codes, rounded to nearest (exact, by threshold lookup)."""
    x = _finite(lin).astype(np.float64)
    return np.searchsorted(SRGB8_THRESHOLDS, x, side="right").astype(np.uint8)


def codes_to_linear_rgba(codes: np.ndarray, srgb: bool) -> np.ndarray:
    """uint8/uint16 (H, W, C) codes, C = 1..4 -> linear float32 (H, W, 4) straight alpha.

    Grey expands to equal R, G, B; a missing alpha is 1. sRGB decoding (when ``srgb``) is
    applied to the colour channels only, never to alpha.
    """
    bits = 16 if codes.dtype == np.uint16 else 8
    colour, plain = _lut(bits, srgb), _lut(bits, False)
    h, w, nch = codes.shape
    out = np.empty((h, w, 4), np.float32)
    if nch <= 2:
        out[:, :, :3] = colour[codes[:, :, 0]][:, :, None]
    else:
        out[:, :, :3] = colour[codes[:, :, :3]]
    out[:, :, 3] = plain[codes[:, :, nch - 1]] if nch in (2, 4) else 1.0
    return out


def sniff_format(data: bytes) -> str:
    if data[:8] == png16.SIGNATURE:
        return "png"
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    raise ImageError("unsupported image format: only PNG and JPEG are accepted")


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from the first SOF marker, or None when the frame has no height."""
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            raise ImageError("corrupt JPEG (bad marker)")
        marker = data[pos + 1]
        if marker == 0xFF:
            pos += 1
        elif marker == 0x01 or 0xD0 <= marker <= 0xD7:
            pos += 2
        elif marker in (0xD9, 0xDA):
            break
        elif 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if pos + 9 > len(data):
                break
            h, w = struct.unpack(">HH", data[pos + 5:pos + 9])
            return (w, h) if h else None
        else:
            pos += 2 + struct.unpack(">H", data[pos + 2:pos + 4])[0]
    raise ImageError("corrupt JPEG (no frame header)")


def _check_pixels(w: int, h: int, max_pixels: int) -> None:
    if w * h > max_pixels:
        raise ImageError(f"image of {w}x{h} = {w * h} pixels exceeds the limit of {max_pixels} "
                         "pixels (decompression-bomb guard)")


def decode_codes(data: bytes, max_bytes: int, max_pixels: int) -> tuple[np.ndarray, dict]:
    """Decode PNG/JPEG bytes to integer codes (H, W, C) uint8 or uint16, plus an info dict
    (format, width, height, channels, bits). Sizes are checked from the header before any
    pixel is decoded."""
    if len(data) > max_bytes:
        raise ImageError(f"image data of {len(data)} bytes exceeds the limit of {max_bytes}")
    fmt = sniff_format(data)
    if fmt == "png":
        try:
            w, h, depth, ctype, _ = png16.read_header(data)
        except png16.PNGError as exc:
            raise ImageError(str(exc)) from None
        _check_pixels(w, h, max_pixels)
        if depth == 16:
            try:
                codes = png16.decode16(data)
            except png16.PNGError as exc:
                raise ImageError(str(exc)) from None
            return codes, _info(fmt, codes, 16)
        bits = depth
    else:
        size = _jpeg_size(data)
        if size is not None:
            _check_pixels(*size, max_pixels)
        bits = 8
    codes = _decode_pillow(data, fmt, max_pixels)
    return codes, _info(fmt, codes, bits)


def _info(fmt: str, codes: np.ndarray, bits: int) -> dict:
    h, w, c = codes.shape
    return {"format": fmt, "width": w, "height": h, "channels": c, "bits": bits}


def _decode_pillow(data: bytes, fmt: str, max_pixels: int) -> np.ndarray:
    if Image.MAX_IMAGE_PIXELS is None or Image.MAX_IMAGE_PIXELS < max_pixels:
        Image.MAX_IMAGE_PIXELS = max_pixels  # only ever raised; our own check comes first
    try:
        im = Image.open(io.BytesIO(data), formats=[fmt.upper()])
        _check_pixels(*im.size, max_pixels)
        im.load()
        if fmt == "jpeg":
            im = ImageOps.exif_transpose(im)
        transparent = "transparency" in im.info
        mode = im.mode
        if mode == "1":
            im = im.convert("L")
        elif mode in ("P", "PA"):
            im = im.convert("RGBA" if transparent or mode == "PA" else "RGB")
        elif mode == "L" and transparent:
            im = im.convert("LA")
        elif mode == "RGB" and transparent:
            im = im.convert("RGBA")
        elif mode in ("CMYK", "YCbCr"):
            im = im.convert("RGB")
        if im.mode not in ("L", "LA", "RGB", "RGBA"):
            raise ImageError(f"unsupported {fmt.upper()} pixel mode {mode!r}")
        codes = np.asarray(im, dtype=np.uint8)
    except Image.DecompressionBombError as exc:
        raise ImageError(f"image rejected by the decompression-bomb guard: {exc}") from None
    except (OSError, SyntaxError, ValueError, EOFError, struct.error) as exc:
        if isinstance(exc, ImageError):
            raise
        raise ImageError(f"cannot decode {fmt.upper()} image: {exc}") from None
    return codes[:, :, None] if codes.ndim == 2 else codes


def encode_png(array: np.ndarray, bits: int = 8, srgb: bool = True) -> bytes:
    """PNG bytes for (H, W) or (H, W, C) pixels, C = 1..4 (grey, grey+alpha, RGB, RGBA).

    Float arrays are linear values: NaN -> 0, clamped to [0, 1]; with ``srgb`` the colour
    channels (not alpha) are sRGB-encoded and an ``sRGB`` chunk is written (no colour chunk
    otherwise: data maps carry none by custom). uint8 (bits=8) and uint16 (bits=16) arrays
    are written verbatim as codes.
    """
    return png16.encode(png_codes(array, bits, srgb), ((b"sRGB", b"\x00"),) if srgb else ())


def png_codes(array: np.ndarray, bits: int = 8, srgb: bool = True) -> np.ndarray:
    """The (H, W, C) uint8 / uint16 codes ``encode_png`` writes for ``array`` (its
    conventions); elementwise, so the rows of a strip get the codes they get in the whole."""
    a = np.asarray(array)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4) or 0 in a.shape:
        raise ImageError(f"cannot write an image of shape {np.shape(array)}")
    if bits not in (8, 16):
        raise ImageError(f"PNG bits must be 8 or 16, got {bits}")
    top = (1 << bits) - 1
    if a.dtype.kind in "ui":
        if a.dtype != (np.uint8 if bits == 8 else np.uint16):
            raise ImageError(f"integer pixels must be uint{bits} for a {bits}-bit PNG")
        codes = a
    else:
        x = np.clip(_finite(a).astype(np.float64), 0.0, 1.0)
        ncol = 3 if a.shape[2] >= 3 else 1
        if srgb:
            col = (linear_to_srgb8(x[:, :, :ncol]) if bits == 8
                   else np.rint(linear_to_srgb(x[:, :, :ncol]) * top))
            x = np.concatenate([col / top, x[:, :, ncol:]], axis=2)
        codes = np.rint(x * top).astype(np.uint8 if bits == 8 else np.uint16)
    return codes


def save_png(path, array: np.ndarray, bits: int = 8, srgb: bool = True) -> Path:
    """Write ``encode_png(array, bits, srgb)`` to ``path`` atomically (``write_atomic``).
    Use 8-bit sRGB for colour and 16-bit linear (``srgb=False``) for data."""
    return write_atomic(path, encode_png(array, bits, srgb))


def save_animation(path, frames, fps: float = 24.0) -> Path:
    """Write uint8 (H, W, 3|4) frames (display-ready sRGB codes) as an animated image, looping
    forever; the format follows the suffix: .gif, .png / .apng (APNG) or .webp. Atomic."""
    path = Path(path)
    fmt = {".gif": "GIF", ".png": "PNG", ".apng": "PNG", ".webp": "WEBP"}.get(
        path.suffix.lower())
    if fmt is None:
        raise ImageError(f"animation format must be .gif, .png, .apng or .webp, got {path.name}")
    ims = [Image.fromarray(np.ascontiguousarray(np.asarray(f, np.uint8))) for f in frames]
    if not ims:
        raise ImageError("an animation needs at least one frame")
    if fmt == "GIF":
        ims = [im.convert("RGB") for im in ims]
    buf = io.BytesIO()
    ims[0].save(buf, fmt, save_all=True, append_images=ims[1:], loop=0,
                duration=max(1, round(1000.0 / max(fps, 1e-3))))
    return write_atomic(path, buf.getvalue())


def encode_data_uri(image, bits: int = 8, srgb: bool = True) -> str:
    """A ``data:image/png;base64,...`` URI for a pixel array (encoded with ``encode_png``)
    or ``data:image/<png|jpeg>;base64,...`` for already-encoded PNG/JPEG bytes."""
    if isinstance(image, (bytes, bytearray, memoryview)):
        data = bytes(image)
        fmt = sniff_format(data)
    else:
        data, fmt = encode_png(image, bits, srgb), "png"
    return f"data:image/{fmt};base64,{base64.b64encode(data).decode('ascii')}"
