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
VECTOR_ENV = "TEXGRAPH_VECTOR_WIDTH"  # "256" keeps LLVM's default tuning on AVX-512 machines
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


def configure_vectors() -> str:
    """Let LLVM use 512-bit vectors on CPUs with AVX-512; returns the rule that applied
    (``NUMBA_CPU_FEATURES``, ``256``, ``host`` or ``512``).

    LLVM tunes Skylake-AVX512 and its successors to prefer 256-bit vectors (the
    ``prefer-256-bit`` tuning flag), so numba's loops over float32 lanes ran 8 wide where the
    CPU has 16: the fractal kernels measured 2x faster per core with the flag off
    (bench/noise.py ``--asm`` shows the widths). Must run before the first kernel compiles
    (the target machine is made then); numba's own ``NUMBA_CPU_FEATURES`` wins, and
    ``TEXGRAPH_VECTOR_WIDTH=256`` keeps LLVM's default. The features are part of every cache
    entry's key, so entries compiled either way never mix."""
    from numba.core import config

    if os.environ.get("NUMBA_CPU_FEATURES") or config.CPU_FEATURES:
        return "NUMBA_CPU_FEATURES"
    if os.environ.get(VECTOR_ENV, "").strip() == "256":
        return "256"
    import llvmlite.binding as ll

    features = ll.get_host_cpu_features()
    if not features.get("avx512f"):
        return "host"
    config.CPU_FEATURES = features.flatten() + ",-prefer-256-bit"
    return "512"
