"""Image textures: where images come from, how they are decoded, and the shared cache.

Sources
-------
An image ``source`` string is either an embedded ``data:image/png;base64,...`` (or
``image/jpeg``) URI, or a path RELATIVE to the current image root. The root is the context
variable ``image_root`` (set with ``using_image_root(path)``): the engine sets it to the
graph file's folder, the server to its ``--textures`` folder. With no root, file paths are
refused. Absolute paths, ``~``, drive letters / URL schemes, backslashes, NUL bytes, ``..``
components and symlinks that resolve outside the root are rejected with an ``ImageError``
naming the source.

Limits
------
``MAX_BYTES`` (encoded size) and ``MAX_PIXELS`` (width x height, checked from the file header
before decoding: the decompression-bomb guard) are module defaults read at call time; every
function takes ``max_bytes`` / ``max_pixels`` to tighten them per call. Pillow's own guard
(``Image.MAX_IMAGE_PIXELS``) is set to the same limit as a backstop.

Cache
-----
``load_image`` keeps decoded images (linear float32 RGBA plus the MIP pyramid) in an LRU
bounded by ``CACHE_BYTES``, keyed by (content hash, colour space): re-evaluating a graph after
an edit elsewhere neither re-decodes nor rebuilds mipmaps. File sources are re-hashed only
when their ``file_identity`` (path, device, inode, size, mtime) changes; the image node's
cache token is the same identity.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import os
import re
import stat
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import NamedTuple

import numpy as np
from PIL import Image

from texgraph.core import diagnostics
from texgraph.core.fileio import image_root, using_image_root  # noqa: F401  (re-exported)
from texgraph.images.imagecodec import (  # noqa: F401  (re-exported API)
    SRGB8_TO_LINEAR,
    ImageError,
    codes_to_linear_rgba,
    decode_codes,
    encode_data_uri,
    encode_png,
    linear_to_srgb,
    linear_to_srgb8,
    save_animation,
    save_png,
    srgb_to_linear,
    write_atomic,
)
from texgraph.kernels.mipmap import MipPyramid, build_pyramid
from texgraph.kernels.sample import sample  # noqa: F401  (re-exported API)

MAX_BYTES = 64 << 20
MAX_PIXELS = 4096 * 4096
CACHE_BYTES = 1 << 30
COLORSPACES = ("srgb", "linear")

Image.MAX_IMAGE_PIXELS = MAX_PIXELS


_DATA_URI = re.compile(r"data:image/(png|jpeg|jpg)((?:;[A-Za-z0-9=._+-]+)*);base64,", re.I)
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def _limits(max_bytes, max_pixels) -> tuple[int, int]:
    return (MAX_BYTES if max_bytes is None else int(max_bytes),
            MAX_PIXELS if max_pixels is None else int(max_pixels))


def describe_source(source: str) -> str:
    """A short, printable name for a source (data URIs are not quoted in full)."""
    if source.startswith("data:"):
        return f"{source[:30]}... ({len(source)} chars)"
    return repr(source if len(source) <= 200 else source[:200] + "...")


def _data_uri_bytes(source: str, max_bytes: int) -> bytes:
    m = _DATA_URI.match(source)
    if not m:
        raise ImageError(f"image source {describe_source(source)}: a data URI must look like "
                         "'data:image/png;base64,...' or 'data:image/jpeg;base64,...'")
    body = source[m.end():]
    if len(body) * 3 // 4 > max_bytes + 3:
        raise ImageError(f"image source {describe_source(source)}: embedded image exceeds the "
                         f"limit of {max_bytes} bytes")
    try:
        return base64.b64decode("".join(body.split()), validate=True)
    except (binascii.Error, ValueError):
        raise ImageError(f"image source {describe_source(source)}: invalid base64 data") from None


def resolve_path(source: str) -> Path:
    """The real path of a relative file source inside the current image root (see module doc)."""
    name = describe_source(source)
    if "\x00" in source:
        raise ImageError(f"image source {name}: NUL bytes are not allowed in paths")
    root = image_root.get()
    if root is None:
        raise ImageError(f"image source {name}: file paths are not allowed here, embed the "
                         "image as a data: URI")
    if source.startswith(("/", "~")) or "\\" in source:
        raise ImageError(f"image source {name}: absolute paths, '~' and backslashes are not "
                         "allowed; use a path relative to the image folder with '/'")
    if _SCHEME.match(source):
        raise ImageError(f"image source {name}: drive letters and URLs are not allowed; use a "
                         "data: URI or a relative path")
    if ".." in PurePosixPath(source).parts:
        raise ImageError(f"image source {name}: '..' may not leave the image folder")
    try:
        base = Path(root).resolve(strict=True)
        target = (base / source).resolve(strict=True)
    except (FileNotFoundError, NotADirectoryError):
        raise ImageError(f"image source {name}: file not found in the image folder") from None
    except (OSError, RuntimeError) as exc:
        raise ImageError(f"image source {name}: cannot resolve ({exc})") from None
    if not target.is_relative_to(base):
        raise ImageError(f"image source {name}: resolves outside the image folder "
                         "(symlinks may not leave it)")
    if not target.is_file():
        raise ImageError(f"image source {name}: not a regular file")
    return target


class FileIdentity(NamedTuple):
    path: str
    dev: int
    ino: int
    size: int
    mtime_ns: int


def file_identity(path: Path) -> FileIdentity:
    """What identifies a file's contents without reading them: it changes when the file is
    rewritten (size, mtime) or replaced by a rename (device, inode). Raises OSError."""
    st = path.stat()
    return FileIdentity(str(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _read_file(path: Path, source: str, max_bytes: int) -> bytes:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise ImageError(f"image source {describe_source(source)}: not a regular file")
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ImageError(f"image source {describe_source(source)}: file exceeds the limit of "
                         f"{max_bytes} bytes")
    return data


def resolve_source(source: str, *, max_bytes: int | None = None) -> tuple[bytes, str]:
    """The encoded bytes of ``source`` and its kind, ``"data"`` (data URI) or ``"file"``."""
    if not isinstance(source, str) or not source:
        raise ImageError("image source is empty: give a data: URI or a path relative to the "
                         "image folder")
    mb, _ = _limits(max_bytes, None)
    if source[:5].lower() == "data:":
        return _data_uri_bytes(source, mb), "data"
    return _read_file(resolve_path(source), source, mb), "file"


def decode_image(data: bytes, *, max_bytes: int | None = None,
                 max_pixels: int | None = None) -> tuple[np.ndarray, dict]:
    """PNG/JPEG bytes -> (float32 (H, W, C) codes scaled to [0, 1], info).

    C is 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA); palette PNGs become RGB(A). Values
    are the stored codes divided by 255 or 65535 (16-bit PNGs keep all 16 bits); no colour
    transfer is applied. ``info`` has format, width, height, channels and bits."""
    codes, info = decode_codes(data, *_limits(max_bytes, max_pixels))
    scale = np.float32(1.0 / (65535.0 if codes.dtype == np.uint16 else 255.0))
    return codes.astype(np.float32) * scale, info


@dataclass(frozen=True, eq=False)
class LoadedImage:
    """A decoded image texture: linear float32 RGBA (straight alpha) and its MIP pyramid."""

    mips: MipPyramid
    channels: int  # channels stored in the file: 1 grey, 2 grey+alpha, 3 RGB, 4 RGBA
    bits: int  # bits per channel in the file
    format: str  # "png" | "jpeg"
    colorspace: str  # "srgb" | "linear": how the colour channels were decoded
    content_hash: str

    @property
    def pixels(self) -> np.ndarray:
        """Level 0, (H, W, 4) float32 linear RGBA, row 0 = top of the image."""
        return self.mips.level(0)

    @property
    def width(self) -> int:
        return self.mips.width

    @property
    def height(self) -> int:
        return self.mips.height

    @property
    def nbytes(self) -> int:
        return self.mips.nbytes


class _Cache:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.images: OrderedDict[tuple[str, str], LoadedImage] = OrderedDict()
        self.file_hashes: OrderedDict[tuple, str] = OrderedDict()
        self.uri_hashes: OrderedDict[str, str] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(self, key):
        with self.lock:
            img = self.images.get(key)
            if img is not None:
                self.images.move_to_end(key)
                self.hits += 1
            else:
                self.misses += 1
            return img

    def put(self, key, img: LoadedImage) -> LoadedImage:
        with self.lock:
            if key in self.images:  # another thread decoded it meanwhile: keep one copy
                return self.images[key]
            self.images[key] = img
            total = sum(i.nbytes for i in self.images.values())
            while total > CACHE_BYTES and len(self.images) > 1:
                _, old = self.images.popitem(last=False)
                total -= old.nbytes
            return img

    def memo(self, table: OrderedDict, key, value=None, limit: int = 256):
        with self.lock:
            if value is None:
                return table.get(key)
            table[key] = value
            while len(table) > limit:
                table.popitem(last=False)
            return value


_cache = _Cache()


def cache_info() -> dict:
    with _cache.lock:
        return {"images": len(_cache.images), "hits": _cache.hits, "misses": _cache.misses,
                "bytes": sum(i.nbytes for i in _cache.images.values()),
                "limit_bytes": CACHE_BYTES}


def clear_cache() -> None:
    with _cache.lock:
        _cache.images.clear()
        _cache.file_hashes.clear()
        _cache.uri_hashes.clear()
        _cache.hits = _cache.misses = 0


def _digest(data: bytes) -> str:
    return hashlib.blake2b(data, digest_size=16).hexdigest()


def load_image(source: str, colorspace: str = "srgb", *, max_bytes: int | None = None,
               max_pixels: int | None = None) -> LoadedImage:
    """Decode ``source`` (see module doc) into linear RGBA with its MIP pyramid, cached.

    ``colorspace="srgb"`` decodes the colour channels with the sRGB transfer function (for
    colour maps); ``"linear"`` keeps the stored values (for data: normals, roughness, masks,
    heights). Alpha is always linear. A JPEG loaded as linear data raises a diagnostics
    warning: lossy compression corrupts data maps.
    """
    if colorspace not in COLORSPACES:
        raise ImageError(f"colorspace must be one of {COLORSPACES}, got {colorspace!r}")
    if not isinstance(source, str) or not source:
        raise ImageError("image source is empty: give a data: URI or a path relative to the "
                         "image folder")
    mb, mp = _limits(max_bytes, max_pixels)
    data = None
    if source[:5].lower() == "data:":
        digest = _cache.memo(_cache.uri_hashes, source)
        if digest is None:
            data = _data_uri_bytes(source, mb)
            digest = _cache.memo(_cache.uri_hashes, source, _digest(data), limit=32)
    else:
        path = resolve_path(source)
        fkey = file_identity(path)
        if fkey.size > mb:
            raise ImageError(f"image source {describe_source(source)}: file exceeds the limit "
                             f"of {mb} bytes")
        digest = _cache.memo(_cache.file_hashes, fkey)
        if digest is None:
            data = _read_file(path, source, mb)
            digest = _cache.memo(_cache.file_hashes, fkey, _digest(data))
    img = _cache.get((digest, colorspace))
    if img is None:
        if data is None:
            data = resolve_source(source, max_bytes=mb)[0]
        codes, info = decode_codes(data, mb, mp)
        pyramid = build_pyramid(codes_to_linear_rgba(codes, colorspace == "srgb"))
        img = _cache.put((digest, colorspace), LoadedImage(
            pyramid, info["channels"], info["bits"], info["format"], colorspace, digest))
    elif img.width * img.height > mp:
        raise ImageError(f"image source {describe_source(source)}: {img.width}x{img.height} "
                         f"exceeds the limit of {mp} pixels")
    if img.format == "jpeg" and colorspace == "linear":
        diagnostics.warn(f"image {describe_source(source)} is a JPEG used as linear data: "
                         "lossy compression corrupts data maps (normals, roughness, masks); "
                         "use PNG")
    return img
