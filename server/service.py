"""The state one app shares across requests, and request-body parsing.

``Service`` holds the settings, the one texgraph.Engine (its byte-bounded LRU is shared, so
an editor resending a graph with one param changed re-evaluates only that node and its
downstream), the work pool and the warm-up. Routers reach it with ``service(request)``.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any, TypeVar

from fastapi import Request
from pydantic import BaseModel, ValidationError

import texgraph
from texgraph.core.engine import Engine
from texgraph.core.errors import GraphError, Problem
from texgraph.core.graph import parse_json
from texgraph.resources import example_graphs

from .assets import assets_of
from .errors import ApiError, field_path, pydantic_problems
from .limits import check_declared_limits, check_raw_graph
from .settings import Settings
from .work import Warmup, WorkPool
from .workspace import Workspace, sweep

M = TypeVar("M", bound=BaseModel)


class Service:
    def __init__(self, settings: Settings):
        check_declared_limits(settings)  # every limit a param declares is a setting
        self.settings = settings
        self.engine = Engine(cache_bytes=settings.cache_bytes)
        self.pool = WorkPool(settings.max_concurrent, settings.max_queue, settings.timeout_s,
                             settings.max_per_client)
        self.warmup = Warmup(helper=settings.warmup_helper)
        self.workspace = Workspace(settings.workspace) if settings.workspace else None
        self.assets = assets_of(self.workspace) if self.workspace else None  # its assets/
        if self.workspace is not None:
            sweep(self.workspace.top)  # the temporary files of saves a crash cut short

    # -- examples ----------------------------------------------------------------------
    @cached_property
    def examples(self) -> dict[str, dict[str, Any]]:
        """name (file stem) -> graph data, for every valid examples/*.json (read once)."""
        return example_graphs(self.settings.examples_dir)

    def example_title(self, name: str) -> str:
        data = self.examples[name]
        title = data.get("name")
        return title if isinstance(title, str) and title.strip() else name.replace("_", " ")

    # -- requests ----------------------------------------------------------------------
    def load_graph(self, data: Any):
        """A validated texgraph Graph from request data (GraphError -> 422 via handlers).
        Image file names resolve against the texture folder (or nowhere)."""
        check_raw_graph(data, self.settings)
        try:
            return texgraph.load(data, base_dir=self.settings.texture_root,
                                 max_nodes=self.settings.max_nodes)
        except GraphError as e:
            raise GraphError([_in_graph(p) for p in e.problems]) from None


def _in_graph(p: Problem) -> Problem:
    """Top-level graph fields are reported as ``graph.<field>`` in a request."""
    if p.node is None and p.field and not p.field.startswith("graph."):
        return Problem(None, f"graph.{p.field}", p.message)
    if p.node is None and p.field is None:
        return Problem(None, "graph", p.message)
    return p


def service(request: Request) -> Service:
    return request.app.state.service


async def read_body(request: Request) -> bytes:
    """The raw body, refused with 413 as soon as it is known to exceed max_body_bytes:
    from Content-Length before reading, and while streaming (chunked bodies)."""
    return await read_limited(request, "max_body_bytes", "request body too large")


async def read_limited(request: Request, setting: str, error: str) -> bytes:
    """The raw body, refused with 413 (``error``) as soon as it is known to exceed the
    setting named ``setting`` (bytes)."""
    limit = getattr(service(request).settings, setting)

    def _too_large(size: int, limit: int, at_least: bool = False) -> ApiError:
        more = "at least " if at_least else ""
        return ApiError(413, error, Problem(
            None, "body", f"{more}{size} bytes exceed the limit {setting} = {limit}"))

    declared = request.headers.get("content-length")
    if declared is not None:
        if not declared.strip().isdigit():
            raise ApiError(400, "invalid request", Problem(None, "Content-Length",
                                                           "not a byte count"))
        if int(declared) > limit:
            raise _too_large(int(declared), limit)
    size, chunks = 0, []
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise _too_large(size, limit, at_least=True)
        chunks.append(chunk)
    return b"".join(chunks)


def parse_body(body: bytes, model: type[M]) -> M:
    """JSON (NaN, Infinity and duplicate keys refused) validated by ``model``."""
    if not body.strip():
        raise ApiError(400, "malformed JSON", Problem(None, "body", "the request body is "
                                                                    "empty; send a JSON object"))
    try:
        data = parse_json(body)
    except GraphError as e:
        raise ApiError(400, "malformed JSON", [Problem(None, "body", p.message)
                                               for p in e.problems]) from None
    except ValueError as e:  # e.g. an integer literal with more digits than Python allows
        raise ApiError(400, "malformed JSON", Problem(None, "body", str(e))) from None
    if not isinstance(data, dict):
        raise ApiError(422, "invalid request", Problem(None, "body", "expected a JSON object"))
    bad = list(non_finite(data))
    if bad:
        raise ApiError(422, "invalid request", [_located(path, (
            "number out of range: must be finite (|x| < 1.8e308)")) for path in bad[:20]])
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ApiError(422, "invalid request", pydantic_problems(e.errors())) from None


def non_finite(value: Any, path: tuple = ()):
    """Paths of the float values that are not finite (a JSON literal like 1e400 parses to
    inf). Iterative, so deep nesting cannot overflow the stack."""
    stack = [(value, path)]
    while stack:
        v, p = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            yield p
        elif isinstance(v, dict):
            stack.extend((x, (*p, k)) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((x, (*p, i)) for i, x in enumerate(v))


def _located(path: tuple, message: str) -> Problem:
    """A problem at a request path; inside ``graph.nodes.<id>`` it names the node."""
    if len(path) >= 3 and path[:2] == ("graph", "nodes") and isinstance(path[2], str):
        return Problem(path[2], field_path(path[3:]) or None, message)
    return Problem(None, field_path(path), message)
