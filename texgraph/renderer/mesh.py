"""User meshes for the preview renderer: OBJ, glTF 2.0 (.glb / .gltf) and PLY -> MeshData.

Sources are resolved as images are (texgraph.images.imageio): a path RELATIVE to the asset
root (``texgraph.core.fileio.using_image_root``: the graph / scene file's folder or the
server's folder) with the same confinement (no absolute paths, ``..``, URLs, or symlinks out
of the root), or a ``data:`` URI (``;base64`` or percent-encoded; MIME model/obj, model/ply,
model/gltf-binary, model/gltf+json, else the format is sniffed from the bytes). A file's format
comes from its suffix. A .gltf's external buffers resolve beside it under the same rules (a
data: URI glTF must embed its buffers); images and materials are never read.

Parsing is trimesh's (``process=False``: vertices are never merged). OBJ faces may be
triangles, quads or polygons (fan-triangulated), with or without vt / vn; OBJ vertices are
re-indexed per (v, vt, vn) triple, so a vertex used with different vt or vn is split. OBJ / PLY
uv are v up as stored; glTF texcoords (t down) become v = 1 - t. glTF: mesh ``name`` (default
the first mesh) in its own object space (node transforms are not applied), all its triangle
primitives concatenated; POSITION, NORMAL, TEXCOORD_<uv_set>, TANGENT; normalized integer
accessors are dequantised.

Checks (MeshError naming the source; nothing is cached on failure): empty file, size over
``max_bytes``, unknown / unparseable format, declared counts (PLY header, OBJ face lines, glTF
accessors) over ``max_triangles`` before anything is allocated, no triangles, non-finite
positions or uv, indices out of range. Repairs, reported in the warning list of
:func:`load_mesh_report` (``"mesh '<source>': <what>"``): zero-area triangles are dropped;
zero-length or non-finite file normals are replaced by the area-weighted normal of the adjacent
faces; bad file tangents are regenerated. No normals in the file -> ``normals`` None (flat
shading); tangents are then generated against area-weighted smooth normals, so the renderer
must re-orthogonalise them against its flat normal.

Tangents: the file's (glTF TANGENT) else MikkTSpace's ``genTangSpaceDefault`` reproduced per
triangle corner: vertices welded on identical (position, normal, uv), per-triangle dP/du
projected on each corner's normal, summed per (welded vertex, uv orientation) weighted by the
corner angle, normalised; w = +1 where the triangle's uv area is positive (v up, so B = w N x T
points along +v: glTF's rule; MikkTSpace run on glTF's raw t-down uv gives -w, hence three.js'
``negateSign``). File tangents are taken as they are (normalised). A vertex used with
both orientations is split. Differences from the reference: fans are not split at non-manifold
(bow-tie) vertices, zero-uv-area triangles take the majority orientation around them.

Cache: results are kept in a :class:`MeshCache` keyed by the sha256 of (file bytes + external
buffers, options); the arrays of a returned MeshData are read-only (shared). A file is re-read
only when its identity (inode, size, mtime) changes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
from collections import OrderedDict

import numpy as np

from texgraph.core import diagnostics
from texgraph.images.imageio import describe_source, file_identity
from texgraph.kernels.parallel import run
from texgraph.kernels.tangents import degenerate_kernel
from texgraph.renderer.meshdata import MeshData, MeshError
from texgraph.renderer.meshfile import (
    FORMATS,
    MAX_BYTES,
    MAX_TRIANGLES,
    _identity,
    _parse_gltf,
    _parse_obj,
    _parse_ply,
    _path,
    _resolve,
)
from texgraph.renderer.tangents import _dot, _smooth_normals, _unit, generate_tangents

CACHE_BYTES = 1 << 30  # MeshData.nbytes the module cache keeps
__all__ = ["FORMATS", "MAX_BYTES", "MAX_TRIANGLES", "MeshCache", "MeshData", "MeshError",
           "cache_info", "clear_cache", "generate_tangents", "load_mesh", "load_mesh_report"]


class MeshCache:
    """Loaded meshes, LRU, bounded by ``MeshData.nbytes`` (a mesh larger than the bound is not
    kept), thread-safe. Keyed by ``MeshData.digest``; values ``(MeshData, warnings)``. Also
    remembers the content digest of each file by its identity (see ``file_digest``). Only
    loads that succeeded are ever put."""

    def __init__(self, max_bytes: int = CACHE_BYTES) -> None:
        self.max_bytes = int(max_bytes)
        self._lock = threading.Lock()
        self._items: OrderedDict[str, tuple[MeshData, tuple[str, ...]]] = OrderedDict()
        self._files: OrderedDict[tuple, tuple] = OrderedDict()
        self._bytes = self.hits = self.misses = 0

    def get(self, key: str) -> tuple[MeshData, list[str]] | None:
        with self._lock:
            item = self._items.get(key)
            self.hits, self.misses = self.hits + bool(item), self.misses + (not item)
            if item is None:
                return None
            self._items.move_to_end(key)
            return item[0], list(item[1])

    def put(self, key: str, mesh: MeshData, warnings=()) -> None:
        with self._lock:
            if key in self._items or mesh.nbytes > self.max_bytes:
                return
            self._items[key] = (mesh, tuple(warnings))
            self._bytes += mesh.nbytes
            while self._bytes > self.max_bytes:
                self._bytes -= self._items.popitem(last=False)[1][0].nbytes

    def file_digest(self, identity, value=None):
        """The remembered ``(content digest, ((path, identity) of its external buffers))`` of
        a file by its identity, or remember ``value`` (256 files at most)."""
        with self._lock:
            if value is None:
                return self._files.get(identity)
            self._files[identity] = value
            while len(self._files) > 256:
                self._files.popitem(last=False)

    def keys(self) -> list[str]:
        with self._lock:
            return list(self._items)

    def info(self) -> dict:
        with self._lock:
            return {"meshes": len(self._items), "bytes": self._bytes, "hits": self.hits,
                    "misses": self.misses, "limit_bytes": self.max_bytes}

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._files.clear()
            self._bytes = self.hits = self.misses = 0


CACHE = MeshCache()


def cache_info() -> dict:
    return CACHE.info()


def clear_cache() -> None:
    CACHE.clear()


# -- sources ---------------------------------------------------------------------------------

def _assemble(parts: list, label: str, warnings: list) -> list:
    """[positions, faces, uv, normals, tangents] of the parts concatenated. A part missing uv
    another has gets 0, missing normals computed ones; tangents are kept only if all have."""
    if not parts:
        raise MeshError(f"mesh {label}: contains no triangles")
    cols, base = [[], [], [], [], []], 0
    for vertices, f, *attrs in parts:
        v = _own(np.asarray(vertices, np.float64).reshape(-1, 3))
        f = _own(np.asarray(f).reshape(-1, 3).astype(np.int64, copy=False))
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise MeshError(f"mesh {label}: triangle indices out of range (0..{len(v) - 1})")
        for k, (a, width) in enumerate(zip(attrs, (2, 3, 4), strict=True)):
            if a is not None and np.shape(a) != (len(v), width):
                raise MeshError(f"mesh {label}: {('uv', 'normals', 'tangents')[k]} do not "
                                "match the vertices")
            cols[2 + k].append(None if a is None else _own(np.asarray(a, np.float64)))
        cols[0].append(v)
        cols[1].append(f + base if base else f)
        base += len(v)
    out = [_stack(cols[0]), _stack(cols[1])]
    for k, what in ((2, "uv"), (3, "normals"), (4, "tangents")):
        missing = [a is None for a in cols[k]]
        if all(missing) or (k == 4 and any(missing)):
            if k == 4 and not all(missing):
                warnings.append("tangents missing in part of the mesh "
                                "(generated for all of it)")
            out.append(None)
            continue
        if any(missing):
            warnings.append(f"{what} missing in part of the mesh "
                            f"({'set to 0' if k == 2 else 'computed'} there)")
        bases = np.cumsum([0] + [len(v) for v in cols[0]])
        out.append(_stack([a if a is not None else np.zeros((len(v), 2)) if k == 2
                           else _smooth_normals(v, f - off)
                           for a, v, f, off in zip(cols[k], cols[0], cols[1], bases,
                                                   strict=False)]))
    return out


def _stack(arrays: list) -> np.ndarray:
    return arrays[0] if len(arrays) == 1 else np.vstack(arrays)  # one part: no copy


def _own(a: np.ndarray) -> np.ndarray:
    """``a`` C-contiguous and writeable (a copy only if it is not): the kernels are compiled
    for such arrays, and a read-only view of the file's bytes would need another signature."""
    return np.require(a, requirements="CW")


