"""texgraph: procedural-texture graphs evaluated into material channels.

>>> import texgraph
>>> g = texgraph.load("examples/marble.json")           # doctest: +SKIP
>>> maps = texgraph.bake(g, 256, 256)                    # doctest: +SKIP
>>> img = texgraph.render(g, output="srgb8")             # doctest: +SKIP
"""
# ruff: noqa: E402  (the kernel cache is configured before any kernel module is imported)

from .kernels import compile_cache as _compile_cache

CACHE_RULE = _compile_cache.configure()

# The declaration API first: plugin modules (texgraph.plugins) import it while the rest of the
# package is still being imported.
from .plugins import register_node
from .spec import InputSpec, NodeSpec, OutputSpec, ParamSpec

# isort: split
from . import noise
from .api import bake, evaluate, load, render
from .context import EvalContext, grid_context, points_context
from .engine import Engine, EvalStats
from .errors import EvaluationError, GraphError, Problem
from .graph import Graph

__all__ = ["bake", "evaluate", "load", "render", "noise", "EvalContext", "grid_context",
           "points_context", "Engine", "EvalStats", "EvaluationError", "GraphError", "Problem",
           "Graph", "NodeSpec", "InputSpec", "OutputSpec", "ParamSpec", "register_node"]
__version__ = "0.1.0"
