"""The editor's workspace: graph files in one folder, saved atomically and versioned.

``Workspace(root)`` holds ``*.json`` graph files under ``root`` (sub-folders allowed). Every
file's version is its ETag, a hash of its bytes. A write names the version it was based on
(``If-Match``) or that the file must be new (``If-None-Match: *``); a write over any other
version is refused with 409 and the current ETag, so two editors of one file never
overwrite each other silently. Writes go to a temporary file in the same folder, are
fsynced and renamed over the old one (then the folder is fsynced): a crash leaves the old
version or the new one, never a truncated file. The bytes are stored as sent (layout and
unknown fields kept); nothing here rewrites a file.

Names (``check_name``) are relative POSIX paths: at most 8 components of 1-100 characters,
255 in all, ending in ``.json`` (graphs) or an asset's extension; no ``..`` or ``.``
components, no component starting with a dot (``.thumbs``, temporary files and other hidden
files are the workspace's own), no backslash, NUL or control character, no drive letter, no
Windows reserved name (CON, NUL, COM1, ...), no trailing dot or space, valid Unicode; the
resolved path (symlinks followed) stays inside the folder. Graph files may not live under
``assets/``: that folder holds the textures and meshes uploaded through the page
(``Workspace(root, ASSETS, suffixes)``: server/assets.py), which graphs and scenes name by
their workspace path, ``assets/<name>``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import threading
from pathlib import Path, PurePosixPath

from texgraph.core.errors import Problem

from .errors import ApiError

MAX_NAME, MAX_PART, MAX_DEPTH, MAX_FILES = 255, 100, 8, 2000
_RESERVED = re.compile(r"^(con|prn|aux|nul|com[0-9]|lpt[0-9])(\..*)?$", re.IGNORECASE)
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def _bad(name: str, why: str) -> ApiError:
    return ApiError(422, "invalid file name", Problem(None, "path", f"{name!r}: {why}"))


GRAPH_SUFFIXES = (".json",)
ASSETS = "assets"


def check_name(name: str, suffixes: tuple[str, ...] = GRAPH_SUFFIXES) -> PurePosixPath:
    """The relative path a file name means, or a 422 saying what is wrong with it; the name
    ends in one of ``suffixes`` (case-insensitive)."""
    if not name or len(name) > MAX_NAME:
        raise _bad(name, f"a name has 1 to {MAX_NAME} characters")
    try:
        os.fsencode(name)
    except UnicodeEncodeError:
        raise _bad(name, "not valid Unicode (a lone surrogate)") from None
    if "\\" in name or _CONTROL.search(name):
        raise _bad(name, "no backslashes, NUL or control characters")
    if name.startswith(("/", "~")) or re.match(r"^[A-Za-z]:", name):
        raise _bad(name, "names are relative to the workspace")
    parts = name.split("/")
    if len(parts) > MAX_DEPTH:
        raise _bad(name, f"at most {MAX_DEPTH} folder levels")
    for part in parts:
        if part in ("", ".", ".."):
            raise _bad(name, "no empty, '.' or '..' components: names stay in the workspace")
        if part.startswith("."):
            raise _bad(name, "no component may start with '.' (the workspace's own files)")
        if len(part) > MAX_PART or part.endswith((" ", ".")) or _RESERVED.match(part):
            raise _bad(name, f"{part!r} is not a portable file name (at most {MAX_PART} "
                             "characters, no trailing dot or space, no reserved device name)")
    if suffixes == GRAPH_SUFFIXES:
        if not name.endswith(".json"):
            raise _bad(name, "graph files end in .json")
        if parts[0] == ASSETS and len(parts) > 1:
            raise _bad(name, f"{ASSETS}/ holds the uploaded textures and meshes, not graphs")
    elif not name.lower().endswith(suffixes):
        raise _bad(name, "the file types accepted here end in " + ", ".join(suffixes))
    return PurePosixPath(name)


def etag_of(data: bytes) -> str:
    return '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


def _conflict(name: str, current: str | None, why: str) -> ApiError:
    return ApiError(409, "version conflict", Problem(None, "If-Match", f"{name}: {why}"),
                    headers={"ETag": current} if current else None)


class Workspace:
    """Files under ``root`` (an existing folder; ``sub``: its sub-folder, created on the
    first write) whose names end in ``suffixes``: the graph files by default."""

    def __init__(self, root: Path, sub: str | None = None,
                 suffixes: tuple[str, ...] = GRAPH_SUFFIXES):
        self.top = Path(root).resolve()
        self.root = self.top / sub if sub else self.top
        self.suffixes = suffixes
        self._lock = threading.Lock()  # check-then-write is one step
        # path -> (stat key, ETag): a listing hashes only the files that changed since
        self._versions: dict[Path, tuple[tuple[int, int, int], str]] = {}

    def path(self, name: str) -> Path:
        rel = check_name(name, self.suffixes)
        path = self.root.joinpath(*rel.parts)
        if not path.resolve().is_relative_to(self.top) or (
                self.root != self.top and self.root.is_symlink()):
            raise _bad(name, "it resolves outside the workspace (a symlink)")
        return path

    def list(self) -> list[dict]:
        """{path, size, modified, etag} of every file (at most MAX_FILES), by path; hidden
        files and folders, symlinks and other file types are left out."""
        out = []
        if self.root.is_symlink():
            return out
        for dirpath, dirnames, filenames in os.walk(self.root):
            top = dirpath == str(self.root)
            dirnames[:] = sorted(d for d in dirnames if not d.startswith(".")
                                 and not os.path.islink(os.path.join(dirpath, d))
                                 and not (top and self.root == self.top and d == ASSETS))
            for f in sorted(filenames):
                p = Path(dirpath, f)
                if f.startswith(".") or not f.lower().endswith(self.suffixes) or p.is_symlink():
                    continue
                st = p.stat()
                out.append({"path": p.relative_to(self.root).as_posix(), "size": st.st_size,
                            "modified": st.st_mtime, "etag": self._version(p, st)})
                if len(out) >= MAX_FILES:
                    return out
        return out

    def _version(self, path: Path, st: os.stat_result) -> str:
        """The file's ETag, hashed again only when its inode, size or mtime changed (a
        listing and a thumbnail then read nothing). Only what is shown uses it: saves,
        renames and deletes check the version against the bytes themselves."""
        key = (st.st_ino, st.st_size, st.st_mtime_ns)
        hit = self._versions.get(path)
        if hit is not None and hit[0] == key:
            return hit[1]
        tag = etag_of(path.read_bytes())
        self._versions[path] = (key, tag)
        return tag

    def _existing(self, name: str) -> Path:
        path = self.path(name)
        if not path.is_file():
            raise ApiError(404, "no such file", Problem(None, "path", f"no file {name!r} in "
                                                                      "the workspace"))
        return path

    def etag(self, name: str) -> str:
        """The version of file ``name`` (404 if there is none)."""
        path = self._existing(name)
        return self._version(path, path.stat())

    def read(self, name: str) -> tuple[bytes, str]:
        data = self._existing(name).read_bytes()
        return data, etag_of(data)

    def _current(self, path: Path) -> str | None:
        return etag_of(path.read_bytes()) if path.is_file() else None

    def _check(self, name: str, current: str | None, if_match: str | None,
               if_none_match: str | None) -> None:
        if if_none_match is not None and if_none_match.strip() == "*":
            if current is not None:
                raise _conflict(name, current, "the file exists (If-None-Match: *)")
            return
        if if_match is None:
            if current is not None:
                raise ApiError(428, "version required", Problem(None, "If-Match", (
                    f"{name} exists: send the ETag it was read with as If-Match")),
                    headers={"ETag": current})
            return
        tags = {t.strip() for t in if_match.split(",")}
        if current is None or (current not in tags and "*" not in tags):
            raise _conflict(name, current, "it changed since that version (someone else "
                                           "saved it)" if current else "it does not exist")

    def write(self, name: str, data: bytes, if_match: str | None = None,
              if_none_match: str | None = None, same_ok: bool = False) -> tuple[str, bool]:
        """Save ``data`` as ``name``; returns (new ETag, created). Graph files must be a
        JSON object (the caller checks other kinds). ``same_ok``: bytes equal to the
        current file's are a success whatever the precondition (nothing is written)."""
        if self.suffixes == GRAPH_SUFFIXES:
            check_graph_bytes(data)
        path = self.path(name)
        with self._lock:
            current = self._current(path)
            if same_ok and current == etag_of(data):
                return current, False
            self._check(name, current, if_match, if_none_match)
            path.parent.mkdir(parents=True, exist_ok=True)
            if not path.parent.resolve().is_relative_to(self.top):
                raise _bad(name, "it resolves outside the workspace (a symlink)")
            atomic_write(path, data)
        return etag_of(data), current is None

    def delete(self, name: str, if_match: str | None) -> None:
        path = self.path(name)
        with self._lock:
            current = self._current(path)
            if current is None:
                raise ApiError(404, "no such file", Problem(None, "path", f"no file {name!r}"))
            self._check(name, current, if_match, None)
            path.unlink()

    def rename(self, name: str, to: str, if_match: str | None) -> str:
        src, dst = self.path(name), self.path(to)
        with self._lock:
            current = self._current(src)
            if current is None:
                raise ApiError(404, "no such file", Problem(None, "path", f"no file {name!r}"))
            self._check(name, current, if_match, None)
            if dst.exists():
                raise _conflict(to, self._current(dst), f"{to} exists")
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.rename(src, dst)
            _fsync_dir(dst.parent)
        return current


_TEMP = re.compile(r"^\..+\.(\d+)\.\d+\.tmp$")


def sweep(root: Path) -> list[Path]:
    """Remove the temporary files of saves that never finished under ``root``: a killed
    process's ``.<name>.<pid>.<thread>.tmp`` (atomic_write), when that pid runs no more
    (the current process's are in use only while it writes, never at start-up). Returns
    what was removed."""
    gone = []
    for dirpath, _dirs, filenames in os.walk(root):
        for f in filenames:
            m = _TEMP.match(f)
            if m is None:
                continue
            pid = int(m.group(1))
            try:
                if pid != os.getpid():
                    os.kill(pid, 0)
                    continue  # a live process's save in progress
            except ProcessLookupError:
                pass
            except PermissionError:
                continue
            p = Path(dirpath, f)
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone


def check_graph_bytes(data: bytes) -> None:
    """A graph file is a JSON object (it need not validate: a file is stored as it is)."""
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError) as e:
        raise ApiError(422, "invalid file", Problem(None, "body", f"not JSON: {e}")) from None
    if not isinstance(doc, dict):
        raise ApiError(422, "invalid file", Problem(None, "body", "a graph file is a JSON "
                                                                  "object"))


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a crash leaves the old bytes or the new ones."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
