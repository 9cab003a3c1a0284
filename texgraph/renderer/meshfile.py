"""Reading mesh sources for mesh.py: resolving a path (confined like image sources) or a
data: URI to bytes, and parsing OBJ, PLY and glTF 2.0 with trimesh into parts (positions,
faces, uv, normals, tangents) with the declared-count checks done before allocation.
Conventions and checks: mesh.py's module doc."""

from __future__ import annotations

import base64
import binascii
import hashlib
import io
import json
import os
import posixpath
import re
import stat
import struct
import urllib.parse
from pathlib import Path

import numpy as np

from texgraph.images.imageio import ImageError, describe_source, file_identity, resolve_path
from texgraph.renderer.meshdata import MeshError

MAX_BYTES = 256 << 20          # encoded size of the file plus its external buffers
MAX_TRIANGLES = 2_000_000
FORMATS = ("obj", "glb", "gltf", "ply")
_MIME = {"model/obj": "obj", "model/ply": "ply", "model/x-ply": "ply", "application/ply": "ply",
         "model/gltf-binary": "glb", "model/gltf+json": "gltf"}
_DATA_URI = re.compile(r"data:([A-Za-z0-9.+-]+/[A-Za-z0-9.+-]+)?((?:;[^;,]*)*),", re.S | re.I)
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_OBJ_FACE_VT = re.compile(rb"^f[ \t]+[^/\s]+/[^/\s]", re.M)
_OBJ_FACE_VN = re.compile(rb"^f[ \t]+[^/\s]+/[^/\s]*/[^/\s]", re.M)
_INT_SCALE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}  # normalized accessors



def _path(source: str, label: str) -> Path:
    try:
        return resolve_path(source)
    except ImageError as exc:  # the image rules, reworded for a mesh
        why = str(exc).removeprefix(f"image source {describe_source(source)}: ")
        why = why.replace("image folder", "asset folder").replace("the image", "the mesh")
        raise MeshError(f"mesh {label}: {why}") from None


def _identity(path: Path, label: str):
    try:
        return file_identity(path)
    except OSError as exc:
        raise MeshError(f"mesh {label}: cannot read the file ({exc.strerror})") from None


def _read(path: Path, label: str, limit: int) -> bytes:
    try:
        with os.fdopen(os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)), "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise MeshError(f"mesh {label}: not a regular file")
            data = f.read(limit + 1)
    except OSError as exc:
        raise MeshError(f"mesh {label}: cannot read the file ({exc.strerror})") from None
    if len(data) > limit:
        raise MeshError(f"mesh {label}: exceeds the limit of {limit} bytes")
    return data


def _uri_bytes(uri: str, label: str, limit: int) -> tuple[str, bytes]:
    """(MIME type, bytes) of a data: URI (base64 or percent-encoded)."""
    m = _DATA_URI.match(uri)
    if not m:
        raise MeshError(f"mesh {label}: a data URI must look like 'data:model/obj;base64,...'")
    body, b64 = uri[m.end():], ";base64" in (m.group(2) or "").lower()
    if len(body) * (3 / 4 if b64 else 1 / 3) > limit + 3:
        raise MeshError(f"mesh {label}: embedded data exceeds the limit of {limit} bytes")
    try:
        data = (base64.b64decode("".join(body.split()), validate=True) if b64
                else urllib.parse.unquote_to_bytes(body))
    except (binascii.Error, ValueError):
        raise MeshError(f"mesh {label}: invalid base64 data") from None
    if len(data) > limit:
        raise MeshError(f"mesh {label}: embedded data exceeds the limit of {limit} bytes")
    return (m.group(1) or "").lower(), data


def _data_format(mime: str, data: bytes, label: str) -> str:
    if mime in _MIME:
        return _MIME[mime]
    if mime not in ("", "application/octet-stream", "text/plain"):
        raise MeshError(f"mesh {label}: data URI type {mime!r} is not a mesh")
    if data[:4] == b"glTF":
        return "glb"
    if data[:4] in (b"ply\n", b"ply\r"):
        return "ply"
    return "gltf" if data.lstrip()[:1] == b"{" else "obj"


def _gltf_header(fmt: str, data: bytes, label: str) -> tuple[dict, memoryview | None]:
    """(JSON header, GLB binary chunk or None) of a .glb / .gltf."""
    bin_chunk = None
    try:
        if fmt == "glb":
            version, length = struct.unpack_from("<II", data, 4)
            if data[:4] != b"glTF" or version != 2 or length > len(data):
                raise ValueError(f"magic {data[:4]!r}, version {version}, {length} bytes")
            off, text = 12, b""
            while off + 8 <= length:
                size, kind = struct.unpack_from("<II", data, off)
                if off + 8 + size > length:
                    raise ValueError("truncated chunk")
                if kind == 0x4E4F534A and not text:
                    text = bytes(data[off + 8:off + 8 + size])
                elif kind == 0x004E4942 and bin_chunk is None:
                    bin_chunk = memoryview(data)[off + 8:off + 8 + size]
                off += 8 + size
            data = text
        header = json.loads(data.decode("utf-8"))
        if not isinstance(header, dict):
            raise ValueError("the JSON is not an object")
    except (ValueError, UnicodeDecodeError, struct.error) as exc:
        raise MeshError(f"mesh {label}: not a valid {fmt.upper()} file ({exc})") from None
    return header, bin_chunk


