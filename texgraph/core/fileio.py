"""Files the core reads and writes: atomic writes (readers see the old file or the complete
new one, never a truncated one: graph saves, baked maps, manifests, PNG and animation files),
and the folder relative file params resolve in during an evaluation.

``image_root`` is that folder: ``Engine.evaluate`` sets it to the graph's ``base_dir`` (the
graph file's folder, or the service's texture folder) for the evaluation, and
texgraph.images.imageio resolves relative sources inside it; None refuses file paths (only
data: URIs), e.g. for a graph given as a dict with no base_dir."""

from __future__ import annotations

import contextlib
import os
import tempfile
from contextvars import ContextVar
from pathlib import Path

image_root: ContextVar[Path | None] = ContextVar("texgraph_image_root", default=None)


@contextlib.contextmanager
def using_image_root(path):
    """Within the block, relative file sources resolve inside ``path`` (None: refuse paths)."""
    token = image_root.set(None if path is None else Path(path))
    try:
        yield
    finally:
        image_root.reset(token)


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so readers see the old file or the complete new one: the
    bytes go to a temporary file in the same folder, are fsync'ed, then ``os.replace`` it.
    An interrupted write never leaves a truncated file under the final name."""
    path = Path(path)
    folder = path.parent
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), 0o644)
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # make the rename durable (not possible on every FS)
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    return path


@contextlib.contextmanager
def open_atomic(path):
    """A binary file to write ``path`` in pieces, with ``write_atomic``'s promise: written to a
    temporary file in the same folder, fsync'ed and renamed over ``path`` when the block ends
    without an exception; on an exception the temporary file is removed and ``path`` is
    untouched (``atomic_path``)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        yield f


@contextlib.contextmanager
def atomic_path(path):
    """A temporary file name next to ``path`` for a writer that takes a name (a library);
    fsync'ed and renamed over ``path`` when the block ends without an exception, removed
    otherwise."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text: str) -> Path:
    """Write UTF-8 text atomically, creating the folder if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, text.encode("utf-8"))
