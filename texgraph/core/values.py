"""Checking and normalising param values and input literals against their declarations.

Each ``check_*`` returns the normalised value or raises ``ValueError`` with a message that
says what is wrong (the caller adds the node id and field name). ``string`` and ``file``
params are checked alike (a file reference is a string: a data: URI or a path; where it may
point is the image loader's and the service's business). A ``stack`` is checked as a list
here; its entries by the node's ``expand`` hook (they hold links).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import Any

from texgraph.core.spec import ParamSpec

MAX_STRING = 64 << 20  # a param string (e.g. an embedded data: URI) is at most 64 MiB
MAX_LIST = 100_000
SEED_MAX = 2**31 - 1


def is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def finite_number(x: Any, what: str = "a number") -> float:
    if not is_number(x):
        raise ValueError(f"expected {what}, got {describe(x)}")
    try:
        f = float(x)
    except OverflowError:
        raise ValueError(f"{x} is too large") from None
    if not math.isfinite(f):
        raise ValueError(f"must be finite, got {f}")
    return f


def describe(x: Any) -> str:
    if x is None:
        return "null"
    if isinstance(x, bool):
        return f"boolean {str(x).lower()}"
    if isinstance(x, str):
        s = x if len(x) <= 40 else x[:37] + "..."
        return f"string {s!r}"
    if isinstance(x, list):
        return f"a list of {len(x)}"
    if isinstance(x, dict):
        return "an object"
    if is_number(x):
        return repr(x)
    return f"{type(x).__name__} {x!r}"


def suggest(word: str, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options``, or ""."""
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def triple(x: Any, what: str) -> tuple[float, float, float]:
    if is_number(x):
        f = finite_number(x)
        return (f, f, f)
    if not isinstance(x, (list, tuple)) or len(x) != 3:
        raise ValueError(f"expected {what} (a number or a list of 3 numbers), got {describe(x)}")
    return tuple(finite_number(c, "a number in the list") for c in x)  # type: ignore[return-value]


def _bounded(spec: ParamSpec, f: float) -> float:
    if spec.min is not None and f < spec.min:
        raise ValueError(f"{f:g} is below the minimum {spec.min:g}")
    if spec.max is not None and f > spec.max:
        raise ValueError(f"{f:g} is above the maximum {spec.max:g}")
    return f


def check_param(spec: ParamSpec, value: Any) -> Any:
    kind = spec.kind
    if kind == "float":
        return _bounded(spec, finite_number(value))
    if kind in ("int", "seed"):
        f = finite_number(value, "an integer")
        if f != int(f):
            raise ValueError(f"expected an integer, got {f:g}")
        if kind == "seed" and not 0 <= f <= SEED_MAX:
            raise ValueError(f"seed must be between 0 and {SEED_MAX}, got {int(f)}")
        return int(_bounded(spec, f))
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {describe(value)}")
        return value
    if kind == "enum":
        if not isinstance(value, str) or value not in spec.choices:
            raise ValueError(f"expected one of {', '.join(spec.choices)}, got {describe(value)}")
        return value
    if kind in ("color", "vector"):
        t = triple(value, "a colour" if kind == "color" else "a vector")
        for c in t:
            _bounded(spec, c)
        return t
    if kind in ("string", "file"):
        if not isinstance(value, str):
            raise ValueError(f"expected a string, got {describe(value)}")
        if len(value) > MAX_STRING:
            raise ValueError(f"string is longer than {MAX_STRING} characters")
        if "\x00" in value:
            raise ValueError("string contains a NUL character")
        return value
    if kind == "stops":
        return check_stops(value)
    if kind == "stack":
        if not isinstance(value, list):
            raise ValueError(f"expected a list of layers, got {describe(value)}")
        if len(value) > MAX_LIST:
            raise ValueError(f"more than {MAX_LIST} layers")
        return value  # entries are checked by the node's expand hook (they hold links)
    raise ValueError(f"unsupported param kind {kind}")


def check_stops(value: Any) -> list[tuple[float, tuple[float, float, float]]]:
    """Colour-ramp stops: ``[[t, [r, g, b]], ...]`` with t in [0, 1]; returned sorted by t
    (stable, so equal positions keep their order and make a hard edge)."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"expected a non-empty list of [position, colour] stops, got "
                         f"{describe(value)}")
    if len(value) > 1024:
        raise ValueError("at most 1024 stops")
    out = []
    for k, stop in enumerate(value):
        if not isinstance(stop, list) or len(stop) != 2:
            raise ValueError(f"stop {k}: expected [position, colour], got {describe(stop)}")
        try:
            t = finite_number(stop[0], "a position")
            if not 0.0 <= t <= 1.0:
                raise ValueError(f"position {t:g} is outside [0, 1]")
            c = triple(stop[1], "a colour")
        except ValueError as e:
            raise ValueError(f"stop {k}: {e}") from None
        out.append((t, c))
    return sorted(out, key=lambda s: s[0])


def check_literal(socket: str, value: Any) -> Any:
    """An input literal: a number for float; a number (broadcast) or 3 numbers otherwise."""
    if socket == "float":
        return finite_number(value)
    return triple(value, "a colour" if socket == "color" else "a vector")