def _build(parts: list, label: str, name: str, digest: str, normalize: bool, max_tri: int,
           warnings: list) -> MeshData:
    positions, faces, uv, normals, tangents = _assemble(parts, label, warnings)
    if not len(faces) or len(faces) > max_tri:
        raise MeshError(f"mesh {label}: " + (f"{len(faces)} triangles exceed the limit of "
                                             f"{max_tri}" if len(faces) else "no triangles"))
    if not np.isfinite(positions).all():
        bad = int((~np.isfinite(positions).all(axis=1)).sum())
        raise MeshError(f"mesh {label}: {bad} vertex position(s) are NaN or infinite")
    if uv is not None and not np.isfinite(uv).all():
        raise MeshError(f"mesh {label}: texture coordinates are NaN or infinite")
    degenerate = np.empty(len(faces), bool)  # |e1 x e2| <= 1e-12 |e|max^2
    run(degenerate_kernel, len(faces), positions, faces, degenerate)
    if degenerate.all():
        raise MeshError(f"mesh {label}: all {len(faces)} triangles are degenerate (zero area)")
    if degenerate.any():
        warnings.append(f"dropped {int(degenerate.sum())} degenerate (zero-area) "
                        "triangle(s)")
        faces = faces[~degenerate]
    used = np.zeros(len(positions), bool)
    used[faces] = True
    if not used.all():  # drop the vertices no triangle uses
        keep, faces = np.flatnonzero(used), (np.cumsum(used) - 1)[faces]
        positions, uv, normals, tangents = (None if a is None else a[keep]
                                            for a in (positions, uv, normals, tangents))
    if normals is not None:
        if not np.isfinite(normals).all():
            normals = np.nan_to_num(normals, nan=0.0, posinf=0.0, neginf=0.0)
        normals, length = _unit(normals)
        bad = ~(length > 1e-20) | ~np.isfinite(length)
        if bad.any():
            normals[bad] = _smooth_normals(positions, faces)[bad]
            warnings.append(f"replaced {int(bad.sum())} zero-length or non-finite "
                            "normal(s) by the adjacent faces' normal")
    source = "none"
    if tangents is not None:
        xyz, length = _unit(tangents[:, :3])
        if np.isfinite(tangents).all() and (length > 1e-20).all():
            tangents, source = np.hstack([xyz, np.where(tangents[:, 3:] < 0, -1.0, 1.0)]), "file"
        else:
            warnings.append("the file's tangents are zero or non-finite "
                            "(generated instead)")
            tangents = None
    offset, scale = np.zeros(3), 1.0
    if normalize:
        offset = (positions.min(axis=0) + positions.max(axis=0)) / 2.0
        positions = positions - offset
        scale = 1.0 / float(np.sqrt(_dot(positions, positions).max()))
        positions *= scale
    if tangents is None and uv is not None:
        n = normals if normals is not None else _smooth_normals(positions, faces)
        tangents, faces, split = generate_tangents(positions, faces, n, uv)
        identity = len(split) == len(positions) and bool(
            (split == np.arange(len(split))).all())
        if not identity:  # (an unused vertex plus a split one also keeps the count)
            positions, uv = positions[split], uv[split]
            normals = None if normals is None else normals[split]
        source = "mikktspace"
    arrays = [positions, np.asarray(faces, np.int32), uv, normals, tangents]
    for a in arrays:
        if a is not None:
            a.flags.writeable = False  # shared through the cache
    return MeshData(name, digest, *arrays, tangent_source=source, scale=scale,
                    offset=tuple(float(x) for x in offset))


