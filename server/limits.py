"""Per-request limits, checked before any work starts. Each refusal names the limit.

Param limits: a param whose declaration names a service limit (``ParamSpec.limit``, e.g. the
fractal octaves' ``max_octaves``) is refused above that setting, naming the node and param.
The limits know no node or param by name: the declarations say it.

Work estimate (``max_work``): samples x the sum of the weights of the nodes the request
needs. A node weighs its declared ``NodeSpec.cost`` (work per sample for its params: 1 for
most nodes, the octaves of a fractal one); nodes evaluated on a differential
(bump) context weigh 3x, since that context stacks three copies of the samples, and 3**k
behind k nested differential inputs (each stacks three copies of the one before). A render
counts the nodes behind the ``height`` channel as one level deeper (the renderer bumps with
differentials). Samples are width x height (a render shades at most that many points).

Memory estimate (``max_memory``): samples x the bytes of every needed node's outputs
(float 4, color 12, vector 24 per sample), with the same 3**level factor.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from texgraph import plugins
from texgraph.core.engine import channel_roots, cull
from texgraph.core.errors import Problem
from texgraph.core.graph import Graph, Link
from texgraph.core.spec import REGISTRY

from .errors import ApiError
from .settings import Settings


def _limit(field: str, message: str, node: str | None = None, status: int = 422) -> ApiError:
    return ApiError(status, "limit exceeded", Problem(node, field, message))


def check_size(width: int, height: int, s: Settings) -> None:
    for name, v in (("width", width), ("height", height)):
        if v > s.max_side:
            raise _limit(name, f"{name} {v} exceeds the limit max_side = {s.max_side}")
    if width * height > s.max_pixels:
        raise _limit("width", f"{width} x {height} = {width * height} pixels exceed the limit "
                              f"max_pixels = {s.max_pixels}")


def check_raw_graph(data: Any, s: Settings) -> None:
    """The node count of the raw graph, before validation (which would walk every node)."""
    nodes = data.get("nodes") if isinstance(data, dict) else None
    if isinstance(nodes, dict) and len(nodes) > s.max_nodes:
        raise _limit("graph.nodes", f"{len(nodes)} nodes exceed the limit max_nodes = "
                                    f"{s.max_nodes}")


def depths(graph: Graph) -> dict[str, int]:
    """Length of the longest chain of linked nodes ending at each node (a lone node: 1).
    One pass over the dependency order (the graph is acyclic: validated)."""
    depth: dict[str, int] = {}
    for nid in cull(graph, graph.nodes):
        depth[nid] = 1 + max((depth[r.node] for r in graph.nodes[nid].inputs.values()
                              if isinstance(r, Link)), default=0)
    return depth


def check_declared_limits(s: Settings) -> None:
    """Refuse (ValueError naming node type, param and limit) a param declaring a limit that
    is no numeric service setting: checked when the service starts, not per request. A
    plugin's node declaring one withdraws that plugin instead (texgraph.plugins.withdraw:
    reported by name, the service starts without its node types)."""
    declared = [(spec.type, p.name, p.limit) for spec in REGISTRY.values()
                for p in spec.params if p.limit]
    for ntype, name, limit in declared:  # a list: withdrawing a plugin edits the registry
        value = getattr(s, limit, None)
        if ntype in REGISTRY and (limit not in type(s).model_fields
                                  or not isinstance(value, (int, float))
                                  or isinstance(value, bool)):
            problem = (f"node type {ntype!r}: param {name!r} declares the limit {limit!r}, "
                       "which is not a service limit")
            owner = plugins.origin(ntype)
            if owner is None:
                raise ValueError(problem)
            plugins.withdraw(owner, problem)


def _levels(graph: Graph, roots: Iterable[tuple[str, int]]) -> dict[str, set[int]]:
    """The differential nesting levels each needed node is evaluated at: 0 on the request's
    samples, one more across each differential input (that context stacks 3 copies of the
    samples, and a differential input upstream of another stacks 3 of those: 3**level).
    Iterative; at most nodes x max_depth (node, level) pairs."""
    levels: dict[str, set[int]] = {}
    stack = list(roots)
    while stack:
        nid, level = stack.pop()
        seen = levels.setdefault(nid, set())
        if level in seen:
            continue
        seen.add(level)
        node = graph.nodes[nid]
        diff = node.spec.differential_inputs
        stack.extend((r.node, level + 1 if name in diff else level)
                     for name, r in node.inputs.items() if isinstance(r, Link))
    return levels


SOCKET_BYTES = {"float": 4, "color": 12, "vector": 24}


def estimates(graph: Graph, samples: int, channels: Iterable[str] | None,
              render: bool = False, root: str | None = None) -> tuple[int, int]:
    """(work units, bytes) of evaluating ``channels`` (or, given ``root``, that node's
    outputs) on ``samples`` points (see module doc). The bytes are every needed node's
    outputs on its (differential) contexts: an upper bound of one evaluation's peak (the
    engine drops results after their last consumer)."""
    wanted = list(graph.outputs) if channels is None else list(channels)
    # a render bumps with the height on the differential stack
    roots = [(root, 0)] if root is not None else [
        (ref.node, 1 if render and ch == "height" else 0)
        for ch, ref in channel_roots(graph, wanted).items() if isinstance(ref, Link)]
    weight = total = 0.0
    for nid, levels in _levels(graph, roots).items():
        node = graph.nodes[nid]
        copies = sum(3.0 ** level for level in levels)
        weight += float(node.spec.cost(node.params)) * copies
        total += sum(SOCKET_BYTES[o.socket] for o in node.spec.outputs) * copies
    return int(samples * weight), int(samples * total)


def check_graph(graph: Graph, s: Settings, samples: int, channels: Iterable[str] | None,
                render: bool = False, root: str | None = None) -> int:
    """Param limits (declared ones, e.g. max_octaves), depth, work and memory limits;
    returns the work estimate. (The node count was checked on the raw graph:
    check_raw_graph.)"""
    for nid, node in graph.nodes.items():
        for p in node.spec.params:
            cap = getattr(s, p.limit) if p.limit else None
            if cap is not None and node.params[p.name] > cap:
                raise _limit(f"params.{p.name}", f"{node.params[p.name]:g} {p.unit or p.name} "
                             f"exceed the limit {p.limit} = {cap}", node=nid)
    depth = depths(graph)
    if depth:
        deepest = max(graph.nodes, key=depth.__getitem__)  # ties: the first in the graph
        if depth[deepest] > s.max_depth:
            raise _limit("inputs", f"a chain of {depth[deepest]} linked nodes ends here; the "
                                   f"limit max_depth is {s.max_depth}", node=deepest)
    work, memory = estimates(graph, samples, channels, render, root)
    if work > s.max_work:
        raise _limit("work", f"estimated work {work} (samples x node weights) exceeds the "
                             f"limit max_work = {s.max_work}; use a smaller size or graph")
    if memory > s.max_memory:
        raise _limit("memory", f"estimated memory {memory} bytes (samples x node output "
                               f"bytes) exceeds the limit max_memory = {s.max_memory}; use a "
                               f"smaller size or graph")
    return work
