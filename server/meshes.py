"""Meshes in the service: the store of uploaded meshes and the mesh sources scenes may name.

``MeshStore`` keeps uploaded meshes (POST /api/meshes), each parsed once by the renderer's
loader (``texgraph.renderer.mesh.load_mesh_report``, limited by ``max_mesh_bytes`` and
``max_mesh_triangles``), in an LRU keyed by the sha256 of the file's bytes and bounded by
``mesh_store_bytes`` (the file plus its parsed arrays). The same bytes again are a hit, not
a new parse. Thread-safe.

A request's scene geometry ``{"type": "mesh", "source": ...}`` may name (``scene_loader``):

* ``sha256:<64 hex digits>``: an uploaded mesh (unknown: 422 asking to upload it again);
* ``bundled:<name>``: a mesh shipped with texgraph (examples/meshes/<name>.obj);
* a ``data:`` URI (at most ``max_mesh_bytes`` decoded);
* a file name in the texture folder, confined as image names are (server/images.py);
  refused when the server has none.

Every refusal names ``scene.geometry.source``: 413 for a limit, else 422.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import re
import threading
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

from texgraph.core.errors import Problem
from texgraph.images.imageio import describe_source
from texgraph.renderer.meshdata import MeshData, MeshError
from texgraph.resources import data_dir

from .errors import ApiError
from .images import confined_file
from .settings import Settings

FORMATS = ("obj", "glb", "gltf", "ply")
MIME = {"obj": "model/obj", "glb": "model/gltf-binary", "gltf": "model/gltf+json",
        "ply": "model/ply"}
MIME_FORMATS = {**{v: k for k, v in MIME.items()}, "model/x-ply": "ply",
                "application/ply": "ply"}
HASH, BUNDLED = "sha256:", "bundled:"
FIELD = "scene.geometry.source"
_ID = re.compile(r"^sha256:([0-9a-f]{64})$")
_LIMIT = re.compile(r"\b(exceeds?|beyond) the limit of\b")
Options = tuple[int, bool, str | None]  # (uv_set, normalize, name): what the loader varies by
DEFAULT: Options = (0, True, None)


def bundled_dir() -> Path:
    """The folder of the bundled meshes (shipped with the examples)."""
    return data_dir("examples") / "meshes"


def bundled_names() -> list[str]:
    folder = bundled_dir()
    return sorted(p.stem for p in folder.glob("*.obj")) if folder.is_dir() else []


def _refusal(message: str, field: str, limit: tuple[str, int] | None = None) -> ApiError:
    """A loader's MeshError message as an ApiError: 413 when a limit was exceeded."""
    if _LIMIT.search(message):
        if limit is not None:
            message += f" (limit {limit[0]} = {limit[1]})"
        return ApiError(413, "mesh too large", Problem(None, field, message))
    return ApiError(422, "invalid mesh", Problem(None, field, message))


def _limit_for(message: str, s: Settings) -> tuple[str, int]:
    if "triangles" in message:
        return ("max_mesh_triangles", s.max_mesh_triangles)
    return ("max_mesh_bytes", s.max_mesh_bytes)


def load(source: str, options: Options, s: Settings, field: str, root: Path | None = None,
         shown: str | None = None, cache=None, limited: bool = True
         ) -> tuple[MeshData, list[str]]:
    """``load_mesh_report`` with the service's limits (``limited``; else the loader's own);
    a MeshError becomes an ApiError on ``field``. ``root``: the folder file names resolve
    in; ``shown``: the name messages use instead of the (data: URI) source."""
    from texgraph.core.fileio import using_image_root
    from texgraph.renderer.mesh import load_mesh_report  # the loader needs trimesh

    uv_set, normalize, name = options
    try:
        with using_image_root(root):
            md, warnings = load_mesh_report(source, uv_set=uv_set, normalize=normalize,
                                            name=name,
                                            max_bytes=s.max_mesh_bytes if limited else None,
                                            max_triangles=s.max_mesh_triangles if limited
                                            else None, cache=cache)
    except (MeshError, OSError) as e:
        message = str(e)
        if shown is not None:
            message = message.replace(describe_source(source), repr(shown))
        raise _refusal(message, field, _limit_for(message, s)) from None
    if shown is not None:
        md = dataclasses.replace(md, name=shown)
        warnings = [w.replace(describe_source(source), repr(shown)) for w in warnings]
    return md, warnings


