"""Node declarations as data: ``NodeSpec``, ``InputSpec``, ``OutputSpec``, ``ParamSpec``.

This module imports nothing heavy. A node type is one ``NodeSpec`` plus a kernel adapter
``fn(ctx, inputs, params) -> dict[output name, array]``:

* ``inputs`` maps each declared input name to its per-sample array, already converted to the
  input's socket type: ``float`` -> (N,) float32, ``color`` -> (N, 3) float32 (linear RGB),
  ``vector`` -> (N, 3) float64. An input with ``default=None`` that is not connected arrives as
  ``None`` (e.g. ``p``, which then means "the context position").
* ``params`` maps every declared param to its validated value (defaults filled in).
* extra inputs a node's ``expand`` hook made from its structured (``stack``) params arrive in
  ``inputs`` too, under the names the hook gave them (e.g. ``layers[0].input``).

Everything user-facing about a node (JSON Schema, ``/api/nodes``, ``texgraph nodes``, the docs'
node reference, the web controls) is generated from these declarations, and every fact the
engine, the graph validator and the service need about a particular node is declared here
too: the core and the service know no node or param by name. Those facts are:

* per param: ``advanced`` (folded away in editors), ``animates`` (makes the node
  time-dependent), ``limit`` (a service limit caps it), kind ``file`` (a reference to an
  outside file, which the service confines and the node's ``cache_token`` covers), ``entry``
  (the fields of each entry of a ``stack`` param);
* per node: ``time_dependent`` (derived from ``animates`` unless overridden),
  ``differential_inputs`` with their ``differential_step``, ``cache_token``, ``cost`` (work
  per sample, for the service's limits), ``expand`` (validates structured params and
  turns the links inside them into inputs) and ``uses_uv`` (reads the context's uv).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from texgraph.core import conditions

if TYPE_CHECKING:  # for the annotations only: this module imports nothing heavy
    import numpy as np

    from texgraph.core.context import EvalContext

Params = dict[str, Any]
"""A node's params: every declared param by name, validated, defaults filled in."""
Adapter = Callable[["EvalContext", "dict[str, np.ndarray | None]", Params],
                   "Mapping[str, np.ndarray]"]
"""A node's kernel adapter ``fn(ctx, inputs, params) -> {output name: array}`` (module doc)."""
Condition = tuple[str, str, Any]
"""``(other_param, op, value)``: one condition of an ``active_if`` (texgraph.core.conditions)."""

SOCKETS = ("float", "color", "vector")
PARAM_KINDS = ("float", "int", "bool", "enum", "color", "vector", "seed", "stops", "string",
               "file", "stack")
NUMERIC_KINDS = ("float", "int", "seed")


