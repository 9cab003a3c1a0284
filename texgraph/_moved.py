"""Names that changed in texgraph 0.2, kept working for one release with a DeprecationWarning.

In 0.2 the flat package was grouped into ``core`` (the graph core) and ``images``, and the
stats of bakes and renders became one type. For one release the old names still work and
warn, naming the new one:

* ``import texgraph.graph`` (every name in ``MOVED``) gives the module that moved:
  ``texgraph.graph is texgraph.core.graph``. The old name is an alias in ``sys.modules``,
  made by a meta-path finder whose loader hands the import system the real module (it is
  never imported twice). The warning ("texgraph.graph moved to texgraph.core.graph ...") is
  issued once per process, at the first import or at the first attribute access
  (``texgraph.graph``, ``from texgraph import graph``), and points at the importing line;
  later imports find the alias in ``sys.modules`` and the attribute set, as for any module.
* ``texgraph.EvalStats`` (every name in ``RENAMED``) is ``texgraph.Stats``, with a warning
  at every access.
* A name that never existed still raises AttributeError / ModuleNotFoundError.

The warnings are DeprecationWarnings, which Python shows by default for code run as
``__main__`` (and pytest shows for tests); ``-W error::DeprecationWarning`` finds every use.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import os
import sys
import warnings
from collections.abc import Sequence
from types import FrameType, ModuleType
from typing import Any

MOVED = {f"texgraph.{old}": f"texgraph.{new}" for old, new in (
    ("spec", "core.spec"), ("conditions", "core.conditions"), ("graph", "core.graph"),
    ("jsondata", "core.jsondata"), ("engine", "core.engine"), ("context", "core.context"),
    ("cache", "core.cache"), ("channels", "core.channels"), ("errors", "core.errors"),
    ("schema", "core.schema"), ("values", "core.values"), ("diagnostics", "core.diagnostics"),
    ("imageio", "images.imageio"), ("imagecodec", "images.imagecodec"),
    ("png16", "images.png16"), ("envmap", "images.envmap"),
    ("kernels.noise", "kernels.gradient_noise"))}


RENAMED = {"texgraph.EvalStats": "texgraph.Stats"}  # one stats type for bakes and renders

# Frames a warning's location skips: these shims and the import machinery between them and
# the code that used an old name.
_OWN_FILES = {os.path.normcase(os.path.abspath(f)) for f in (
    __file__, os.path.join(os.path.dirname(__file__), "__init__.py"), importlib.__file__)}


def message(old: str) -> str:
    """The DeprecationWarning's text for an old name (a key of ``MOVED`` or ``RENAMED``)."""
    if old in MOVED:
        return (f"{old} moved to {MOVED[old]} in texgraph 0.2: import {MOVED[old]} instead "
                "(the old name is an alias for one release)")
    return (f"{old} is {RENAMED[old]} since texgraph 0.2 (bakes and renders share it): use "
            f"{RENAMED[old]} instead (the old name is an alias for one release)")


def _bootstrap(frame: FrameType) -> bool:
    """A frame of importlib's frozen bootstrap, which ``warnings`` itself skips."""
    name = frame.f_code.co_filename
    return "importlib" in name and "_bootstrap" in name


def _stacklevel() -> int:
    """The ``warnings.warn`` stacklevel, for the function calling this one, of the first frame
    outside this module, ``texgraph/__init__.py`` and importlib: the code using the old name.
    Counted as ``warnings`` counts (it skips the bootstrap frames itself)."""
    level, frame = 1, sys._getframe(1)
    while frame.f_back is not None and (_bootstrap(frame) or os.path.normcase(
            os.path.abspath(frame.f_code.co_filename)) in _OWN_FILES):
        frame = frame.f_back
        level += not _bootstrap(frame)
    return level


def warn(old: str) -> None:
    """Issue the DeprecationWarning for ``old``, located at the code that used it."""
    warnings.warn(message(old), DeprecationWarning, stacklevel=_stacklevel())


class AliasLoader(importlib.abc.Loader):
    """Loads an old module name as the module that moved: ``create_module`` imports the new
    module, warns, and hands it over; the import system then records it under the old name."""

    def __init__(self, new: str) -> None:
        self.new = new
        self.real_spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.new)
        self.real_spec = module.__spec__
        warn(spec.name)
        return module

    def exec_module(self, module: ModuleType) -> None:
        # The import system set the alias's spec on the module it was given: the real module
        # keeps its own (reloads, pickling and ``python -m`` read it).
        module.__spec__ = self.real_spec


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old module names (``MOVED``) and nothing else."""

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, AliasLoader(MOVED[fullname]))


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedFinder())


def _probing() -> bool:
    """Whether the package ``__getattr__`` was called by the import system's ``from package
    import name`` probe (``hasattr``), which is followed by the real access."""
    try:
        frame = sys._getframe(3)  # _probing <- moved_attribute <- __getattr__ <- the caller
    except ValueError:  # called from outside any Python frame
        return False
    return _bootstrap(frame) and frame.f_code.co_name == "_handle_fromlist"


def moved_attribute(package: str, name: str) -> Any:
    """The value of ``package.name`` for an old name (``texgraph.engine``, the module that
    moved; ``texgraph.EvalStats``, the renamed object), with the DeprecationWarning; an
    AttributeError for any other name. Called by the package's ``__getattr__``."""
    old = f"{package}.{name}"
    if old in MOVED:
        return importlib.import_module(old)  # the alias loader warns, once per process
    if old in RENAMED:
        owner, _, attr = RENAMED[old].rpartition(".")
        if not _probing():
            warn(old)
        return getattr(sys.modules[owner], attr)
    raise AttributeError(f"module {package!r} has no attribute {name!r}")