def describe(md: MeshData, mesh_id: str, name: str, fmt: str, size: int,
             warnings: list[str]) -> dict:
    """The MeshInfo fields of a mesh loaded with the default options (normalized; bounds
    and radius in the file's units)."""
    lo, hi = md.positions.min(axis=0), md.positions.max(axis=0)
    offset = [float(x) for x in md.offset]
    corners = [[float(v) / md.scale + o for v, o in zip(c, offset, strict=True)]
               for c in (lo, hi)]
    radius = 1.0 / md.scale  # loaded normalized: the farthest vertex is at distance 1
    return dict(id=mesh_id, source=mesh_id, name=name, format=fmt, bytes=size,
                triangles=md.n_triangles, vertices=md.n_vertices, has_uv=md.uv is not None,
                has_normals=md.normals is not None, tangents=md.tangent_source,
                bounds=corners, radius=radius, warnings=list(warnings))


@dataclasses.dataclass
class _Upload:
    data: bytes
    fmt: str
    name: str
    info: dict
    variants: dict[Options, tuple[MeshData, list[str]]]

    @property
    def nbytes(self) -> int:
        return len(self.data) + sum(md.nbytes for md, _ in self.variants.values())


class MeshStore:
    """Uploaded meshes by the sha256 of their bytes (LRU, ``mesh_store_bytes``), and the
    bundled meshes (loaded once on first use)."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self._lock = threading.Lock()
        self._items: OrderedDict[str, _Upload] = OrderedDict()
        self._bundled: dict[str, dict] = {}
        self.parses = 0  # uploads parsed (hits are not)

    # -- uploads -----------------------------------------------------------------------
    def upload(self, data: bytes, fmt: str, name: str | None,
               run: Callable[[Callable], object] = lambda f: f()) -> dict:
        """Store an upload (parsed by ``run(job)``, e.g. on the work pool): its MeshInfo
        fields, ``cached`` true when these bytes were stored already."""
        digest = hashlib.sha256(data).hexdigest()
        with self._lock:
            hit = self._items.get(digest)
            if hit is not None:
                self._items.move_to_end(digest)
                return {**hit.info, "cached": True}
        shown = name or f"upload.{fmt}"
        if not data:
            raise ApiError(422, "invalid mesh", Problem(None, "body", (
                f"mesh {shown!r}: the body is empty (0 bytes); send the file's bytes")))
        uri = f"data:{MIME[fmt]};base64," + base64.b64encode(data).decode("ascii")
        from texgraph.renderer.mesh import MeshCache

        def job():  # a throwaway loader cache: the store keeps the result
            return load(uri, DEFAULT, self.settings, "body", shown=shown, cache=MeshCache(0))

        md, warnings = run(job)
        mesh_id = HASH + digest
        entry = _Upload(data, fmt, shown, describe(md, mesh_id, shown, fmt, len(data),
                                                   warnings), {DEFAULT: (md, warnings)})
        if entry.nbytes > self.settings.mesh_store_bytes:
            raise ApiError(413, "mesh too large", Problem(None, "body", (
                f"mesh {shown!r}: {entry.nbytes} bytes (file and parsed arrays) exceed the "
                f"store's limit mesh_store_bytes = {self.settings.mesh_store_bytes}")))
        with self._lock:
            self.parses += 1
            if digest not in self._items:
                self._items[digest] = entry
            self._items.move_to_end(digest)
            self._evict()
        return {**entry.info, "cached": False}

    def _evict(self) -> None:
        total = sum(e.nbytes for e in self._items.values())
        while total > self.settings.mesh_store_bytes and len(self._items) > 1:
            total -= self._items.popitem(last=False)[1].nbytes

    def has(self, digest: str) -> bool:
        with self._lock:
            return digest in self._items

    def mesh(self, digest: str, options: Options) -> tuple[MeshData, list[str]] | None:
        """The stored mesh loaded with ``options`` (parsed from the kept bytes the first
        time options other than the defaults are asked for); None if not stored."""
        with self._lock:
            entry = self._items.get(digest)
            if entry is None:
                return None
            self._items.move_to_end(digest)
            hit = entry.variants.get(options)
        if hit is not None:
            return hit
        uri = f"data:{MIME[entry.fmt]};base64," + base64.b64encode(entry.data).decode("ascii")
        from texgraph.renderer.mesh import MeshCache

        got = load(uri, options, self.settings, FIELD, shown=entry.name, cache=MeshCache(0))
        with self._lock:
            entry.variants[options] = got
            self._evict()
        return got

    def uploaded(self) -> list[dict]:
        with self._lock:
            return [dict(e.info) for e in reversed(self._items.values())]

    # -- bundled -----------------------------------------------------------------------
    def bundled(self) -> list[dict]:
        return [self.bundled_info(n) for n in bundled_names()]

    def bundled_info(self, name: str) -> dict:
        with self._lock:
            hit = self._bundled.get(name)
        if hit is None:
            md, warnings = self.bundled_mesh(name, DEFAULT)
            size = (bundled_dir() / f"{name}.obj").stat().st_size
            hit = describe(md, BUNDLED + name, f"{name}.obj", "obj", size, warnings)
            with self._lock:
                self._bundled[name] = hit
        return dict(hit)

    def bundled_mesh(self, name: str, options: Options) -> tuple[MeshData, list[str]]:
        """A bundled mesh, loaded through the loader's content cache (shipped files: the
        loader's own limits, not the service's)."""
        return load(f"{name}.obj", options, self.settings, FIELD, root=bundled_dir(),
                    limited=False)


# -- scene sources ---------------------------------------------------------------------------

def _unknown(source: str) -> ApiError:
    return ApiError(422, "unknown mesh", Problem(None, FIELD, (
        f"no uploaded mesh {source!r} on this server (it restarted, or the mesh left the "
        "store): upload it again with POST /api/meshes")))


def _confine(name: str, s: Settings) -> None:
    """The checks of server/images.py resolve_texture, for a mesh file name."""
    def refuse(status: int, message: str) -> ApiError:
        return ApiError(status, "mesh too large" if status == 413 else "invalid mesh",
                        Problem(None, FIELD, message))

    confined_file(name, "mesh", refuse, ("max_mesh_bytes", s.max_mesh_bytes), s,
                  "upload the mesh with POST /api/meshes and use its id, or embed it as a "
                  "data: URI")


def _check_uri(uri: str, s: Settings) -> None:
    comma = uri.find(",")
    payload = uri[comma + 1:] if comma >= 0 else ""
    b64 = ";base64" in uri[:max(comma, 0)].lower()
    decoded = len(payload) * 3 // 4 if b64 else len(payload) // 3
    if decoded > s.max_mesh_bytes:
        raise ApiError(413, "mesh too large", Problem(None, FIELD, (
            f"embedded mesh of about {decoded} bytes exceeds the limit max_mesh_bytes = "
            f"{s.max_mesh_bytes}")))


def scene_loader(scene, store: MeshStore, s: Settings):
    """Checks a scene's mesh source now (cheap: ids, names, sizes; ApiError naming
    scene.geometry.source) and returns ``load() -> (scene, warnings)``, the scene with the
    mesh's data supplied (meshpass.with_mesh) and the loader's repairs, for the job to
    call. Scenes without a mesh come back as they are."""
    from texgraph.renderer.meshpass import with_mesh
    from texgraph.renderer.scene import Mesh

    geometry = scene.geometry
    if not isinstance(geometry, Mesh) or geometry._mesh is not None:
        return lambda: (scene, [])
    source = geometry.source
    options: Options = (geometry.uv_set, geometry.normalize, geometry.name)
    if source.startswith(HASH):
        m = _ID.match(source)
        if m is None:
            raise ApiError(422, "invalid mesh", Problem(None, FIELD, (
                f"{source[:80]!r} is not a mesh id: 'sha256:' and 64 lowercase hex digits, "
                "as POST /api/meshes answers")))
        if not store.has(m.group(1)):
            raise _unknown(source)

        def get():
            got = store.mesh(m.group(1), options)
            if got is None:
                raise _unknown(source)
            return got
    elif source.startswith(BUNDLED):
        name = source[len(BUNDLED):]
        names = bundled_names()
        if name not in names:
            raise ApiError(422, "invalid mesh", Problem(None, FIELD, (
                f"no bundled mesh {name[:80]!r}; the bundled meshes are "
                + ", ".join(BUNDLED + n for n in names))))

        def get():
            return store.bundled_mesh(name, options)
    elif source[:5].lower() == "data:":
        _check_uri(source, s)

        def get():
            return load(source, options, s, FIELD)
    else:
        _confine(source, s)

        def get():
            return load(source, options, s, FIELD, root=s.texture_root)

    def run():
        md, warnings = get()
        return scene.model_copy(update={"geometry": with_mesh(geometry, md)}), warnings

    return run


def store_of(request) -> MeshStore:
    return request.app.state.meshes
