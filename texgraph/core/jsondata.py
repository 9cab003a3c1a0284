"""Reading graph JSON strictly: duplicate keys, NaN / Infinity and bad text are refused as
``GraphError`` problems (re-exported by texgraph.core.graph, which uses both)."""

from __future__ import annotations

import json
import math
from typing import Any

from texgraph.core.errors import GraphError, Problem


def parse_json(text: str | bytes) -> Any:
    """JSON with duplicate keys rejected (naming the key) and NaN/Infinity refused."""

    def pairs(items):
        seen: dict[str, Any] = {}
        for k, v in items:
            if k in seen:
                raise GraphError(Problem(None, None, f"duplicate key {k!r} in a JSON object"))
            seen[k] = v
        return seen

    def bad_constant(name):
        raise GraphError(Problem(None, None, f"{name} is not allowed (numbers must be finite)"))

    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=bad_constant)
    except json.JSONDecodeError as e:
        raise GraphError(Problem(None, None, f"malformed JSON: {e.msg} at line {e.lineno} "
                                             f"column {e.colno}")) from None
    except RecursionError:
        raise GraphError(Problem(None, None, "JSON is nested too deeply")) from None
    except UnicodeDecodeError as e:
        raise GraphError(Problem(None, None, f"graph text is not valid UTF-8: {e}")) from None


def nonfinite(data: Any) -> list[Problem]:
    """NaN / Infinity anywhere in plain data, each named by node and field. Iterative."""
    problems = []
    stack: list[tuple[Any, tuple]] = [(data, ())]
    while stack:
        value, path = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            node = path[1] if len(path) > 1 and path[0] == "nodes" else None
            rest = path[2:] if node is not None else path
            fld = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in rest)
            problems.append(Problem(node, fld.replace(".[", "[") or None,
                                    f"{value} is not allowed (numbers must be finite)"))
        elif isinstance(value, dict):
            stack.extend((v, (*path, k)) for k, v in value.items())
        elif isinstance(value, (list, tuple)):
            stack.extend((v, (*path, k)) for k, v in enumerate(value))
    return problems
