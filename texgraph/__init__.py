"""texgraph: procedural-texture graphs evaluated into material channels.

>>> import texgraph
>>> g = texgraph.load("examples/marble.json")           # doctest: +SKIP
>>> maps = texgraph.bake(g, 256, 256)                    # doctest: +SKIP
>>> img = texgraph.render(g, output="srgb8")             # doctest: +SKIP
"""
# ruff: noqa: E402  (the kernel cache is configured before any kernel module is imported)

import typing as _typing

from texgraph import _moved
from texgraph.kernels import compile_cache as _compile_cache

CACHE_RULE = _compile_cache.configure()
VECTOR_RULE = _compile_cache.configure_vectors()

# The declaration API first: plugin modules (texgraph.plugins) import it while the rest of the
# package is still being imported.
from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec
from texgraph.plugins import register_node

# isort: split
from texgraph import noise
from texgraph.api import bake, evaluate, load, render
from texgraph.core.context import EvalContext, grid_context, points_context
from texgraph.core.engine import Engine
from texgraph.core.errors import EvaluationError, GraphError, Problem
from texgraph.core.graph import Graph
from texgraph.core.stats import Stats

__all__ = ["bake", "evaluate", "load", "render", "noise", "EvalContext", "grid_context",
           "points_context", "Engine", "EvaluationError", "GraphError", "Problem",
           "Graph", "Stats", "NodeSpec", "InputSpec", "OutputSpec", "ParamSpec",
           "register_node"]
__version__ = "0.2.0"

_moved.install()


if not _typing.TYPE_CHECKING:  # hidden from type checkers, for which it would make any name valid
    def __getattr__(name: str) -> object:
        """The old names of 0.1 (``texgraph.EvalStats``, ``texgraph.graph``...), for one
        release, with a DeprecationWarning naming the new one (``texgraph/_moved.py``)."""
        return _moved.moved_attribute(__name__, name)
