"""Pieces the bake and render routers share: OpenAPI fragments, graph preparation, the
timed job on the work pool and the answer's stats headers and JSON body."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from fastapi.responses import Response

from texgraph.core.errors import Problem

from ..encode import dumps
from ..images import check_source, graph_sources
from ..limits import check_size
from ..models import ErrorResponse
from ..service import Service

_ERRORS = ((400, "malformed JSON body"),
           (413, "request body or embedded image too large (the limit is named)"),
           (422, "invalid request, graph or scene, or a limit exceeded; problems name the node "
                 "and field"),
           (503, "server busy (all workers and queue slots taken); retry"),
           (504, "the work exceeded the time budget timeout_s"))
ERRORS: dict[int | str, dict[str, Any]] = {
    status: {"model": ErrorResponse, "description": desc} for status, desc in _ERRORS}
BINARY = {"schema": {"type": "string", "format": "binary"}}


def body_schema(model: str) -> dict[str, Any]:
    """openapi_extra publishing ``model`` as the JSON request body (the body is read and
    parsed by the handler itself, so FastAPI does not add it on its own)."""
    return {"requestBody": {"required": True, "content": {"application/json": {
        "schema": {"$ref": f"#/components/schemas/{model}"}}}}}


def prepare_graph(svc: Service, data: dict, width: int, height: int):
    """Size limits, then the validated graph with its image sources checked."""
    check_size(width, height, svc.settings)
    graph = svc.load_graph(data)
    for nid, field, value in graph_sources(graph):
        check_source(value, nid, field, svc.settings)
    return graph


def round_stats(value: Any) -> Any:
    """Stats made JSON-safe: floats rounded to 1e-6, non-finite floats as null, numpy
    scalars and tuples as plain JSON values."""
    if isinstance(value, dict):
        return {str(k): round_stats(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [round_stats(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        value = value.item()
    if isinstance(value, float):
        return round(value, 6) if math.isfinite(value) else None
    return value


def run_job(svc: Service, compute: Callable[[], tuple[Any, Any]],
            encode: Callable[[Any], Any], seconds_key: str, work: int) -> tuple[Any, dict]:
    """``compute() -> (result, stats)`` then ``encode(result)``, on the work pool. Returns
    the payload and the JSON-safe stats: the engine's (a texgraph Stats), then the
    compute time (``seconds_key``), ``encode_seconds``, ``work_estimate`` and
    ``queue_seconds``."""

    def job():
        t0 = time.perf_counter()
        result, stats = compute()
        t1 = time.perf_counter()
        payload = encode(result)
        info = stats.to_dict()
        info.update({seconds_key: t1 - t0, "encode_seconds": time.perf_counter() - t1,
                     "work_estimate": work})
        return payload, info

    (payload, info), queued = svc.pool.run(job)
    info["queue_seconds"] = queued
    return payload, round_stats(info)


_STAT_HEADERS = (("X-Texgraph-Nodes-Evaluated", "nodes_evaluated"),
                 ("X-Texgraph-Nodes-Cached", "nodes_cached"),
                 ("X-Texgraph-Points-Shaded", "points_shaded"))


def stats_headers(info: dict) -> dict[str, str]:
    """The X-Texgraph-* headers of the stats the answer has (points_shaded: renders), and
    X-Texgraph-Warnings, how many warnings ``stats.warnings`` holds (0 included), so that
    image answers tell too (the JSON answer lists them)."""
    headers = {header: str(info[key]) for header, key in _STAT_HEADERS if key in info}
    headers["X-Texgraph-Warnings"] = str(len(info.get("warnings") or ()))
    return headers


def json_answer(req: Any, key: str, value: Any, info: dict, headers: dict[str, str],
                warnings: list[Problem]) -> Response:
    """``{width, height, time, <key>: value, stats, warnings}`` as compact ASCII JSON;
    ``warnings`` are the graph's (set params / inputs that have no effect) as problems
    naming node and field, for editors to show in place (their text is in stats.warnings
    too)."""
    return Response(dumps({"width": req.width, "height": req.height, "time": req.time,
                           key: value, "stats": info,
                           "warnings": [w.to_dict() for w in warnings]}),
                    media_type="application/json", headers=headers)
