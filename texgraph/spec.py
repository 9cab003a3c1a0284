"""Node declarations as data: ``NodeSpec``, ``InputSpec``, ``OutputSpec``, ``ParamSpec``.

This module imports nothing heavy. A node type is one ``NodeSpec`` plus a kernel adapter
``fn(ctx, inputs, params) -> dict[output name, array]``:

* ``inputs`` maps each declared input name to its per-sample array, already converted to the
  input's socket type: ``float`` -> (N,) float32, ``color`` -> (N, 3) float32 (linear RGB),
  ``vector`` -> (N, 3) float64. An input with ``default=None`` that is not connected arrives as
  ``None`` (e.g. ``p``, which then means "the context position").
* ``params`` maps every declared param to its validated value (defaults filled in).

Everything user-facing about a node (JSON Schema, ``/api/nodes``, ``texgraph nodes``, the docs'
node reference, the web controls) is generated from these declarations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from . import conditions

SOCKETS = ("float", "color", "vector")
PARAM_KINDS = ("float", "int", "bool", "enum", "color", "vector", "seed", "stops", "string",
               "stack")


@dataclass(frozen=True)
class ParamSpec:
    """A uniform constant of a node. ``kind`` is one of ``PARAM_KINDS``.

    ``min``/``max`` bound numbers (inclusive); ``choices`` list enum values; ``unit`` is free
    text shown to users ("uv", "degrees", "1/unit", "octaves"...). ``soft_max`` is the top of a
    UI slider where the hard ``max`` is much larger. ``active_if``: conditions
    ``(other_param, op, value)`` on the node's other params, all of which must hold for this
    param to have any effect (texgraph.conditions; checked by ``register``).
    """

    name: str
    kind: str
    default: Any
    doc: str
    min: float | None = None
    max: float | None = None
    soft_max: float | None = None
    unit: str = ""
    choices: tuple[str, ...] = ()
    active_if: tuple[tuple[str, str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in PARAM_KINDS:
            raise ValueError(f"param {self.name!r}: unknown kind {self.kind!r}")
        if self.kind == "enum" and self.default not in self.choices:
            raise ValueError(f"param {self.name!r}: default {self.default!r} not in choices")

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "kind": self.kind, "default": self.default,
                             "doc": self.doc}
        for key in ("min", "max", "soft_max"):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        if self.unit:
            d["unit"] = self.unit
        if self.choices:
            d["choices"] = list(self.choices)
        if self.active_if:
            d["active_if"] = conditions.describe(self.active_if)
        return d


@dataclass(frozen=True)
class InputSpec:
    """A per-sample field input. ``default`` is the literal used when unconnected
    (a float, or an RGB/vector triple), or None for "context-provided" (see module doc).
    ``active_if``: as for ``ParamSpec``, conditions on the node's params for the input to
    have any effect."""

    name: str
    socket: str
    default: Any
    doc: str
    active_if: tuple[tuple[str, str, Any], ...] = ()

    def describe(self) -> dict[str, Any]:
        d = {"name": self.name, "type": self.socket, "default": self.default, "doc": self.doc}
        if self.active_if:
            d["active_if"] = conditions.describe(self.active_if)
        return d


@dataclass(frozen=True)
class OutputSpec:
    name: str
    socket: str
    doc: str

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "type": self.socket, "doc": self.doc}


@dataclass(frozen=True)
class NodeSpec:
    """One node type. The first output is the default one (a link ``"id"`` means it).

    ``time_dependent(params) -> bool`` tells whether the result changes with context time
    for these params (time-independent nodes keep their cache across animation frames).
    ``differential_inputs`` names inputs the engine evaluates on the context stacked with
    two shifted copies (+du, +dv): the adapter receives (3N,...) arrays for them.
    ``cache_token(params)``, for nodes that read outside data (image files), returns a
    JSON-able value that changes when that data changes (e.g. the file's path, size and
    mtime); it joins the node's cache key.
    ``category`` groups nodes in listings.
    """

    type: str
    doc: str
    category: str
    inputs: tuple[InputSpec, ...]
    outputs: tuple[OutputSpec, ...]
    params: tuple[ParamSpec, ...]
    fn: Callable[..., dict] = field(repr=False, compare=False)
    time_dependent: Callable[[dict], bool] = field(default=lambda params: False, repr=False,
                                                   compare=False)
    differential_inputs: tuple[str, ...] = ()
    cache_token: Callable[[dict], object] | None = field(default=None, repr=False,
                                                         compare=False)

    def input(self, name: str) -> InputSpec | None:
        return next((i for i in self.inputs if i.name == name), None)

    def output(self, name: str) -> OutputSpec | None:
        return next((o for o in self.outputs if o.name == name), None)

    def param(self, name: str) -> ParamSpec | None:
        return next((p for p in self.params if p.name == name), None)

    def describe(self) -> dict[str, Any]:
        return {"type": self.type, "doc": self.doc, "category": self.category,
                "inputs": [i.describe() for i in self.inputs],
                "outputs": [o.describe() for o in self.outputs],
                "params": [p.describe() for p in self.params]}


def when(specs: tuple[ParamSpec, ...], *conds: tuple[str, str, Any], only=None, skip=()
         ) -> tuple[ParamSpec, ...]:
    """``specs`` with ``conds`` added to the ``active_if`` of each param named in ``only``
    (all when None) and not in ``skip``: shared param declarations made conditional."""
    return tuple(replace(p, active_if=p.active_if + conds)
                 if (only is None or p.name in only) and p.name not in skip else p
                 for p in specs)


REGISTRY: dict[str, NodeSpec] = {}


def register(spec: NodeSpec) -> NodeSpec:
    """Add a node type; refuses duplicate type names and malformed declarations (among them
    an ``active_if`` naming a param the node lacks, or an unknown op)."""
    if spec.type in REGISTRY:
        raise ValueError(f"node type {spec.type!r} is already registered")
    if not spec.outputs:
        raise ValueError(f"node type {spec.type!r} declares no outputs")
    names = [x.name for x in spec.inputs] + [x.name for x in spec.params]
    if len(set(names)) != len(names):
        raise ValueError(f"node type {spec.type!r}: input and param names must be unique")
    for s in list(spec.inputs) + list(spec.outputs):
        if s.socket not in SOCKETS:
            raise ValueError(f"node type {spec.type!r}: {s.name!r} has unknown socket {s.socket!r}")
    for d in spec.differential_inputs:
        if spec.input(d) is None:
            raise ValueError(f"node type {spec.type!r}: differential input {d!r} not declared")
    by_name = {p.name: p for p in spec.params}
    for x in spec.params + spec.inputs:
        if x.active_if:
            conditions.check(spec.type, x.name, x.active_if, by_name)
    REGISTRY[spec.type] = spec
    return spec