# -- API -------------------------------------------------------------------------------------

def load_mesh_report(source: str, *, uv_set: int = 0, normalize: bool = True,
                     name: str | None = None, max_bytes: int | None = None,
                     max_triangles: int | None = None,
                     cache: MeshCache | None = None) -> tuple[MeshData, list[str]]:
    """Load ``source`` (module doc) -> ``(MeshData, warnings)``, cached by content.

    ``uv_set``: glTF TEXCOORD_<uv_set> (OBJ / PLY have set 0 only). ``normalize``: centre the
    bounding box on the origin and scale to fit the unit sphere (max vertex distance 1;
    ``MeshData.offset`` is subtracted, then ``scale`` applied). ``name``: the glTF mesh
    (default the first). ``max_bytes`` / ``max_triangles``: MAX_BYTES / MAX_TRIANGLES when
    None. ``warnings``: the repairs made, each ``"mesh '<source>': <what>"``. ``cache``: the
    module's CACHE when None. Raises MeshError naming the source.
    """
    if not isinstance(source, str) or not source:
        raise MeshError("mesh source is empty: give a data: URI or a path relative to the "
                        "asset folder")
    label = describe_source(source)
    limit = MAX_BYTES if max_bytes is None else int(max_bytes)
    max_tri = MAX_TRIANGLES if max_triangles is None else int(max_triangles)
    if not isinstance(uv_set, int) or isinstance(uv_set, bool) or uv_set < 0:
        raise MeshError(f"mesh {label}: uv_set must be an integer >= 0, got {uv_set!r}")
    cache = CACHE if cache is None else cache
    options = json.dumps([uv_set, bool(normalize), name]).encode()
    content = None
    if source[:5].lower() != "data:":  # an unchanged file (and its buffers) is not re-read
        ident = _identity(_path(source, label), label)
        if ident.size > limit:
            raise MeshError(f"mesh {label}: exceeds the limit of {limit} bytes")
        known = cache.file_digest(ident)
        try:
            if known and all(file_identity(p) == i for p, i in known[1]):
                content = known[0]
        except OSError:
            pass
    for attempt in ("known", "read"):
        if attempt == "read":
            fmt, data, header, buffers, files, content = _resolve(source, label, limit)
        digest = hashlib.sha256(f"{content}\0".encode() + options).hexdigest()
        hit = None if content is None else cache.get(digest)
        if hit is not None and hit[0].n_triangles > max_tri:
            raise MeshError(f"mesh {label}: {hit[0].n_triangles} triangles exceed the limit of "
                            f"{max_tri}")
        if hit is not None:
            return _named(hit, source, label)
    if uv_set and fmt not in ("glb", "gltf"):
        raise MeshError(f"mesh {label}: uv_set {uv_set} requested, but {fmt.upper()} files "
                        "have only uv set 0")
    if name is not None and fmt not in ("glb", "gltf"):
        raise MeshError(f"mesh {label}: a mesh name ({name!r}) applies to glTF files only")
    warnings: list[str] = []
    try:
        if fmt == "obj":
            parts = _parse_obj(data, label, max_tri)
        elif fmt == "ply":
            parts = _parse_ply(data, label, max_tri)
        else:
            parts = _parse_gltf(header, buffers, label, uv_set, name, max_tri, limit, warnings)
        mesh = _build(parts, label, source, digest, normalize, max_tri, warnings)
    except MeshError:
        raise
    except ImportError as exc:
        raise MeshError(f"mesh {label}: a module the mesh loaders need is missing ({exc}; "
                        "install trimesh)") from None
    except MemoryError:
        raise MeshError(f"mesh {label}: too large to load") from None
    except Exception as exc:  # trimesh's parse errors
        raise MeshError(f"mesh {label}: not a valid {fmt.upper()} file "
                        f"({type(exc).__name__}: {exc})"[:400]) from None
    cache.put(digest, mesh, warnings)
    if files:
        cache.file_digest(files[0][1], (content, tuple(files[1:])))
    return _named((mesh, warnings), source, label)


def _named(loaded: tuple, source: str, label: str) -> tuple[MeshData, list[str]]:
    """A (cached) result as loaded from ``source``: its name, its warnings prefixed."""
    mesh, warnings = loaded
    shown = describe_source(source) if source[:5].lower() == "data:" else source
    if mesh.name != shown:
        mesh = dataclasses.replace(mesh, name=shown)
    return mesh, [f"mesh {label}: {w}" for w in warnings]


def load_mesh(source: str, *, uv_set: int = 0, normalize: bool = True, name: str | None = None,
              max_bytes: int | None = None, max_triangles: int | None = None) -> MeshData:
    """:func:`load_mesh_report` without the warning list: each warning goes to
    ``texgraph.core.diagnostics.warn`` (the current evaluation's warnings, if any)."""
    mesh, warnings = load_mesh_report(source, uv_set=uv_set, normalize=normalize, name=name,
                                      max_bytes=max_bytes, max_triangles=max_triangles)
    for w in warnings:
        diagnostics.warn(w)
    return mesh
