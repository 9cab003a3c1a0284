"""``GET /api/thumbnails/{path}``: a small preview of a workspace graph file, for the page's
file list. The default scene (a lit sphere) at ``size``² pixels, rendered once per version
of the file and size: the PNG is kept in ``<workspace>/.thumbs/`` under the file's ETag and
the size, so listing a workspace again renders nothing (``X-Texgraph-Thumbnail: cached``).
A file that is not a valid graph answers 422 with its problems (the file is not touched)."""

from __future__ import annotations

import json
import os

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from texgraph import api
from texgraph.core.errors import Problem

from ..encode import rgba8_png
from ..errors import ApiError
from ..limits import check_graph
from ..service import service
from ..workspace import atomic_write
from ._common import BINARY, ERRORS, prepare_graph, run_job
from .files import workspace
from .render import load_request_scene

router = APIRouter(prefix="/api/thumbnails", tags=["files"])
FOLDER, KEEP = ".thumbs", 512  # thumbnails kept (the oldest go first)


def _version(etag: str, size: int) -> str:
    """A thumbnail's name and ETag: the file's version and the size."""
    return f"{etag.strip(chr(34))}-{size}"


def _prune(folder) -> None:
    entries = sorted(folder.glob("*.png"), key=lambda p: p.stat().st_mtime)
    for p in entries[:max(0, len(entries) - KEEP)]:
        p.unlink(missing_ok=True)


@router.get("/{path:path}", response_model=None,
            summary="A workspace graph's thumbnail (PNG; rendered once per version)",
            responses={200: {"content": {"image/png": BINARY}},
                       304: {"description": "If-None-Match names this version"},
                       **{k: ERRORS[k] for k in (422, 503, 504)},
                       404: {"description": "no workspace, or no such file"}})
def thumbnail(request: Request, path: str,
              size: int = Query(96, ge=16, le=256, description="width and height, pixels")
              ) -> Response:
    svc = service(request)
    ws = workspace(request)
    version = _version(ws.etag(path), size)
    tag = f'"{version}"'
    if request.headers.get("if-none-match") == tag:
        return Response(status_code=304, headers={"ETag": tag})
    headers = {"ETag": tag, "Cache-Control": "no-cache"}
    folder = ws.top / FOLDER
    kept = folder / f"{version}.png"
    if kept.is_file():
        headers["X-Texgraph-Thumbnail"] = "cached"
        return Response(kept.read_bytes(), media_type="image/png", headers=headers)
    data, etag = ws.read(path)
    version = _version(etag, size)  # the bytes read name it (the file may have just changed)
    headers["ETag"], kept = f'"{version}"', folder / f"{version}.png"
    try:
        doc = json.loads(data)
    except (ValueError, UnicodeDecodeError) as e:
        raise ApiError(422, "invalid graph", Problem(None, "body", f"{path}: not JSON: {e}")
                       ) from None
    graph = prepare_graph(svc, doc, size, size)
    scene = load_request_scene(None, svc.settings.texture_root)
    work = check_graph(graph, svc.settings, size * size, None, render=True)
    png, _ = run_job(svc, lambda: api.render(graph, scene, size, size, 0.0, output="srgb8",
                                             engine=svc.engine, return_stats=True),
                     rgba8_png, "render_seconds", work)
    folder.mkdir(exist_ok=True)
    atomic_write(kept, png)
    if len(os.listdir(folder)) > KEEP:
        _prune(folder)
    headers["X-Texgraph-Thumbnail"] = "rendered"
    return Response(png, media_type="image/png", headers=headers)
