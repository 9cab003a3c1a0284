"""The texgraph/1 graph: parsing, validation, and the plain-data ``Graph``.

A graph file is JSON (see docs/format.md)::

    {"texgraph": 1, "name": "...", "nodes": {id: {"type", "params", "inputs"}},
     "outputs": {channel: link-or-literal}}

``load`` turns a path, JSON text or dict into a validated ``Graph`` or raises ``GraphError``
listing every problem, each naming the node id and the param/input it is about. A graph that
loads may still carry ``warnings``: set values that have no effect (texgraph.core.conditions).
Links are ``"id"`` (the node's first output) or ``"id.output"``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from texgraph import nodes as _nodes  # noqa: F401  (registers every node type)
from texgraph.core import conditions
from texgraph.core.channels import CHANNELS
from texgraph.core.errors import GraphError, Problem
from texgraph.core.fileio import write_text_atomic
from texgraph.core.jsondata import nonfinite as _nonfinite
from texgraph.core.jsondata import parse_json
from texgraph.core.spec import REGISTRY, NodeSpec
from texgraph.core.values import check_literal, check_param, describe, suggest

FORMAT_VERSION = 1
TOP_LEVEL_KEYS = ("texgraph", "name", "description", "nodes", "outputs", "ui")
ID_PATTERN = re.compile(r"^[^\W\d][\w\-]{0,63}$")
MAX_NODES = 100_000


@dataclass(frozen=True)
class Link:
    node: str
    output: str

    def __str__(self) -> str:
        return f"{self.node}.{self.output}"


@dataclass(frozen=True)
class Literal:
    value: Any  # float or a 3-tuple


Ref = Link | Literal


@dataclass
class Node:
    """A validated node. Plain data, read-only once loaded: ``digest`` is computed once.

    ``inputs`` holds the connected or literal declared inputs (others take their default),
    then the references the spec's ``expand`` hook made from structured params (e.g.
    ``layers[0].mask``), whose sockets ``sockets`` gives."""

    id: str
    type: str
    params: dict[str, Any]  # every declared param, validated, defaults filled in
    inputs: dict[str, Ref]
    sockets: dict[str, str] = field(default_factory=dict)  # socket of each expanded input

    @property
    def spec(self) -> NodeSpec:
        return REGISTRY[self.type]

    @functools.cached_property
    def digest(self) -> str:
        """Hash of what identifies the node apart from its upstream nodes: type, params and
        literal inputs (the engine adds links, time and cache tokens per evaluation)."""
        literals = [(name, ref.value) for name, ref in sorted(self.inputs.items())
                    if isinstance(ref, Literal)]
        payload = json.dumps([self.type, self.params, literals], sort_keys=True, default=str)
        return hashlib.blake2b(payload.encode(), digest_size=16).hexdigest()


@dataclass
class Graph:
    """A validated graph. ``nodes``: node id -> ``Node`` (type, params with defaults
    filled in, inputs); ``outputs``: channel name -> ``Link`` or ``Literal``; ``base_dir``:
    the folder relative file params resolve in (the graph file's, or None); ``raw``: the
    texgraph/1 data as given. ``warnings``: Problems that do not stop it loading, one per set
    param or input that has no effect (its ``active_if`` does not hold), in node order."""

    name: str
    nodes: dict[str, Node]
    outputs: dict[str, Ref]
    base_dir: Path | None = None
    description: str = ""
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    warnings: list[Problem] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The graph as texgraph/1 plain data (as written by the user, not defaults-filled)."""
        data: dict[str, Any] = json.loads(json.dumps(self.raw))
        return data

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the graph as JSON, atomically (temporary file, then rename)."""
        write_text_atomic(Path(path), json.dumps(self.raw, indent=2) + "\n")

    def socket_of(self, link: Link) -> str:
        """The socket (``float``, ``color`` or ``vector``) of the node output ``link``."""
        return self.nodes[link.node].spec.output(link.output).socket  # type: ignore[union-attr]

    def _repr_html_(self) -> str:
        """Jupyter: preview, channel thumbnails and node table (texgraph.notebook)."""
        from texgraph import notebook

        return notebook.graph_html(self)

    def _repr_png_(self) -> bytes | None:
        """Jupyter: the preview render as PNG (texgraph.notebook)."""
        from texgraph import notebook

        return notebook.graph_png(self)


def load(source: str | os.PathLike[str] | dict[str, Any], *,
         base_dir: str | os.PathLike[str] | None = None, max_nodes: int = MAX_NODES) -> Graph:
    """A validated Graph from a file path, JSON text or a dict. Image paths are resolved
    against the graph file's folder (or ``base_dir``)."""
    if isinstance(source, dict):
        bad = _nonfinite(source)
        if bad:
            raise GraphError(bad)
        data = json.loads(json.dumps(source))  # a private deep copy
    elif isinstance(source, str) and source.lstrip().startswith("{"):
        data = parse_json(source)
    else:
        path = Path(source)
        try:
            text = path.read_bytes()
        except OSError as e:
            raise GraphError(Problem(None, None, f"cannot read graph file {str(path)!r}: "
                                                 f"{e.strerror}")) from None
        data = parse_json(text)
        if base_dir is None:
            base_dir = path.resolve().parent
    return validate(data, base_dir=Path(base_dir) if base_dir else None, max_nodes=max_nodes)


def parse_link(text: str, nodes: dict[str, Any]) -> tuple[Link | None, str | None]:
    """``"id"`` or ``"id.output"`` -> (Link, None) or (None, error message)."""
    node_id, _, out = text.partition(".")
    raw = nodes.get(node_id)
    if raw is None or not isinstance(raw, dict):
        return None, f"link to {text!r}: no node {node_id!r}{suggest(node_id, nodes)}"
    ntype = raw.get("type")
    spec = REGISTRY.get(ntype) if isinstance(ntype, str) else None
    if spec is None:
        return None, f"link to {text!r}: node {node_id!r} has an unknown type"
    if not out:
        return Link(node_id, spec.outputs[0].name), None
    if spec.output(out) is None:
        names = [o.name for o in spec.outputs]
        return None, (f"link to {text!r}: node {node_id!r} ({spec.type}) has no output "
                      f"{out!r}{suggest(out, names)}; outputs are {', '.join(names)}")
    return Link(node_id, out), None


CONVERSIONS = {("float", "color"), ("float", "vector"), ("color", "float")}


def convertible(src: str, dst: str) -> bool:
    """float -> color/vector broadcasts, color -> float takes luminance; nothing else."""
    return src == dst or (src, dst) in CONVERSIONS


def _ref(value: Any, socket: str, nodes: dict[str, Any], problems: list[Problem],
         node: str | None, fld: str) -> Ref | None:
    if isinstance(value, str):
        link, err = parse_link(value, nodes)
        if err or link is None:
            problems.append(Problem(node, fld, err or f"bad link {value!r}"))
            return None
        src = REGISTRY[nodes[link.node]["type"]].output(link.output).socket  # type: ignore[union-attr]
        if not convertible(src, socket):
            problems.append(Problem(node, fld, f"type mismatch: {value!r} is {src}, this "
                                               f"expects {socket} and there is no conversion"))
            return None
        return link
    try:
        return Literal(check_literal(socket, value))
    except ValueError as e:
        problems.append(Problem(node, fld, str(e)))
        return None


def _node(node_id: str, raw: Any, nodes: dict[str, Any], problems: list[Problem]
          ) -> Node | None:
    if not isinstance(raw, dict):
        problems.append(Problem(node_id, None, f"a node must be an object, got {describe(raw)}"))
        return None
    for key in raw:
        if key not in ("type", "params", "inputs", "doc", "label"):
            problems.append(Problem(node_id, key, "unknown node field"
                                    + suggest(key, ("type", "params", "inputs"))))
    for key in ("doc", "label"):
        if key in raw and not isinstance(raw[key], str):
            problems.append(Problem(node_id, key, f"expected a string, got {describe(raw[key])}"))
    ntype = raw.get("type")
    if not isinstance(ntype, str):
        problems.append(Problem(node_id, "type", f"missing or not a string ({describe(ntype)})"))
        return None
    spec = REGISTRY.get(ntype)
    if spec is None:
        problems.append(Problem(node_id, "type", f"unknown node type {ntype!r}"
                                + suggest(ntype, REGISTRY)))
        return None
    n_before = len(problems)
    params_raw, inputs_raw = raw.get("params", {}), raw.get("inputs", {})
    for name, val in (("params", params_raw), ("inputs", inputs_raw)):
        if not isinstance(val, dict):
            problems.append(Problem(node_id, name, f"expected an object, got {describe(val)}"))
    params_raw = params_raw if isinstance(params_raw, dict) else {}
    inputs_raw = inputs_raw if isinstance(inputs_raw, dict) else {}
    params: dict[str, Any] = {}
    inputs: dict[str, Ref] = {}
    for key in params_raw:
        if spec.param(key) is None:
            hint = " (that is an input: put it under \"inputs\")" if spec.input(key) else \
                suggest(key, [p.name for p in spec.params])
            problems.append(Problem(node_id, f"params.{key}", f"unknown param for {ntype}{hint}"))
    for p in spec.params:
        if p.name not in params_raw:
            params[p.name] = check_param(p, p.default)
            continue
        try:
            params[p.name] = check_param(p, params_raw[p.name])
        except ValueError as e:
            problems.append(Problem(node_id, f"params.{p.name}", str(e)))
    sockets: dict[str, str] = {}
    if spec.expand is not None:  # structured params: the node validates and expands them
        def resolve(value: Any, socket: str, fld: str) -> Ref | None:
            return _ref(value, socket, nodes, problems, node_id, fld)

        params, expanded = spec.expand(node_id, params, resolve, problems)
        for name, (ref, socket) in expanded.items():
            if spec.input(name) is not None or spec.param(name) is not None:
                raise ValueError(f"node type {ntype!r}: its expand hook made an input "
                                 f"{name!r}, a name the node declares")
            inputs[name], sockets[name] = ref, socket
    for key, val in inputs_raw.items():
        ispec = spec.input(key)
        if ispec is None:
            hint = " (that is a param: put it under \"params\")" if spec.param(key) else \
                suggest(key, [i.name for i in spec.inputs])
            problems.append(Problem(node_id, f"inputs.{key}", f"unknown input for {ntype}{hint}"))
            continue
        r = _ref(val, ispec.socket, nodes, problems, node_id, f"inputs.{key}")
        if r is not None:
            inputs[key] = r
    if len(problems) > n_before:
        return None
    return Node(node_id, ntype, params, inputs, sockets)


def find_cycle(deps: dict[str, list[str]]) -> list[str] | None:
    """A cycle as a list of ids (first == last), or None. Iterative, so deep graphs are fine.

    >>> find_cycle({"a": ["b"], "b": ["a"]})
    ['a', 'b', 'a']
    >>> find_cycle({"a": ["b"], "b": []}) is None
    True
    """
    state: dict[str, int] = {}
    for root in deps:
        if state.get(root):
            continue
        stack = [(root, iter(deps.get(root, ())))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
                continue
            s = state.get(nxt, 0)
            if s == 1:
                return path[path.index(nxt):] + [nxt]
            if s == 0:
                state[nxt] = 1
                stack.append((nxt, iter(deps.get(nxt, ()))))
                path.append(nxt)
    return None


def node_warnings(node: Node) -> list[Problem]:
    """Warnings for one validated node: each param whose value differs from its default, and
    each input that is linked or set to a non-default literal, while its ``active_if`` does
    not hold (texgraph.core.conditions). Editor-only fields play no part."""
    spec, params = node.spec, node.params
    out = []
    for p in spec.params:
        if p.active_if and params[p.name] != check_param(p, p.default):
            out.append(conditions.warning(node.id, "params", p.name,
                                          conditions.show(params[p.name]), p.active_if, params))
    for i in spec.inputs:
        ref = node.inputs.get(i.name)
        if not i.active_if or ref is None:
            continue
        if isinstance(ref, Literal):
            if i.default is not None and ref.value == check_literal(i.socket, i.default):
                continue
            shown = conditions.show(ref.value)
        else:
            shown = repr(str(ref))
        out.append(conditions.warning(node.id, "inputs", i.name, shown, i.active_if, params))
    return [w for w in out if w is not None]


def _ui_problems(ui: Any) -> list[Problem]:
    """``ui`` is editor-only data (node positions ``ui.nodes.<id>.x/y`` in canvas units, and
    whatever else an editor keeps): an object, kept verbatim in ``Graph.raw``, never read by
    the engine and never part of a node's digest, so moving a node re-evaluates nothing."""
    if not isinstance(ui, dict):
        return [Problem(None, "ui", f"expected an object (editor data), got {describe(ui)}")]
    nodes = ui.get("nodes", {})
    if not isinstance(nodes, dict):
        return [Problem(None, "ui.nodes", f"expected an object keyed by node id, got "
                                          f"{describe(nodes)}")]
    out = []
    for nid, pos in nodes.items():
        if not isinstance(pos, dict):
            out.append(Problem(None, f"ui.nodes.{nid}", "expected an object such as "
                               f"{{\"x\": 0, \"y\": 0}}, got {describe(pos)}"))
            continue
        for axis in ("x", "y"):
            v = pos.get(axis, 0)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                out.append(Problem(None, f"ui.nodes.{nid}.{axis}",
                                   f"expected a number, got {describe(v)}"))
    return out


def validate(data: Any, *, base_dir: Path | None = None, max_nodes: int = MAX_NODES) -> Graph:
    """Check texgraph/1 plain data; raise GraphError listing every problem found. The
    Graph's ``warnings`` list what loads but has no effect."""
    problems: list[Problem] = []
    if not isinstance(data, dict):
        raise GraphError(Problem(None, None,
                                 f"a graph must be a JSON object, got {describe(data)}"))
    version = data.get("texgraph")
    if "texgraph" not in data:
        problems.append(Problem(None, "texgraph", "missing format version (\"texgraph\": 1)"))
    elif version != FORMAT_VERSION or isinstance(version, bool):
        problems.append(Problem(None, "texgraph", f"unsupported format version "
                                f"{describe(version)}; this engine reads texgraph/1"))
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            problems.append(Problem(None, key, "unknown top-level field"
                                    + suggest(key, TOP_LEVEL_KEYS)))
    problems += _ui_problems(data.get("ui", {}))
    name = data.get("name", "untitled")
    for key, val in (("name", name), ("description", data.get("description", ""))):
        if not isinstance(val, str):
            problems.append(Problem(None, key, f"expected a string, got {describe(val)}"))
    raw_nodes = data.get("nodes", {})
    if not isinstance(raw_nodes, dict):
        problems.append(Problem(None, "nodes", f"expected an object keyed by node id, got "
                                               f"{describe(raw_nodes)}"))
        raw_nodes = {}
    if len(raw_nodes) > max_nodes:
        raise GraphError(Problem(None, "nodes", f"{len(raw_nodes)} nodes exceed the limit of "
                                                f"{max_nodes}"))
    nodes: dict[str, Node] = {}
    for node_id, raw in raw_nodes.items():
        if not isinstance(node_id, str) or not ID_PATTERN.fullmatch(node_id):
            problems.append(Problem(node_id, None, "invalid node id: use letters, digits, _ or "
                                    "- (starting with a letter or _), at most 64 characters, "
                                    "no '.'"))
            continue
        node = _node(node_id, raw, raw_nodes, problems)
        if node is not None:
            nodes[node_id] = node
    raw_outputs = data.get("outputs", {})
    if not isinstance(raw_outputs, dict):
        problems.append(Problem(None, "outputs", f"expected an object keyed by channel, got "
                                                 f"{describe(raw_outputs)}"))
        raw_outputs = {}
    outputs: dict[str, Ref] = {}
    for ch, val in raw_outputs.items():
        if ch not in CHANNELS:
            problems.append(Problem(None, f"outputs.{ch}", "unknown channel"
                                    + suggest(ch, CHANNELS) + "; channels are "
                                    + ", ".join(CHANNELS)))
            continue
        r = _ref(val, CHANNELS[ch].socket, raw_nodes, problems, None, f"outputs.{ch}")
        if r is not None:
            outputs[ch] = r
    if not problems:
        deps = {nid: [r.node for r in n.inputs.values() if isinstance(r, Link)]
                for nid, n in nodes.items()}
        cycle = find_cycle(deps)
        if cycle:
            problems.append(Problem(cycle[0], "inputs", "cycle: " + " -> ".join(cycle)))
    if problems:
        raise GraphError(problems)
    warnings = [w for node in nodes.values() for w in node_warnings(node)]
    return Graph(name, nodes, outputs, base_dir, data.get("description", ""), data, warnings)
