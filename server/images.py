"""Image sources in requests: embedded ``data:`` URIs or names in the server's texture folder.

A graph's file params (kind ``file`` in the node declarations, e.g. the image node's source)
and the images a scene names (``Scene.image_sources``) are checked here before any work
starts; nothing here knows a node or param by name:

* ``data:image/png;base64,...`` (or jpeg): the decoded size is computed from the base64
  length and checked against ``max_image_bytes`` before decoding; then only the image header
  is read to check ``max_image_pixels`` (no pixel is decoded here).
* anything else is a file name relative to the texture folder (``--textures DIR``, else the
  workspace, whose ``assets/`` holds the page's uploads): no absolute paths, no ``..``, no
  backslashes, and the resolved path (symlinks followed) must stay inside the folder.
  Without either folder every file name is refused. No other file can be read.
"""

from __future__ import annotations

import base64
import binascii
import io
import os
import re
import warnings
from pathlib import Path, PurePosixPath

from PIL import Image

from texgraph.core.errors import Problem

from .errors import ApiError
from .settings import Settings

_DATA_URI = re.compile(r"^data:(?P<type>[\w.+-]+/[\w.+-]+)?(?P<params>(;[\w.+-]+=[\w.+-]+)*)"
                       r"(?P<b64>;base64)?,", re.IGNORECASE)


def _refuse(status: int, node: str | None, field: str, message: str) -> ApiError:
    error = "image too large" if status == 413 else "invalid image source"
    return ApiError(status, error, Problem(node, field, message))


def check_image_bytes(data: bytes, node: str | None, field: str, s: Settings) -> None:
    """A PNG or JPEG within max_image_pixels (only its header is read), else an ApiError:
    413 over the limit, 422 not such an image."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data), formats=["PNG", "JPEG"]) as im:
                w, h = im.size
    except Image.DecompressionBombError:
        raise _refuse(413, node, field, f"image exceeds the limit max_image_pixels = "
                                        f"{s.max_image_pixels}") from None
    except Exception:  # noqa: BLE001  (any decoder complaint means: not a usable image)
        raise _refuse(422, node, field, "not a readable PNG or JPEG image") from None
    if w * h > s.max_image_pixels:
        raise _refuse(413, node, field, f"image of {w}x{h} = {w * h} pixels exceeds the limit "
                                        f"max_image_pixels = {s.max_image_pixels}")


def check_data_uri(uri: str, node: str | None, field: str, s: Settings) -> None:
    m = _DATA_URI.match(uri)
    if m is None or not m.group("b64"):
        raise _refuse(422, node, field, "a data: URI must look like data:image/png;base64,...")
    if m.group("type") and m.group("type").lower() not in ("image/png", "image/jpeg", "image/jpg"):
        raise _refuse(422, node, field, f"unsupported image type {m.group('type')!r}: use "
                                        "image/png or image/jpeg")
    payload = uri[m.end():]
    decoded = len(payload) * 3 // 4 - payload[-2:].count("=")
    if decoded > s.max_image_bytes:
        raise _refuse(413, node, field, f"embedded image of about {decoded} bytes exceeds the "
                                        f"limit max_image_bytes = {s.max_image_bytes}")
    try:
        data = base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError):
        raise _refuse(422, node, field, "the data: URI is not valid base64") from None
    check_image_bytes(data, node, field, s)


def confined_file(name: str, noun: str, refuse, limit: tuple[str, int], s: Settings,
                  no_folder: str) -> Path:
    """The file ``name`` means inside the texture folder: no absolute paths, ``..``,
    backslashes, drive letters, NUL or lone surrogates, and the resolved path (symlinks
    followed) inside the folder; a regular file within ``limit`` = (setting, bytes).
    ``refuse(status, message)`` builds the ApiError (``noun``: "texture", "mesh")."""
    if s.texture_root is None:
        raise refuse(422, f"file name {name!r} refused: this server has no texture folder; "
                          + no_folder)
    bad = (not name or "\\" in name or "\x00" in name or name.startswith(("/", "~"))
           or re.match(r"^[A-Za-z]:", name) is not None or ".." in PurePosixPath(name).parts)
    try:
        os.fsencode(name)
    except UnicodeEncodeError:  # a lone surrogate: no file name can hold it
        raise refuse(422, f"{noun} name {name!r} refused: it is not valid Unicode (a lone "
                          "surrogate)") from None
    root = s.texture_root
    if not bad:
        path = (root / name).resolve()
        bad = not path.is_relative_to(root)
    if bad:
        raise refuse(422, f"{noun} name {name!r} refused: names are relative to the "
                          "server's texture folder and may not leave it")
    if not path.is_file():
        raise refuse(422, f"no {noun} named {name!r} in the texture folder")
    size = path.stat().st_size
    if size > limit[1]:
        raise refuse(413, f"{noun} of {size} bytes exceeds the limit {limit[0]} = {limit[1]}")
    return path


def resolve_texture(name: str, node: str | None, field: str, s: Settings) -> Path:
    """The file a texture name means inside the texture folder (or an ApiError)."""
    path = confined_file(name, "texture", lambda status, msg: _refuse(status, node, field, msg),
                         ("max_image_bytes", s.max_image_bytes), s,
                         "embed the image as a data: URI")
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(min(size, 1 << 20))
    check_image_bytes(head, node, field, s)
    return path


def check_source(value: str, node: str | None, field: str, s: Settings) -> None:
    if value.lstrip()[:5].lower() == "data:":
        check_data_uri(value.strip(), node, field, s)
    else:
        resolve_texture(value, node, field, s)


def graph_sources(graph) -> list[tuple[str, str, str]]:
    """(node id, field, value) for every set file param of a validated graph."""
    return [(nid, f"params.{p.name}", node.params[p.name])
            for nid, node in graph.nodes.items() for p in node.spec.params
            if p.kind == "file" and node.params[p.name]]


def scene_sources(scene) -> list[tuple[str, str]]:
    """(field, value) for the images a validated scene names (``scene.environment.image``)."""
    return [(f"scene.{path}", value) for path, value in scene.image_sources()]
