"""POST /api/render: a Phong / Blinn-Phong preview of a graph on a scene."""

from __future__ import annotations

import base64

from fastapi import APIRouter, Depends, Request
from fastapi.responses import Response

from texgraph import api

from ..coarse import coarse_scene, coarse_size, placement, upsample
from ..encode import rgba8_png
from ..errors import ApiError, scene_problems
from ..images import check_source, scene_sources
from ..limits import check_graph
from ..meshes import scene_loader, store_of
from ..models import RenderRequest, RenderResponse
from ..service import parse_body, read_body, service
from ._common import BINARY, ERRORS, body_schema, json_answer, prepare_graph, run_job, stats_headers

router = APIRouter(prefix="/api", tags=["evaluate"])


def load_request_scene(data, textures):
    from texgraph.renderer import SceneError, load_scene

    try:
        return load_scene(data, base_dir=str(textures) if textures else None)
    except SceneError as e:  # load_scene's only refusal (pydantic errors are converted)
        raise ApiError(422, "invalid scene", scene_problems(e)) from None


@router.post(
    "/render", response_model=None, summary="Render a preview",
    responses={200: {"model": RenderResponse, "description": "png: the image (8-bit sRGB "
                     "RGBA); json: base64 PNG plus stats",
                     "content": {"image/png": BINARY}},
               **ERRORS},
    openapi_extra=body_schema("RenderRequest"))
def render(request: Request, body: bytes = Depends(read_body)) -> Response:
    """Only the visible surface points are evaluated, and only the channels the shading
    uses; stats report points_shaded, nodes_evaluated / nodes_cached and per-stage times.
    ``coarse`` f > 1: a coarse pass (server/coarse.py), ceil(W / f) x ceil(H / f) points
    answered as a W x H image, or (``upsample`` false) as that coarse grid; stats ``pass``
    ("coarse" / "full") and ``coarse`` (f); a coarse pass's also ``upsampled``,
    ``coarse_grid`` and ``coarse_offset`` (coarse.placement)."""
    svc = service(request)
    req = parse_body(body, RenderRequest)
    graph = prepare_graph(svc, req.graph, req.width, req.height)
    scene = load_request_scene(req.scene, svc.settings.texture_root)
    for field, value in scene_sources(scene):
        check_source(value, None, field, svc.settings)
    load_mesh = scene_loader(scene, store_of(request), svc.settings)  # checked here
    f = req.coarse
    cw, ch = coarse_size(req.width, req.height, f)  # (W, H) when f == 1
    work = check_graph(graph, svc.settings, cw * ch, None, render=True)
    repairs: list[str] = []

    def compute():
        meshed, warnings = load_mesh()  # the mesh's data, loaded (or stored) once
        repairs.extend(warnings)
        if f == 1:  # the full pass: an ordinary render
            return api.render(graph, meshed, req.width, req.height, req.time,
                              output="srgb8", engine=svc.engine, return_stats=True)
        image, stats = api.render(graph, coarse_scene(meshed, req.width, req.height, f), cw,
                                  ch, req.time, output="srgb8", engine=svc.engine,
                                  return_stats=True)
        return (upsample(image, req.width, req.height, f) if req.upsample else image), stats

    png, info = run_job(svc, compute, rgba8_png, "render_seconds", work)
    info.update({"pass": "full" if f == 1 else "coarse", "coarse": f})
    if f > 1:
        info.update(upsampled=req.upsample, **placement(req.width, req.height, f))
    if repairs:  # the mesh loader's repairs, told on every render as the renderer does
        info["warnings"] = list(dict.fromkeys([*repairs, *(info.get("warnings") or [])]))
    headers = stats_headers(info)
    headers.update({"X-Texgraph-Pass": info["pass"], "X-Texgraph-Coarse": str(f)})
    if f > 1:  # e.g. "171,171" and "0.5,0.5": what a PNG answer's client needs to place it
        headers.update({"X-Texgraph-Coarse-Grid": ",".join(map(str, info["coarse_grid"])),
                        "X-Texgraph-Coarse-Offset": ",".join(
                            f"{v:g}" for v in info["coarse_offset"])})
    if req.format == "png":
        return Response(png, media_type="image/png", headers=headers)
    return json_answer(req, "image", base64.b64encode(png).decode("ascii"), info, headers,
                       graph.warnings)
