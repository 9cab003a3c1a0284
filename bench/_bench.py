"""Helpers shared by the bench/ scripts (imported with bench/ on sys.path, as a script's
own folder is).

* ``threads(n)``: TEXGRAPH_THREADS set to n inside the block (nothing when n is falsy).
* ``edit_target(graph, ...)``: the float param a slider would move on every request.
* ``windows_rate(times, t0, seconds)``: requests/s as the median over equal time windows.
"""

from __future__ import annotations

import contextlib
import os
import statistics

WINDOWS = 5


@contextlib.contextmanager
def threads(n):
    """TEXGRAPH_THREADS = n for the block (the kernels read it per call), then as it was."""
    if not n:
        yield
        return
    old = os.environ.get("TEXGRAPH_THREADS")
    os.environ["TEXGRAPH_THREADS"] = str(n)
    try:
        yield
    finally:
        if old is None:
            del os.environ["TEXGRAPH_THREADS"]
        else:
            os.environ["TEXGRAPH_THREADS"] = old


def _upstream_first(graph: dict, output: str):
    """Node ids: the node feeding ``output``, its inputs before the other nodes (each input
    chain followed first), then every other node; each once."""
    nodes = graph["nodes"]
    ref = graph.get("outputs", {}).get(output)
    queue = [ref.split(".")[0]] if isinstance(ref, str) else []
    queue += list(nodes)
    seen = set()
    while queue:
        nid = queue.pop(0)
        if nid in seen or nid not in nodes:
            continue
        seen.add(nid)
        yield nid
        queue[0:0] = [r.split(".")[0] for r in nodes[nid].get("inputs", {}).values()
                      if isinstance(r, str)]


def edit_target(graph: dict, rel_step: float, room: float, start: str | None = None,
                skip: tuple[str, ...] = ()) -> tuple[str, str, float, float] | None:
    """(node, float param, base value, step) to vary, as a slider does: the first bounded
    float param (its name not in ``skip``) whose base can grow by ``room`` steps of
    ``rel_step * max(|base|, 1)`` (tiny: a new value, the same look) within its maximum.
    Nodes in graph order, or upstream from the one feeding output ``start`` first. None
    when no node has such a param."""
    from texgraph.core.spec import REGISTRY

    nodes = graph["nodes"]
    for nid in (_upstream_first(graph, start) if start else nodes):
        for p in REGISTRY[nodes[nid]["type"]].params:
            if p.kind != "float" or p.min is None or p.max is None or p.name in skip:
                continue
            base = float(nodes[nid].get("params", {}).get(p.name, p.default))
            step = rel_step * max(abs(base), 1.0)
            if base + step * room <= p.max:
                return nid, p.name, base, step
    return None


def windows_rate(times, t0: float, seconds: float, windows: int = WINDOWS) -> float:
    """Median over ``windows`` equal windows of [t0, t0 + seconds) of the answers per second
    (``times``: when each answer arrived, perf_counter seconds)."""
    edges = [t0 + seconds * i / windows for i in range(windows + 1)]
    return statistics.median(sum(1 for t in times if a <= t < b) / (b - a)
                             for a, b in zip(edges, edges[1:], strict=False))