def _resolve(source: str, label: str, limit: int):
    """(format, bytes, glTF header or None, {buffer index: bytes}, [(path, identity)], content
    digest: sha256 of the file and of the external buffers it names)."""
    files = []
    if source[:5].lower() == "data:":
        mime, data = _uri_bytes(source, label, limit)
        fmt = _data_format(mime, data, label)
    else:
        path = _path(source, label)
        fmt = Path(source).suffix.lower().lstrip(".")
        if fmt not in FORMATS:
            raise MeshError(f"mesh {label}: unsupported format {Path(source).suffix!r} (use "
                            ".obj, .glb, .gltf or .ply)")
        files.append((path, _identity(path, label)))
        data = _read(path, label, limit)
    if not data:
        raise MeshError(f"mesh {label}: is empty (0 bytes)")
    header, buffers, digest = None, {}, hashlib.sha256(data)
    if fmt in ("glb", "gltf"):
        header, bin_chunk = _gltf_header(fmt, data, label)
        total = len(data)
        for i, buf in enumerate(header.get("buffers") or []):
            uri = buf.get("uri") if isinstance(buf, dict) else None
            if uri is None and (i or bin_chunk is None):
                raise MeshError(f"mesh {label}: glTF buffer {i} has no data")
            if uri is None:
                buffers[i] = bin_chunk
            elif not isinstance(uri, str):
                raise MeshError(f"mesh {label}: glTF buffer {i} has a bad uri")
            elif uri[:5].lower() == "data:":
                buffers[i] = _uri_bytes(uri, label, limit - total)[1]
            elif not files or _SCHEME.match(uri):
                raise MeshError(f"mesh {label}: glTF buffer {i} ({uri[:60]!r}) must be "
                                "embedded or a file relative to the glTF")
            else:
                rel = posixpath.normpath(posixpath.join(posixpath.dirname(source),
                                                        urllib.parse.unquote(uri)))
                path = _path(rel, f"{label} (buffer {rel!r})")
                files.append((path, _identity(path, label)))
                buffers[i] = _read(path, f"{label} (buffer {rel!r})", limit - total)
                digest.update(b"\0buffer %d: %d bytes\0" % (i, len(buffers[i])) + buffers[i])
            total += len(buffers[i])
    return fmt, data, header, buffers, files, digest.hexdigest()


# -- formats (trimesh) -----------------------------------------------------------------------

def _parts_from(geometry: dict) -> list:
    """[[positions, faces, uv, normals, tangents]] of trimesh's load kwargs, in order."""
    from trimesh.geometry import triangulate_quads
    parts = []
    for kw in geometry.values():
        if "faces" not in kw or kw.get("vertices") is None:
            continue
        if np.ndim(kw["faces"]) != 2 or np.shape(kw["faces"])[1] != 3:  # quads, polygons: fans
            kw["faces"] = triangulate_quads(kw["faces"])
        extra = kw.get("vertex_attributes") or {}
        parts.append([kw["vertices"], kw["faces"],
                      extra.get("_tg_uv", getattr(kw.get("visual"), "uv", None)),
                      kw.get("vertex_normals"), extra.get("_tg_tangent")])
    return parts


class _Text:
    """A read-only text file over a str, without a copy."""

    def __init__(self, text: str) -> None:
        self._text = text

    def read(self) -> str:
        text, self._text = self._text, ""
        return text


def _parse_obj(data: bytes, label: str, max_tri: int) -> list:
    from trimesh.exchange.obj import load_obj
    if b"\0" in data:
        raise MeshError(f"mesh {label}: not a text OBJ file (binary data)")
    lines = data.count(b"\nf ") + data.count(b"\nf\t") + (data[:2] in (b"f ", b"f\t"))
    if lines > max_tri:
        raise MeshError(f"mesh {label}: {lines} faces exceed the limit of {max_tri} triangles")
    try:
        text = data.decode("utf-8", "replace")
        # load_obj only read()s its file: a StringIO of 100 MB costs seconds to read back
        parts = _parts_from(load_obj(_Text(text), skip_materials=True).get("geometry", {}))
    except IndexError:
        raise MeshError(f"mesh {label}: a face's vertex index is out of range") from None
    for regex, at, what in ((_OBJ_FACE_VT, 2, "texture (vt)"), (_OBJ_FACE_VN, 3, "normal (vn)")):
        if parts and all(p[at] is None for p in parts) and regex.search(data):
            raise MeshError(f"mesh {label}: faces reference {what} indices that are out of "
                            "range or inconsistent")
    return parts


