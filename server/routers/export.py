"""POST /api/export: a graph as a .glb, or a zip of glTF / MaterialX / texture-set files."""

from __future__ import annotations

import json

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from texgraph.core.errors import Problem
from texgraph.export import MissingDependency, export_bytes

from ..errors import ApiError
from ..limits import check_graph
from ..models import ExportRequest
from ..service import parse_body, read_body, service
from ._common import BINARY, ERRORS, body_schema, prepare_graph, run_job, stats_headers

router = APIRouter(prefix="/api", tags=["evaluate"])


class _Report:
    """The export report as the stats run_job reads."""

    def __init__(self, report: dict):
        self.report = report

    def to_dict(self) -> dict:
        return dict(self.report)


@router.post(
    "/export", response_model=None, summary="Export glTF, MaterialX or a texture set",
    responses={200: {"description": "glb: model/gltf-binary; gltf / mtlx / textures: "
                     "application/zip. X-Texgraph-Export holds the report as JSON",
                     "content": {"model/gltf-binary": BINARY, "application/zip": BINARY}},
               **ERRORS},
    openapi_extra=body_schema("ExportRequest"))
def export(request: Request, body: bytes = Depends(read_body)) -> Response:
    """The same files as ``texgraph export``; the size limits of a bake apply to the
    texture size (size x size texels)."""

    svc = service(request)
    req = parse_body(body, ExportRequest)
    graph = prepare_graph(svc, req.graph, req.size, req.size)
    work = check_graph(graph, svc.settings, req.size * req.size, None)

    def compute():
        try:
            payload, media, name, report = export_bytes(
                graph, req.format, size=req.size, time=req.time, geometry=req.geometry,
                normal=req.normal, flavour=req.flavour, tileable=req.tileable)
        except MissingDependency as e:  # this installation lacks the format's package
            raise ApiError(422, "export format not available here",
                           Problem(None, "format", str(e))) from None
        return (payload, media, name), _Report(report)

    (payload, media, name), info = run_job(svc, compute, lambda r: r, "export_seconds", work)
    headers = stats_headers(info)
    headers["Content-Disposition"] = f'attachment; filename="{name}"'
    headers["X-Texgraph-Export"] = json.dumps(
        {k: info[k] for k in ("format", "size", "tileable", "alpha_mode", "seconds")
         if k in info}, separators=(",", ":"))
    return Response(payload, media_type=media, headers=headers)
