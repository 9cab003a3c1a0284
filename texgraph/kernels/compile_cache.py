"""Where numba keeps texgraph's compiled kernels (its on-disk cache, ``cache=True``).

The folder, in order of precedence:

1. ``NUMBA_CACHE_DIR``, if set (numba's own variable, read when numba is imported), as is;
2. ``TEXGRAPH_CACHE_DIR``, if set: texgraph's variable to move the cache anywhere;
3. in the package (``texgraph/__pycache__``) when that folder is writable: a checkout or a
   virtualenv the user owns;
4. otherwise (a read-only site-packages) the user's cache folder,
   ``$XDG_CACHE_HOME/texgraph/numba`` (``~/.cache/texgraph/numba`` when unset).

Rules 2-4 use a subfolder ``kernels-<digest>`` named by a hash of every kernel source
(``source_digest``). Why: numba keys a cached function by its own file's modification time
and size only, but the kernels inline helpers from other files (lowlevel, octave_fade,
fastmath ...): after an edit of a helper, numba's own key would keep serving machine code
built from the old helper. A new digest is a new, empty folder; in the package, the folders
of older digests are removed. ``configure()`` must run before any kernel module is imported
(texgraph/__init__.py calls it first): numba picks a function's cache folder when the
function is decorated. Entries are also keyed by the CPU, so a foreign entry is recompiled,
never used.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

ENV = "TEXGRAPH_CACHE_DIR"
VECTOR_ENV = "TEXGRAPH_VECTOR_WIDTH"  # "256" keeps LLVM's default tuning on AVX-512 machines
_SOURCES = Path(__file__).resolve().parent.parent  # the texgraph package folder


KERNEL_SOURCES = ("kernels", "renderer", "images", "noise.py")  # where numba code lives


def source_digest(root: Path = _SOURCES) -> str:
    """16 hex digits of a hash over the kernel sources under ``root`` (names and bytes)."""
    h = hashlib.blake2b(digest_size=8)
    for name in KERNEL_SOURCES:
        path = root / name
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            if f.is_file():
                h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _versioned(base: Path, prune: bool) -> str:
    folder = base / f"kernels-{source_digest()}"
    if prune and base.is_dir():
        for old in base.glob("kernels-*"):
            if old != folder and old.is_dir():
                shutil.rmtree(old, ignore_errors=True)
    return str(folder)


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
        config.CACHE_DIR = _versioned(Path(chosen).expanduser().resolve(), prune=False)
        return ENV
    if _writable(_SOURCES / "__pycache__"):
        config.CACHE_DIR = _versioned(_SOURCES / "__pycache__", prune=True)
        return "in-tree"
    config.CACHE_DIR = _versioned(user_cache_dir(), prune=False)
    return "user"


def cache_dir() -> str:
    """A description of the folder in use, for ``texgraph --version`` and ``warmup``."""
    from numba.core import config

    return str(config.CACHE_DIR)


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
