"""When a param or input has an effect: the declarative ``active_if`` conditions of node specs.

A ``ParamSpec`` / ``InputSpec`` may declare ``active_if``: a tuple of conditions
``(other_param, op, value)``, all of which must hold for it to change the node's result. It is
a statement about the kernel, not a hint: whenever one condition fails, every value of the
param (or input) gives the same outputs (tests/test_inert_params.py checks each declaration by
evaluation). Conditions only name params of the same node, never inputs (those are per-sample
fields), and a node's param values are the validated ones (defaults filled in).

``op`` is one of ``OPS``: ``==``, ``!=``, ``>``, ``>=``, ``<``, ``<=`` compare the other
param's value with ``value``; ``in`` tests membership in a tuple of values. Numeric ops need
a numeric param (float, int, seed) and a number; an enum param's values must be among its
choices. Only conjunctions are expressible: an "a or b" dependency is left undeclared.

``warning`` words the ``Problem`` for a set value that has no effect, e.g. ``node 'n':
params.speed: speed = 1 has no effect unless dims is '4d' (dims is '3d')``;
``texgraph.core.graph.node_warnings`` finds them (``Graph.warnings``). ``describe`` gives the JSON
form (``/api/nodes``), ``text`` the prose form (docs, messages). Pure Python: no numpy.
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Callable, Iterable
from typing import Any

from texgraph.core.errors import Problem

Condition = tuple[str, str, Any]

OPS: dict[str, Callable[[Any, Any], bool]] = {
    "==": operator.eq, "!=": operator.ne, ">": operator.gt, ">=": operator.ge,
    "<": operator.lt, "<=": operator.le, "in": lambda a, b: a in b,
}
_NUMERIC_KINDS = ("float", "int", "seed")
_WORDS = {"==": "is", "!=": "is not", "in": "is one of"}


def check(owner: str, name: str, conditions: tuple, params: dict[str, Any]) -> None:
    """Refuse a malformed ``active_if`` of param/input ``name`` of node type ``owner``;
    ``params`` maps the node's param names to their ParamSpecs. Raises ValueError."""
    where = f"node type {owner!r}: {name!r} active_if"
    if not isinstance(conditions, tuple):
        raise ValueError(f"{where} must be a tuple of (param, op, value) conditions")
    for cond in conditions:
        if not (isinstance(cond, tuple) and len(cond) == 3):
            raise ValueError(f"{where}: {cond!r} is not a (param, op, value) triple")
        other, op, value = cond
        spec = params.get(other)
        if spec is None:
            raise ValueError(f"{where}: no param {other!r} on this node")
        if other == name:
            raise ValueError(f"{where}: a param cannot depend on itself")
        if op not in OPS:
            raise ValueError(f"{where}: unknown op {op!r}; ops are {', '.join(OPS)}")
        values = value if op == "in" else (value,)
        if op == "in" and not (isinstance(value, tuple) and value):
            raise ValueError(f"{where}: 'in' needs a non-empty tuple of values")
        if op in ("<", "<=", ">", ">=") and spec.kind not in _NUMERIC_KINDS:
            raise ValueError(f"{where}: {op!r} needs a numeric param, {other!r} is {spec.kind}")
        for v in values:
            if spec.kind in _NUMERIC_KINDS and not _is_number(v):
                raise ValueError(f"{where}: {v!r} is not a number ({other!r} is {spec.kind})")
            if spec.kind == "enum" and v not in spec.choices:
                raise ValueError(f"{where}: {v!r} is not a choice of {other!r}")
            if spec.kind == "bool" and not isinstance(v, bool):
                raise ValueError(f"{where}: {v!r} is not true or false ({other!r} is bool)")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def holds(cond: Condition, params: dict[str, Any]) -> bool:
    other, op, value = cond
    return bool(OPS[op](params[other], value))


def failing(conditions: Iterable[Condition], params: dict[str, Any]) -> list[Condition]:
    """The conditions that do not hold for these (validated) param values."""
    return [c for c in conditions if not holds(c, params)]


def describe(conditions: Iterable[Condition]) -> list[dict[str, Any]]:
    """JSON form: ``[{"param", "op", "value"}]`` (the values of ``in`` as a list)."""
    return [{"param": p, "op": op, "value": list(v) if op == "in" else v}
            for p, op, v in conditions]


def show(value: Any) -> str:
    """A value as messages quote it: strings in quotes (long ones cut), numbers with %g,
    booleans and lists as JSON."""
    if isinstance(value, str):
        return repr(value if len(value) <= 40 else value[:37] + "...")
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (tuple, list)):
        return json.dumps(json.loads(json.dumps(value, default=str)))
    return str(value)


def text(cond: Condition) -> str:
    """``dims is '4d'``, ``octaves > 1``, ``op is one of 'add', 'subtract'``."""
    other, op, value = cond
    shown = ", ".join(show(v) for v in value) if op == "in" else show(value)
    return f"{other} {_WORDS.get(op, op)} {shown}"


def texts(conditions: Iterable[Condition]) -> str:
    return " and ".join(text(c) for c in conditions)


def warning(node_id: str, group: str, name: str, value: str, conditions: tuple,
            params: dict[str, Any]) -> Problem | None:
    """The warning for field ``group.name`` (shown as ``value``) when a condition fails, else
    None. The message names the field and its value, every condition, and the current value
    of each param whose condition fails."""
    bad = failing(conditions, params)
    if not bad:
        return None
    now = ", ".join(f"{other} is {show(params[other])}"
                    for other in dict.fromkeys(c[0] for c in bad))
    return Problem(node_id, f"{group}.{name}",
                   f"{name} = {value} has no effect unless {texts(conditions)} ({now})")