def _parse_ply(data: bytes, label: str, max_tri: int) -> list:
    from trimesh.exchange.ply import load_ply
    end = data.find(b"end_header", 0, 1 << 16)
    if data[:3] != b"ply" or end < 0:
        raise MeshError(f"mesh {label}: not a PLY file (no 'ply' ... 'end_header' header)")
    for kind, n in re.findall(rb"^element[ \t]+(\S+)[ \t]+(\d+)", data[:end], re.M):
        n, kind = int(n), kind.decode("ascii", "replace")
        if n > len(data) or n > {b"face": 1, b"vertex": 3}.get(kind.encode(), n) * max_tri:
            raise MeshError(f"mesh {label}: the header declares {n} {kind} elements, beyond "
                            f"the limit of {max_tri} triangles or the file's {len(data)} bytes")
    kw = load_ply(io.BytesIO(data), skip_materials=True, fix_texture=False)
    if "faces" in kw and re.search(rb"^property[ \t]+list[ \t]+\S+[ \t]+\S+[ \t]+texcoord\b",
                                   data[:end], re.M):  # per-corner uv: let trimesh split seams
        split = load_ply(io.BytesIO(data), skip_materials=True)
        if kw.get("vertex_normals") is not None:  # which it does without moving the normals
            remap = np.zeros(len(split["vertices"]), np.int64)
            remap[np.asarray(split["faces"]).ravel()] = np.asarray(kw["faces"]).ravel()
            split["vertex_normals"] = np.asarray(kw["vertex_normals"])[remap]
        kw = split
    return _parts_from({"ply": kw})


def _parse_gltf(header: dict, buffers: dict, label: str, uv_set: int, name, max_tri: int,
                limit: int, warnings: list) -> list:
    """The primitives of one glTF mesh. The header is rewritten before trimesh reads it: other
    meshes emptied, only the attributes used kept (TEXCOORD_n / TANGENT renamed to custom
    '_tg_*' attributes, which trimesh keeps without a material), no materials or images."""
    from trimesh.exchange.gltf import load_gltf
    meshes, acc = header.get("meshes") or [], header.get("accessors") or []
    names = [m.get("name") for m in meshes]
    if not meshes or (name is not None and name not in names):
        raise MeshError(f"mesh {label}: " + (f"no glTF mesh named {name!r} (has {names})"
                                             if meshes else "the glTF has no meshes"))
    index = 0 if name is None else names.index(name)
    prims, tris, skipped = [], 0, 0
    for src in meshes[index].get("primitives") or []:
        mode, attr = src.get("mode", 4), src.get("attributes") or {}
        if mode not in (4, 5):  # trimesh reads triangles and triangle strips
            skipped += 1
            continue
        packed = set(src.get("extensions") or ()) & {"KHR_draco_mesh_compression",
                                                       "EXT_meshopt_compression"}
        if packed or "POSITION" not in attr:
            raise MeshError(f"mesh {label}: a primitive has no POSITION or is compressed "
                            f"({sorted(packed)}, not supported)")
        keep = {"POSITION": attr["POSITION"], "NORMAL": attr.get("NORMAL"),
                "_tg_uv": attr.get(f"TEXCOORD_{uv_set}"), "_tg_tangent": attr.get("TANGENT")}
        p = {"mode": mode, "attributes": {k: v for k, v in keep.items() if v is not None}}
        p.update({"indices": src["indices"]} if "indices" in src else {})
        counted = p.get("indices", attr["POSITION"])
        if any("sparse" in acc[i] for i in (*p["attributes"].values(), counted)):
            raise MeshError(f"mesh {label}: sparse accessors are not supported")
        tris += acc[counted]["count"] // 3 if mode == 4 else max(acc[counted]["count"] - 2, 0)
        prims.append(p)
    if skipped:
        warnings.append(f"skipped {skipped} primitive(s) that are not triangles")
    most = max((a.get("count", 0) for a in acc), default=0)
    bufferless = sum(a.get("count", 0) * 64 for a in acc if "bufferView" not in a)
    if tris > max_tri or most > 3 * max_tri or bufferless > limit:
        raise MeshError(f"mesh {label}: the glTF declares {tris} triangles / accessors of "
                        f"{most} elements, beyond the limit of {max_tri} triangles")
    header = dict(header, meshes=[dict(m, primitives=prims if i == index else [])
                                  for i, m in enumerate(meshes)])
    header["buffers"] = [{"uri": f"texgraph-buffer-{i}", "byteLength": len(b)}
                         for i, b in sorted(buffers.items())]
    resolver = {f"texgraph-buffer-{i}": b for i, b in buffers.items()}
    parts = _parts_from(load_gltf(io.BytesIO(json.dumps(header).encode()), resolver=resolver,
                                  skip_materials=True)["geometry"])
    for part, p in zip(parts, prims, strict=True):
        for k, key in ((0, "POSITION"), (2, "_tg_uv"), (3, "NORMAL"), (4, "_tg_tangent")):
            if part[k] is not None:
                a, part[k] = acc[p["attributes"][key]], np.asarray(part[k], np.float64)
                if a.get("normalized") and a.get("componentType") in _INT_SCALE:
                    part[k] = np.maximum(part[k] / _INT_SCALE[a["componentType"]], -1.0)
        if part[2] is not None:
            part[2] = np.column_stack([part[2][:, 0], 1.0 - part[2][:, 1]])  # t down -> v up
    return parts


# -- normals, tangents -----------------------------------------------------------------------
