"""The workspace's uploaded textures and meshes (server/assets.py): ``GET /api/assets``
lists them, ``PUT /api/assets/{name}`` uploads one (the file's bytes; If-Match /
If-None-Match as for graph files), ``GET`` reads and ``DELETE`` removes one. A graph or
scene names an asset ``assets/<name>``."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request, Response

from ..assets import SUFFIXES, kind_of, limit_of, workspace_name
from ..images import check_image_bytes
from ..meshes import store_of
from ..models import AssetList, AssetSaved
from ..service import read_limited, service
from ..workspace import Workspace, check_name
from .files import ERRORS, IF_MATCH, IF_NONE_MATCH, workspace
from .meshes import mesh_format

router = APIRouter(prefix="/api/assets", tags=["files"])


def assets(request: Request) -> Workspace:
    """The service's assets folder (404 without a workspace)."""
    workspace(request)
    return service(request).assets

_BINARY = {"schema": {"type": "string", "format": "binary"}}
_UPLOAD_ERRORS = {**{k: ERRORS[k] for k in (404, 409, 428)},
                  413: {"model": ERRORS[413]["model"], "description": (
                      "a texture over max_image_bytes / max_image_pixels, a mesh over "
                      "max_mesh_bytes / max_mesh_triangles")},
                  422: {"model": ERRORS[422]["model"], "description": (
                      "an invalid name (.png .jpg .jpeg .obj .glb .gltf .ply), or not a "
                      "readable image / mesh; problems say why")}}


async def read_asset_body(request: Request, path: str) -> bytes:
    """The body, refused with 413 as soon as it exceeds the limit of the name's kind."""
    check_name(path, SUFFIXES)
    return await read_limited(request, limit_of(path), f"{kind_of(path)} too large")


@router.get("", response_model=AssetList, summary="List the uploaded textures and meshes",
            responses={404: ERRORS[404]})
def list_assets(request: Request) -> dict:
    return {"files": [{**f, "name": workspace_name(f["path"]), "kind": kind_of(f["path"])}
                      for f in assets(request).list()]}


@router.get("/{path:path}", summary="Read an uploaded texture or mesh",
            responses={200: {"content": {"application/octet-stream": _BINARY}},
                       404: ERRORS[404], 422: ERRORS[422]})
def read_asset(request: Request, path: str) -> Response:
    data, etag = assets(request).read(path)
    return Response(data, media_type="application/octet-stream", headers={"ETag": etag})


@router.put("/{path:path}", response_model=AssetSaved,
            summary="Upload a texture or mesh into the workspace's assets/",
            responses={201: {"description": "created"}, **_UPLOAD_ERRORS},
            openapi_extra={"requestBody": {"required": True, "content": {
                "application/octet-stream": _BINARY}}})
def upload_asset(request: Request, path: str, response: Response,
                 body: bytes = Depends(read_asset_body), if_match: str | None = IF_MATCH,
                 if_none_match: str | None = IF_NONE_MATCH) -> dict:
    """Checked as its kind's other ways in are (limits, a readable image, a mesh that
    parses) before anything is written; then saved atomically. A mesh is also put in the
    mesh store: ``mesh.id`` is a scene source as ``name`` is."""
    svc = service(request)
    folder = assets(request)
    mesh = None
    if kind_of(path) == "texture":
        check_image_bytes(body, None, "body", svc.settings)
    else:
        mesh = store_of(request).upload(body, mesh_format(None, path, None),
                                        path.rsplit("/", 1)[-1],
                                        run=lambda job: svc.pool.run(job)[0])
    etag, created = folder.write(path, body, if_match, if_none_match, same_ok=True)
    response.headers["ETag"] = etag
    response.status_code = 201 if created else 200
    return {"path": path, "name": workspace_name(path), "kind": kind_of(path), "etag": etag,
            "created": created, "mesh": mesh}


@router.delete("/{path:path}", status_code=204, summary="Delete an uploaded texture or mesh",
               responses={k: ERRORS[k] for k in (404, 409, 422, 428)})
def delete_asset(request: Request, path: str, if_match: str | None = IF_MATCH) -> Response:
    assets(request).delete(path, if_match)
    return Response(status_code=204)
