"""Evaluating a graph: cull to the requested channels, order, evaluate each node over whole
arrays, memoise by content hash, assemble channels.

Cache keys are ``(node hash, context key)``; the node hash covers (type, params, the
hashes and outputs of its upstream nodes, literal inputs) and, only for time-dependent nodes
and their downstream, the context time, so static parts of an animated graph stay cached
across frames. After a one-param edit, only the edited node and its downstream recompute.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time as _time
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from texgraph.core import diagnostics
from texgraph.core.arrays import convert, literal_array, sanitize
from texgraph.core.cache import ResultCache
from texgraph.core.channels import CHANNELS
from texgraph.core.context import EvalContext
from texgraph.core.errors import EvaluationError, FieldError, GraphError, Problem
from texgraph.core.fileio import using_image_root
from texgraph.core.graph import Graph, Link, Literal, Ref
from texgraph.core.stats import Stats

Results = dict[str, dict[str, np.ndarray]]  # node id -> output name -> (N, ...) array


def channel_roots(graph: Graph, channels: Iterable[str]) -> dict[str, Ref]:
    """The reference each requested channel resolves to (``ambient`` follows ``diffuse``)."""
    out: dict[str, Ref] = {}
    for ch in channels:
        name = ch
        while name not in graph.outputs and isinstance(CHANNELS[name].default, str):
            name = CHANNELS[name].default  # type: ignore[assignment]
        out[ch] = graph.outputs.get(name) or Literal(CHANNELS[name].default)
    return out


def cull(graph: Graph, roots: Iterable[str]) -> list[str]:
    """The node ids reachable from ``roots`` in dependency order (inputs first). Iterative.

    Nodes only reachable through another node's differential input are included too (the
    evaluator evaluates those on the stacked context)."""
    order: list[str] = []
    seen: set[str] = set()
    for root in roots:
        if root in seen:
            continue
        stack = [(root, False)]
        while stack:
            nid, expanded = stack.pop()
            if expanded:
                order.append(nid)
                continue
            if nid in seen:
                continue
            seen.add(nid)
            stack.append((nid, True))
            for r in reversed(list(graph.nodes[nid].inputs.values())):
                if isinstance(r, Link) and r.node not in seen:
                    stack.append((r.node, False))
    return order


def uv_readers(graph: Graph, channels: Iterable[str]) -> list[str]:
    """The ids of the nodes the channels need that read the context's uv (their declared
    ``uses_uv``), in dependency order."""
    roots = [r.node for r in channel_roots(graph, channels).values() if isinstance(r, Link)]
    return [nid for nid in cull(graph, roots)
            if graph.nodes[nid].spec.reads_uv(graph.nodes[nid].inputs)]


@contextlib.contextmanager
def blame(node_id: str, node_type: str, field: str) -> Iterator[None]:
    """Turn a ValueError / TypeError raised inside into an EvaluationError naming the node
    and ``field`` (e.g. a socket conversion failing on ``inputs.t``)."""
    try:
        yield
    except GraphError:
        raise
    except (ValueError, TypeError) as e:
        raise EvaluationError(node_id, node_type, str(e), field) from e


def graph_warnings(graph: Graph, evaluation: Iterable[str] = ()) -> list[str]:
    """The warnings of one evaluation: the graph's own (``Graph.warnings``, set values that
    have no effect) as text, then those raised while evaluating; duplicates dropped."""
    return list(dict.fromkeys([*(str(w) for w in graph.warnings), *evaluation]))


class Engine:
    """Evaluates graphs with a cache of at most ``cache_bytes`` bytes of result arrays (512 MiB
    by default; safe across threads); the API functions share ``default_engine()``."""

    def __init__(self, cache_bytes: int = 512 << 20) -> None:
        self.cache: ResultCache = ResultCache(cache_bytes)

    # -- hashing -----------------------------------------------------------------------
    def node_hashes(self, graph: Graph, order: list[str], time: float) -> dict[str, str]:
        """Hash of each node in ``order`` (inputs first): its static ``Node.digest`` (type,
        params, literal inputs), its links with their upstream hashes, the time when it or
        an upstream node is time-dependent, and the spec's cache token (e.g. file mtime)."""
        hashes: dict[str, str] = {}
        timed: dict[str, bool] = {}
        for nid in order:
            node = graph.nodes[nid]
            spec = node.spec
            is_timed = bool(spec.time_dependent and spec.time_dependent(node.params))
            links = []
            for name, ref in sorted(node.inputs.items()):
                if isinstance(ref, Link):
                    is_timed |= timed[ref.node]
                    links.append((name, hashes[ref.node], ref.output))
            timed[nid] = is_timed
            token = spec.cache_token(node.params) if spec.cache_token else None
            payload = json.dumps([node.digest, links, time if is_timed else None, token],
                                 sort_keys=True, default=str)
            hashes[nid] = hashlib.blake2b(payload.encode(), digest_size=16).hexdigest()
        return hashes

    # -- evaluation --------------------------------------------------------------------
    def evaluate(self, graph: Graph, ctx: EvalContext, channels: Iterable[str] | None = None,
                 ) -> tuple[dict[str, np.ndarray], Stats]:
        """Channels as read-only float32 arrays ((N, 3) colour/vector, (N,) float), defaulted
        and clamped per texgraph.core.channels, plus stats. ``channels=None`` means the channels
        the graph sets. The arrays may be shared with the cache: copy before writing.
        Relative file params resolve in the graph's ``base_dir`` (texgraph.core.fileio)."""
        with using_image_root(graph.base_dir):
            return self._evaluate(graph, ctx, channels)

    def _evaluate(self, graph: Graph, ctx: EvalContext, channels: Iterable[str] | None
                  ) -> tuple[dict[str, np.ndarray], Stats]:
        t0 = _time.perf_counter()
        wanted = list(graph.outputs) if channels is None else list(channels)
        for ch in wanted:
            if ch not in CHANNELS:
                raise GraphError(Problem(None, f"channels.{ch}", "unknown channel; channels "
                                         "are " + ", ".join(CHANNELS)))
        roots = channel_roots(graph, wanted)
        stats = Stats()
        root_nodes = [r.node for r in roots.values() if isinstance(r, Link)]
        order = cull(graph, root_nodes)
        hashes = self.node_hashes(graph, order, ctx.time)
        # Assembled channels are cached too (read-only), so a light-only edit in a preview
        # costs a few dictionary look-ups instead of copies and clamps of every channel.
        keys = {ch: ("channel", ch, ctx.key, hashes[ref.node] + "." + ref.output
                     if isinstance(ref, Link) else repr(ref.value)) for ch, ref in roots.items()}
        out = {ch: hit["channel"] for ch, k in keys.items() if (hit := self.cache.get(k))}
        if len(out) == len(keys):
            stats.nodes_cached = len(self._needed(graph, root_nodes))
            stats.warnings = graph_warnings(graph)
            stats.seconds = _time.perf_counter() - t0
            return out, stats
        with diagnostics.collect() as warnings:
            results = self._run(graph, ctx, root_nodes, stats, order, hashes)
            channels_out = {}
            for ch, ref in roots.items():
                arr = self._channel(graph, ch, ref, results, ctx.n)
                self.cache.put(keys[ch], {"channel": arr}, (graph.name, "channel", ch,
                                                            ctx.lineage))
                channels_out[ch] = arr
        stats.warnings = graph_warnings(graph, warnings)
        stats.seconds = _time.perf_counter() - t0
        return channels_out, stats

    def evaluate_node(self, graph: Graph, node_id: str, ctx: EvalContext
                      ) -> tuple[dict[str, np.ndarray], Stats]:
        """All outputs of one node (and what it needs) on ``ctx``, not clamped to any
        channel's range (non-finite values are replaced, as for every node)."""
        t0 = _time.perf_counter()
        stats = Stats()
        with using_image_root(graph.base_dir), diagnostics.collect() as warnings:
            results = self._run(graph, ctx, [node_id], stats)
        stats.warnings = graph_warnings(graph, warnings)
        stats.seconds = _time.perf_counter() - t0
        return results[node_id], stats

    @staticmethod
    def _needed(graph: Graph, roots: list[str]) -> dict[str, set[str]]:
        """Nodes needed on this context, each with its direct links: reachable from roots
        without crossing a differential input (those are evaluated on the stacked context
        instead)."""
        needed: dict[str, set[str]] = {}
        stack = list(roots)
        while stack:
            nid = stack.pop()
            if nid not in needed:
                needed[nid] = Engine._direct_links(graph, nid)
                stack.extend(needed[nid])
        return needed

    def _run(self, graph: Graph, ctx: EvalContext, roots: list[str], stats: Stats,
             order: list[str] | None = None, hashes: dict[str, str] | None = None,
             skip: str | None = None) -> Results:
        """Evaluate ``roots`` and what they need on ``ctx``, through the cache; the node
        ``skip`` is not cached (a stack's tail rows of a node the caller caches as part of
        the whole stack)."""
        if order is None:
            order = cull(graph, roots)
        if hashes is None:
            hashes = self.node_hashes(graph, order, ctx.time)
        needed = self._needed(graph, roots)
        # Consumers left per node: an intermediate result is dropped from this evaluation as
        # soon as its last consumer has run, so peak memory is the live frontier of the graph
        # plus what the byte-bounded cache keeps, not every node's arrays at once.
        keep = set(roots)
        pending: dict[str, int] = {}
        for links in needed.values():
            for up in links:
                pending[up] = pending.get(up, 0) + 1
        results: Results = {}
        for nid in order:
            if nid not in needed:
                continue
            key = (hashes[nid], ctx.key)
            hit = self.cache.get(key)
            if hit is None:
                hit = self._stack_rows(graph, nid, ctx, hashes)
            head = self._head_hit(graph, nid, ctx, hashes) if hit is None else None
            if hit is not None:
                results[nid] = hit
                stats.nodes_cached += 1
                stats.cached.append(nid)
            elif head is not None and ctx.tail is not None:  # on the head: evaluate the tail
                tail = self._run(graph, ctx.tail, [nid], stats, hashes=hashes, skip=nid)
                results[nid] = {k: np.concatenate([head[k], tail[nid][k]]) for k in head}
                self._store(graph, nid, ctx, key, results[nid], nid != skip)
            else:
                results[nid] = self._eval_node(graph, nid, ctx, results, stats, hashes)
                self._store(graph, nid, ctx, key, results[nid], nid != skip)
            for up in needed[nid]:
                pending[up] -= 1
                if pending[up] == 0 and up not in keep:
                    results.pop(up, None)
        return results

    def _store(self, graph: Graph, nid: str, ctx: EvalContext, key: tuple[str, str],
               value: dict[str, np.ndarray], store: bool) -> None:
        if store:
            self.cache.put(key, value, (graph.name, nid, graph.nodes[nid].type, ctx.lineage))

    def _stack_rows(self, graph: Graph, nid: str, ctx: EvalContext, hashes: dict[str, str]
                    ) -> dict[str, np.ndarray] | None:
        """On a stack's tail: the tail's rows (views) of the node's cached outputs on the
        whole stack (the head-hit path caches a node's tail rows only that way)."""
        up = ctx.parent
        if up is None or up.head is None or graph.nodes[nid].spec.spatial == "global":
            return None
        whole = self.cache.get((hashes[nid], up.key))
        return None if whole is None else {k: v[up.head.n:] for k, v in whole.items()}

    def _head_hit(self, graph: Graph, nid: str, ctx: EvalContext, hashes: dict[str, str]
                  ) -> dict[str, np.ndarray] | None:
        """The node's cached outputs on the head of a differential stack ``ctx``, when the
        node may be evaluated on part of the samples (not ``global``)."""
        if ctx.head is None or ctx.tail is None or graph.nodes[nid].spec.spatial == "global":
            return None
        return self.cache.get((hashes[nid], ctx.head.key))

    @staticmethod
    def _direct_links(graph: Graph, nid: str) -> set[str]:
        """Upstream nodes read on the same context (not through a differential input)."""
        node = graph.nodes[nid]
        diff = node.spec.differential_inputs
        return {r.node for name, r in node.inputs.items()
                if isinstance(r, Link) and name not in diff}

    def _eval_node(self, graph: Graph, nid: str, ctx: EvalContext, results: Results,
                   stats: Stats, hashes: dict[str, str]) -> dict[str, np.ndarray]:
        node = graph.nodes[nid]
        spec = node.spec
        t0 = _time.perf_counter()
        inputs = self._node_inputs(graph, nid, ctx, results, stats, hashes)
        with diagnostics.current_node(nid):
            try:
                out = spec.fn(ctx, inputs, node.params)
            except (GraphError, EvaluationError):
                raise
            except (ValueError, OSError) as e:
                field = e.field if isinstance(e, FieldError) else None
                raise EvaluationError(nid, spec.type, str(e), field) from e
        checked: dict[str, np.ndarray] = {}
        for ospec in spec.outputs:
            arr = out.get(ospec.name)
            want = (ctx.n,) if ospec.socket == "float" else (ctx.n, 3)
            if arr is None or arr.shape != want:
                raise EvaluationError(nid, spec.type, "missing" if arr is None else
                                      f"shape {arr.shape}, expected {want}",
                                      f"outputs.{ospec.name}")
            arr = np.ascontiguousarray(arr, np.float64 if ospec.socket == "vector"
                                       else np.float32)
            arr, bad = sanitize(arr)
            if bad:
                with diagnostics.current_node(nid):
                    diagnostics.warn(f"output {ospec.name!r}: {bad} non-finite or huge values "
                                     "replaced")
            checked[ospec.name] = arr
        stats.nodes_evaluated += 1
        stats.evaluated.append(nid)
        stats.node_times[nid] = stats.node_times.get(nid, 0.0) + _time.perf_counter() - t0
        return checked

    def _node_inputs(self, graph: Graph, nid: str, ctx: EvalContext, results: Results,
                     stats: Stats, hashes: dict[str, str]) -> dict[str, np.ndarray | None]:
        """The adapter's ``inputs``: each declared input converted to its socket (None for
        an unconnected context-provided one), differential inputs on the context stacked
        with the spec's ``differential_step``, then the inputs the spec's ``expand`` hook
        made from structured params, in the sockets it gave. A conversion that fails raises
        an EvaluationError naming the input (``inputs.t``, ``params.layers[0].input``)."""
        node = graph.nodes[nid]
        spec = node.spec
        inputs: dict[str, np.ndarray | None] = {}
        diff_ctx = None
        for ispec in spec.inputs:
            ref = node.inputs.get(ispec.name)
            diff = ispec.name in spec.differential_inputs
            if diff and isinstance(ref, Link):
                if diff_ctx is None:  # the step the spec declares (0: the footprint)
                    step = node.params[spec.differential_step] if spec.differential_step else 0
                    diff_ctx = ctx.differential_stack(float(step))
                # Node hashes depend on the graph and the time only (not the context
                # key), and the stacked context keeps the time: reuse this run's hashes.
                source = self._run(graph, diff_ctx, [ref.node], stats, hashes=hashes)
                n = diff_ctx.n
            elif diff:
                value = ref.value if isinstance(ref, Literal) else ispec.default
                ref, source, n = Literal(value), {}, 3 * ctx.n
            elif ref is None and ispec.default is None:
                inputs[ispec.name] = None
                continue
            else:
                ref, source, n = ref or Literal(ispec.default), results, ctx.n
            with blame(nid, spec.type, f"inputs.{ispec.name}"):
                inputs[ispec.name] = self._input(graph, ref, ispec.socket, source, n)
        for name, socket in node.sockets.items():  # made by the spec's expand hook
            with blame(nid, spec.type, f"params.{name}"):
                inputs[name] = self._input(graph, node.inputs[name], socket, results, ctx.n)
        return inputs

    @staticmethod
    def _input(graph: Graph, ref: Ref, socket: str, results: Results, n: int) -> np.ndarray:
        if isinstance(ref, Literal):
            return literal_array(ref.value, socket, n)
        arr = results[ref.node][ref.output]
        return convert(arr, graph.socket_of(ref), socket)

    def _channel(self, graph: Graph, ch: str, ref: Ref, results: Results, n: int) -> np.ndarray:
        spec = CHANNELS[ch]
        if isinstance(ref, Literal):
            return self._literal_channel(ch, ref.value, n)
        arr = convert(results[ref.node][ref.output], graph.socket_of(ref), spec.socket)
        return _clamped(ch, arr)

    def _literal_channel(self, ch: str, value: float | Sequence[float], n: int) -> np.ndarray:
        """A literal channel: the first n rows of one read-only array per (channel, value),
        made again only when a larger n is asked for (with 1/8 spare rows). Why: a camera
        move is a new context every frame, and filling the constant channels of every
        visible point anew cost ~9 ms of a 512^2 frame of a constant material."""
        key = ("literal channel", ch, repr(value))
        hit = self.cache.get(key)
        if hit is None or hit["channel"].shape[0] < n:
            spec = CHANNELS[ch]
            hit = {"channel": _clamped(ch, literal_array(value, spec.socket, n + n // 8))}
            self.cache.put(key, hit, ("literal channel", ch))
        return hit["channel"][:n]


def _clamped(ch: str, arr: np.ndarray) -> np.ndarray:
    """A channel's values as float32, clamped to the channel's range: a new array, or for an
    unbounded channel the node's own array when it is float32 already (both are read-only
    wherever they are kept, so sharing is safe; the copy cost 2.5 ms of a 1024^2 bake)."""
    spec = CHANNELS[ch]
    if spec.lo is None and spec.hi is None:
        return np.ascontiguousarray(arr, np.float32)
    # one pass: clipping before or after the float32 rounding gives the same values
    # (rounding is monotonic and the bounds are float32 numbers)
    return np.clip(arr, spec.lo, spec.hi, out=np.empty(arr.shape, np.float32))


_default: Engine | None = None


def default_engine() -> Engine:
    """The engine the API functions use when not given one (made on first use)."""
    global _default
    if _default is None:
        _default = Engine()
    return _default
