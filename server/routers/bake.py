"""POST /api/bake: channels of a graph over a uv grid, as JSON (base64 PNGs), one PNG or .npy."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from texgraph import api
from texgraph.core.errors import Problem

from ..encode import channel_json, channel_png, entry_headers, npy_bytes
from ..errors import ApiError
from ..limits import check_graph
from ..models import BakeRequest, BakeResponse
from ..service import parse_body, read_body, service
from ._common import BINARY, ERRORS, body_schema, json_answer, prepare_graph, run_job, stats_headers

router = APIRouter(prefix="/api", tags=["evaluate"])


@router.post(
    "/bake", response_model=None, summary="Bake channels",
    responses={200: {"model": BakeResponse, "description": "json: every channel as base64 "
                     "PNG; png: one channel; npy: one channel as float32 .npy",
                     "content": {"image/png": BINARY, "application/x-npy": BINARY}},
               **ERRORS},
    openapi_extra=body_schema("BakeRequest"))
def bake(request: Request, body: bytes = Depends(read_body)) -> Response:
    """Channels are encoded as ``texgraph bake`` writes them: colour channels 8-bit sRGB,
    normal 8-bit (N+1)/2, height and shininess 16-bit linear with offset/scale, opacity and
    reflectivity 8-bit linear. ``node`` bakes one node output instead: colour 8-bit sRGB,
    float and vector 16-bit linear with offset/scale. ``npy`` gives the linear float32
    values."""
    svc = service(request)
    req = parse_body(body, BakeRequest)
    graph = prepare_graph(svc, req.graph, req.width, req.height)
    if req.node is not None and req.channels is not None:
        raise ApiError(422, "invalid request", Problem(None, "node", (
            "give either node (one node output) or channels, not both")))
    node = api.node_output(graph, req.node) if req.node is not None else None
    channels = list(dict.fromkeys(req.channels)) if req.channels is not None else None
    names = channels if channels is not None else list(graph.outputs)
    if node is not None:
        names = [f"{node[0].node}.{node[0].output}"]
    if req.format != "json" and len(names) != 1:
        raise ApiError(422, "invalid request", Problem(None, "channels", (
            f"format {req.format!r} returns one channel; {len(names)} requested "
            f"({', '.join(names) or 'none'})")))
    work = check_graph(graph, svc.settings, req.width * req.height, None if node else names,
                       root=node[0].node if node else None)
    socket = node[1] if node else None

    def compute():
        return api.bake(graph, req.width, req.height, req.time, None if node else names,
                        node=names[0] if node else None, engine=svc.engine, return_stats=True)

    def encode(images):
        if req.format == "json":
            return {ch: channel_json(ch, arr, socket) for ch, arr in images.items()}
        if req.format == "png":
            return channel_png(names[0], images[names[0]], socket)
        return npy_bytes(images[names[0]])

    payload, info = run_job(svc, compute, encode, "eval_seconds", work)
    headers = stats_headers(info)
    if req.format == "png":
        data, entry = payload
        return Response(data, media_type="image/png", headers={**headers,
                                                               **entry_headers(entry)})
    if req.format == "npy":
        return Response(payload, media_type="application/x-npy", headers=headers)
    return json_answer(req, "channels", payload, info, headers, graph.warnings)
