"""Errors that name where the problem is: node id, param or input, and what is wrong."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Problem:
    """One problem found in a graph. ``node`` is the node id (None for top-level fields or
    channels), ``field`` the param/input/channel path (e.g. ``params.octaves``,
    ``inputs.t``, ``outputs.diffuse``), ``message`` what is wrong."""

    node: str | None
    field: str | None
    message: str

    def __str__(self) -> str:
        where = []
        if self.node is not None:
            where.append(f"node {self.node!r}")
        if self.field:
            where.append(self.field)
        return (": ".join(where) + ": " if where else "") + self.message

    def to_dict(self) -> dict[str, str | None]:
        """``{"node", "field", "message", "text"}`` (``text``: the one-line form)."""
        return {"node": self.node, "field": self.field, "message": self.message,
                "text": str(self)}


class GraphError(ValueError):
    """A graph (or scene) was rejected. ``problems`` lists every problem found."""

    def __init__(self, problems: list[Problem] | Problem) -> None:
        self.problems: list[Problem] = [problems] if isinstance(problems, Problem) \
            else list(problems)
        super().__init__("; ".join(str(p) for p in self.problems))

    def __reduce__(self) -> tuple[Any, ...]:  # pickled to Dask workers: rebuilt from problems
        return (type(self), (self.problems,))

    def to_dict(self) -> dict[str, Any]:
        """The service's 422 body: ``{"error": "invalid graph", "problems": [...]}``."""
        return {"error": "invalid graph", "problems": [p.to_dict() for p in self.problems]}


class EvaluationError(RuntimeError):
    """A node failed while evaluating. Names the node id, its type and, where the failure
    can be attributed to one, the param, input or output (``field``: ``params.source``,
    ``inputs.height``, ``outputs.value``), as ``node 'x' (image): params.source: ...``.
    ``message`` is what went wrong, without the location."""

    def __init__(self, node: str, node_type: str, message: str,
                 field: str | None = None) -> None:
        self.node: str = node
        self.node_type: str = node_type
        self.field: str | None = field
        self.message: str = message
        where = f"node {node!r} ({node_type}): " + (f"{field}: " if field else "")
        super().__init__(where + message)

    def __reduce__(self) -> tuple[Any, ...]:  # pickled to and from Dask workers
        return (type(self), (self.node, self.node_type, self.message, self.field))

    def problem(self) -> Problem:
        """The failure as a Problem (node, field, message)."""
        return Problem(self.node, self.field, self.message)


class FieldError(ValueError):
    """Raised by a node adapter for a failure caused by one of its params or inputs:
    ``field`` names it (``params.source``, ``inputs.height``); the engine passes it on in
    the EvaluationError it raises."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(message)
