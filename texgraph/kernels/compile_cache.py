"""Where numba keeps texgraph's compiled kernels (its on-disk cache, ``cache=True``).

The folder, in order of precedence:

1. ``NUMBA_CACHE_DIR``, if set (numba's own variable, read when numba is imported);
2. ``TEXGRAPH_CACHE_DIR``, if set: texgraph's variable to move the cache anywhere;
3. next to the sources (``texgraph/*/__pycache__``, numba's default) when that folder is
   writable: a checkout or a virtualenv the user owns;
4. otherwise (a read-only site-packages) the user's cache folder,
   ``$XDG_CACHE_HOME/texgraph/numba`` (``~/.cache/texgraph/numba`` when unset).

``configure()`` must run before any kernel module is imported (texgraph/__init__.py calls it
first): numba picks a function's cache folder when the function is decorated. Entries are
keyed by the source file's folder, content hash and the CPU, so a stale or foreign entry is
recompiled, never used.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

ENV = "TEXGRAPH_CACHE_DIR"
_SOURCES = Path(__file__).resolve().parent.parent  # the texgraph package folder


def user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "texgraph" / "numba"


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def configure() -> str:
    """Point numba's cache where the module doc says; returns which rule applied
    (``NUMBA_CACHE_DIR``, ``TEXGRAPH_CACHE_DIR``, ``in-tree`` or ``user``)."""
    from numba.core import config

    if os.environ.get("NUMBA_CACHE_DIR"):
        return "NUMBA_CACHE_DIR"
    chosen = os.environ.get(ENV)
    if chosen:
        config.CACHE_DIR = str(Path(chosen).expanduser().resolve())
        return ENV
    if _writable(_SOURCES / "kernels" / "__pycache__"):
        config.CACHE_DIR = ""
        return "in-tree"
    config.CACHE_DIR = str(user_cache_dir())
    return "user"


def cache_dir() -> str:
    """A description of the folder in use, for ``texgraph --version`` and ``warmup``."""
    from numba.core import config

    if config.CACHE_DIR:
        return str(config.CACHE_DIR)
    return str(_SOURCES / "*" / "__pycache__")
