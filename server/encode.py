"""Response encodings: channels as PNG (the CLI's encoding), float32 .npy, render PNGs, and
the one JSON encoder of every answer (bodies and errors)."""

from __future__ import annotations

import base64
import io
import json
from typing import Any

import numpy as np
from PIL import Image, PngImagePlugin

from texgraph.images.imageio import encode_png
from texgraph.images.maps import encode_channel, encode_output


def dumps(obj: Any) -> bytes:
    """Compact JSON, non-ASCII characters escaped (an answer may quote the client's own
    strings, which may hold lone surrogates that UTF-8 cannot encode), NaN refused."""
    return json.dumps(obj, ensure_ascii=True, allow_nan=False,
                      separators=(",", ":")).encode("ascii")


def channel_png(name: str, arr: np.ndarray, socket: str | None = None) -> tuple[bytes, dict]:
    """PNG bytes and the manifest entry (encoding, bits, offset/scale) of one channel,
    exactly as ``texgraph bake`` writes it; with ``socket``, of a node output of that type
    (texgraph.images.maps.encode_output)."""
    pixels, bits, srgb, entry = (encode_channel(name, arr) if socket is None
                                 else encode_output(socket, arr))
    return encode_png(pixels, bits=bits, srgb=srgb), entry


def channel_json(name: str, arr: np.ndarray, socket: str | None = None) -> dict:
    data, entry = channel_png(name, arr, socket)
    return {"png": base64.b64encode(data).decode("ascii"), **entry}


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr, np.float32), allow_pickle=False)
    return buf.getvalue()


def rgba8_png(image: np.ndarray) -> bytes:
    """PNG of an (H, W, 4) uint8 sRGB render (codes verbatim, sRGB chunk). Pillow with fast
    zlib settings: an interactive preview is encoded on every edit, and the pure-Python
    encoder's size-optimised filter choice costs more than the render itself."""
    info = PngImagePlugin.PngInfo()
    info.add(b"sRGB", b"\x00")  # rendering intent 0 (perceptual)
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, np.uint8), "RGBA").save(
        buf, "PNG", compress_level=1, pnginfo=info)
    return buf.getvalue()


def entry_headers(entry: dict) -> dict[str, str]:
    """The manifest entry as X-Texgraph-* headers (for single-channel PNG answers)."""
    return {f"X-Texgraph-{k.capitalize()}": str(v) for k, v in entry.items()}