@dataclass(frozen=True)
class ParamSpec:
    """A uniform constant of a node. ``kind`` is one of ``PARAM_KINDS``.

    ``min``/``max`` bound numbers (inclusive); ``choices`` list enum values; ``unit`` is free
    text shown to users ("uv", "degrees", "1/unit", "octaves"...). ``soft_max`` is the top of a
    UI slider where the hard ``max`` is much larger. ``active_if``: conditions
    ``(other_param, op, value)`` on the node's other params, all of which must hold for this
    param to have any effect (texgraph.core.conditions; checked by ``register``).

    Kinds: ``string`` is free text; ``file`` is a reference to an outside file (an image): a
    ``data:`` URI or a path relative to the graph's folder. The service accepts it only as a
    data: URI within its limits or a name inside its texture folder, and a node with a file
    param must declare a ``cache_token`` (the file's identity joins the cache key).
    ``stack`` is a list of entries (objects) whose fields ``entry`` declares: an
    ``InputSpec`` for a field that holds a link or a literal of its socket (``default`` None:
    required), a ``ParamSpec`` for a constant; the node's ``expand`` hook validates them.

    ``advanced``: rarely changed, folded away by editors unless set. ``animates``: the node is
    time-dependent when this (numeric) param is non-zero and its ``active_if`` holds (the
    default ``NodeSpec.time_dependent``). ``limit``: the name of a service limit (a
    server setting such as ``max_octaves``) that caps this numeric param's value in requests.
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
    active_if: tuple[Condition, ...] = ()
    advanced: bool = False
    animates: bool = False
    limit: str = ""
    entry: tuple[InputSpec | ParamSpec, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in PARAM_KINDS:
            raise ValueError(f"param {self.name!r}: unknown kind {self.kind!r}")
        if self.kind == "enum" and self.default not in self.choices:
            raise ValueError(f"param {self.name!r}: default {self.default!r} not in choices")
        if self.animates and self.kind not in ("float", "int"):
            raise ValueError(f"param {self.name!r}: only a float or int param animates")
        if self.limit and (self.kind not in NUMERIC_KINDS or not self.limit.isidentifier()):
            raise ValueError(f"param {self.name!r}: a limit names a service limit and caps a "
                             "number")
        if (self.kind == "stack") != bool(self.entry):
            raise ValueError(f"param {self.name!r}: a stack param, and only a stack param, "
                             "declares its entry fields")
        names = [f.name for f in self.entry]
        if len(set(names)) != len(names) or any(
                not isinstance(f, (InputSpec, ParamSpec)) or
                (isinstance(f, ParamSpec) and f.kind == "stack") for f in self.entry):
            raise ValueError(f"param {self.name!r}: entry fields are inputs and non-stack "
                             "params with distinct names")

    def describe(self) -> dict[str, Any]:
        """The JSON form (``/api/nodes``): name, kind, default, doc, and the optional fields
        that are set (min, max, soft_max, unit, choices, active_if, advanced, animates,
        limit, entry)."""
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
        for key in ("advanced", "animates"):
            if getattr(self, key):
                d[key] = True
        if self.limit:
            d["limit"] = self.limit
        if self.entry:
            d["entry"] = {"inputs": [f.describe() for f in self.entry
                                     if isinstance(f, InputSpec)],
                          "params": [f.describe() for f in self.entry
                                     if isinstance(f, ParamSpec)]}
        return d


@dataclass(frozen=True)
class InputSpec:
    """A per-sample field input. ``socket`` is one of ``SOCKETS`` (``float``, ``color``:
    linear RGB, ``vector``). ``default`` is the literal used when unconnected
    (a float, or an RGB/vector triple), or None for "context-provided" (see module doc).
    ``active_if``: as for ``ParamSpec``, conditions on the node's params for the input to
    have any effect."""

    name: str
    socket: str
    default: Any
    doc: str
    active_if: tuple[Condition, ...] = ()

    def describe(self) -> dict[str, Any]:
        """The JSON form (``/api/nodes``): name, type (the socket), default, doc, active_if."""
        d: dict[str, Any] = {"name": self.name, "type": self.socket, "default": self.default,
                             "doc": self.doc}
        if self.active_if:
            d["active_if"] = conditions.describe(self.active_if)
        return d


@dataclass(frozen=True)
class OutputSpec:
    """One output of a node: its ``name``, ``socket`` (one of ``SOCKETS``: ``float`` (N,)
    float32, ``color`` (N, 3) float32 linear RGB, ``vector`` (N, 3) float64) and ``doc``."""

    name: str
    socket: str
    doc: str

    def describe(self) -> dict[str, Any]:
        """The JSON form (``/api/nodes``): name, type (the socket), doc."""
        return {"name": self.name, "type": self.socket, "doc": self.doc}


@dataclass(frozen=True)
class AnimatedBy:
    """The default ``NodeSpec.time_dependent``: true when a param declared ``animates`` is
    non-zero and every condition of its ``active_if`` holds (for validated params)."""

    params: tuple[ParamSpec, ...]

    def __call__(self, params: Params) -> bool:
        return any(p.animates and params[p.name] != 0
                   and not conditions.failing(p.active_if, params) for p in self.params)


def _unit_cost(params: Params) -> float:
    return 1.0


@dataclass(frozen=True)
class NodeSpec:
    """One node type. The first output is the default one (a link ``"id"`` means it).

    ``type`` is the name graphs use, ``doc`` one line for users, ``category`` groups nodes
    in listings. ``fn(ctx, inputs, params) -> {output name: array}`` is the kernel adapter
    (module doc): each output an (N,) float32 array for ``float``, (N, 3) float32 linear RGB
    for ``color``, (N, 3) float64 for ``vector``, N = ``ctx.n``.
    ``time_dependent(params) -> bool`` tells whether the result changes with context time
    for these params (time-independent nodes keep their cache across animation frames).
    Left None it is ``AnimatedBy(params)``, derived from the params declared ``animates``;
    a node whose rule that cannot express passes its own function (described as "custom").
    ``differential_inputs`` names inputs the engine evaluates on the context stacked with
    two shifted copies (+du, +dv): the adapter receives (3N,...) arrays for them.
    ``differential_step`` names the float param holding that shift in uv (its value goes to
    ``EvalContext.differential_stack``; 0 = the sample footprint); empty: always the
    footprint.
    ``cache_token(params)``, for nodes that read outside data (image files), returns a
    JSON-able value that changes when that data changes (e.g. the file's path, size and
    mtime); it joins the node's cache key.
    ``cost(params) -> float``: work per sample relative to a simple node (default 1), e.g.
    the octaves of a fractal; the service's work estimate sums it over the needed nodes.
    ``expand(node_id, params, resolve, problems) -> (params, refs)``, required with a
    ``stack`` param: validates the structured params. ``resolve(value, socket, field)``
    turns a link or literal into a reference of that socket (or appends a Problem and
    returns None); the hook appends Problems naming the node and field
    (``params.layers[0].mode``) and returns the params with the stacks normalised, and
    ``{name: (ref, socket)}``: extra inputs the adapter receives under those names,
    converted to those sockets (their errors name ``params.<name>``).
    ``uses_uv``: whether the kernel reads the context's uv coordinates (not only its uv
    footprint): True always; an input name: while that input is unconnected (it replaces
    the context's uv). The renderer tells which nodes see projected uv on a mesh without
    the footprint (``texgraph.api.render``).
    ``spatial``: ``point`` (the default) when each sample's result depends only on that
    sample's context (differential inputs included: the engine shifts the context itself);
    ``neighbours`` when the kernel reads other samples of the grid (a blur), ``global`` when
    it reads statistics of the whole image (an auto-level). Region and tiled bakes refuse
    graphs that need a non-``point`` node (texgraph.api.bake, ``region``).
    """

    type: str
    doc: str
    category: str
    inputs: tuple[InputSpec, ...]
    outputs: tuple[OutputSpec, ...]
    params: tuple[ParamSpec, ...]
    fn: Adapter = field(repr=False, compare=False)
    time_dependent: Callable[[Params], bool] | None = field(default=None, repr=False,
                                                            compare=False)
    differential_inputs: tuple[str, ...] = ()
    differential_step: str = ""
    cache_token: Callable[[Params], object] | None = field(default=None, repr=False,
                                                           compare=False)
    cost: Callable[[Params], float] = field(default=_unit_cost, repr=False, compare=False)
    expand: Callable[..., tuple[Params, dict[str, tuple[Any, str]]]] | None = field(
        default=None, repr=False, compare=False)
    uses_uv: bool | str = False
    spatial: str = "point"

    def __post_init__(self) -> None:
        if self.time_dependent is None:
            object.__setattr__(self, "time_dependent", AnimatedBy(self.params))

    def input(self, name: str) -> InputSpec | None:
        """The declared input ``name`` (None: no such input)."""
        return next((i for i in self.inputs if i.name == name), None)

    def output(self, name: str) -> OutputSpec | None:
        """The declared output ``name`` (None: no such output)."""
        return next((o for o in self.outputs if o.name == name), None)

    def param(self, name: str) -> ParamSpec | None:
        """The declared param ``name`` (None: no such param)."""
        return next((p for p in self.params if p.name == name), None)

    def describe(self) -> dict[str, Any]:
        """The JSON form (``/api/nodes``). Besides the declarations it says how the node
        depends on time (``"animates"``: through its params declared so, ``"custom"``: a
        rule of its own), its differential inputs and step param, and ``cost``: the work per
        sample at the default params."""
        d: dict[str, Any] = {"type": self.type, "doc": self.doc, "category": self.category,
             "inputs": [i.describe() for i in self.inputs],
             "outputs": [o.describe() for o in self.outputs],
             "params": [p.describe() for p in self.params],
             "time_dependent": "animates" if isinstance(self.time_dependent, AnimatedBy)
             else "custom",
             "cost": float(self.cost({p.name: p.default for p in self.params}))}
        if self.differential_inputs:
            d["differential_inputs"] = list(self.differential_inputs)
            if self.differential_step:
                d["differential_step"] = self.differential_step
        if self.uses_uv:
            d["uses_uv"] = self.uses_uv
        if self.spatial != "point":
            d["spatial"] = self.spatial
        return d

    def reads_uv(self, inputs: Mapping[str, object]) -> bool:
        """Whether a node of this type with these (connected or literal) ``inputs`` reads
        the context's uv (``uses_uv``)."""
        if isinstance(self.uses_uv, str):
            return inputs.get(self.uses_uv) is None
        return bool(self.uses_uv)


def when(specs: tuple[ParamSpec, ...], *conds: Condition, only: Collection[str] | None = None,
         skip: Collection[str] = ()) -> tuple[ParamSpec, ...]:
    """``specs`` with ``conds`` added to the ``active_if`` of each param named in ``only``
    (all when None) and not in ``skip``: shared param declarations made conditional."""
    return tuple(replace(p, active_if=p.active_if + conds)
                 if (only is None or p.name in only) and p.name not in skip else p
                 for p in specs)


REGISTRY: dict[str, NodeSpec] = {}
SPATIAL = ("point", "neighbours", "global")


def register(spec: NodeSpec) -> NodeSpec:
    """Add a node type; refuses duplicate type names and malformed declarations (among them
    an ``active_if`` naming a param the node lacks or an unknown op, a ``differential_step``
    that is no float param, a file param without a ``cache_token``, a stack param without
    an ``expand`` hook)."""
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
    if spec.spatial not in SPATIAL:
        raise ValueError(f"node type {spec.type!r}: spatial must be one of {SPATIAL}, got "
                         f"{spec.spatial!r}")
    if isinstance(spec.uses_uv, str) and spec.input(spec.uses_uv) is None:
        raise ValueError(f"node type {spec.type!r}: uses_uv names input {spec.uses_uv!r}, "
                         "which is not declared")
    for d in spec.differential_inputs:
        if spec.input(d) is None:
            raise ValueError(f"node type {spec.type!r}: differential input {d!r} not declared")
    where = f"node type {spec.type!r}"
    if spec.differential_step:
        step = spec.param(spec.differential_step)
        if step is None or step.kind != "float" or not spec.differential_inputs:
            raise ValueError(f"{where}: differential_step must name a float param of a node "
                             "with differential inputs")
    kinds = {p.kind for p in spec.params}
    if "file" in kinds and spec.cache_token is None:
        raise ValueError(f"{where}: a node with a file param declares a cache_token")
    if ("stack" in kinds) != (spec.expand is not None):
        raise ValueError(f"{where}: a node with a stack param, and only such a node, "
                         "declares an expand hook")
    for p in spec.params:
        for f in p.entry:
            if f.active_if or (isinstance(f, InputSpec) and f.socket not in SOCKETS):
                raise ValueError(f"{where}: entry field {p.name}.{f.name} has a condition or "
                                 "an unknown socket")
    by_name = {p.name: p for p in spec.params}
    for x in spec.params + spec.inputs:
        if x.active_if:
            conditions.check(spec.type, x.name, x.active_if, by_name)
    REGISTRY[spec.type] = spec
    return spec
