"""Modules that moved in texgraph 0.2, when the flat package was grouped into ``core`` (the
graph core) and ``images``. For one release, importing an old name raises an ImportError that
names the new one (``import texgraph.graph`` -> "texgraph.graph moved to texgraph.core.graph"),
and so does the attribute (``texgraph.engine``), instead of a bare ModuleNotFoundError.
"""

from __future__ import annotations

import importlib.abc
import sys

MOVED = {f"texgraph.{old}": f"texgraph.{new}" for old, new in (
    ("spec", "core.spec"), ("conditions", "core.conditions"), ("graph", "core.graph"),
    ("jsondata", "core.jsondata"), ("engine", "core.engine"), ("context", "core.context"),
    ("cache", "core.cache"), ("channels", "core.channels"), ("errors", "core.errors"),
    ("schema", "core.schema"), ("values", "core.values"), ("diagnostics", "core.diagnostics"),
    ("imageio", "images.imageio"), ("imagecodec", "images.imagecodec"),
    ("png16", "images.png16"), ("envmap", "images.envmap"),
    ("kernels.noise", "kernels.gradient_noise"))}


RENAMED = {"texgraph.EvalStats": "texgraph.Stats"}  # one stats type for bakes and renders


def message(old: str) -> str:
    return (f"{old} moved to {MOVED[old]} in texgraph 0.2: import {MOVED[old]} (the old "
            "name is refused rather than aliased so code is updated once)")


class MovedFinder(importlib.abc.MetaPathFinder):
    """Refuses the old module names with the pointer to the new one."""

    def find_spec(self, fullname, path, target=None):
        if fullname in MOVED:
            raise ModuleNotFoundError(message(fullname), name=fullname)
        return None


def install() -> None:
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedFinder())


def moved_attribute(package: str, name: str) -> AttributeError:
    """The error for ``package.name`` (e.g. ``texgraph.engine``)."""
    old = f"{package}.{name}"
    if old in MOVED:
        return AttributeError(message(old))
    if old in RENAMED:
        return AttributeError(f"{old} is {RENAMED[old]} since texgraph 0.2 (bake and render "
                              "share it)")
    return AttributeError(f"module {package!r} has no attribute {name!r}")
