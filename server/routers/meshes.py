"""POST /api/meshes (upload a mesh, stored by the sha256 of its bytes) and GET /api/meshes
(the bundled and the uploaded meshes). The store and the scene sources: server/meshes.py."""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import Literal

from fastapi import APIRouter, Depends, Query, Request

from texgraph.core.errors import Problem

from ..errors import ApiError
from ..meshes import FORMATS, MIME, MIME_FORMATS, store_of
from ..models import ErrorResponse, MeshInfo, MeshList
from ..service import read_limited, service

router = APIRouter(prefix="/api/meshes", tags=["meshes"])

_BINARY = {"schema": {"type": "string", "format": "binary"}}
# Only octet-stream is published (generic clients, schemathesis, know how to send it); the
# model/* types are accepted too and described.
_BODY = {"requestBody": {"required": True, "content": {"application/octet-stream": _BINARY},
                         "description": "the mesh file's bytes; Content-Type "
                                        + ", ".join(MIME.values()) + " gives the format, as "
                                        "do ?format= and ?filename="}}
_ERRORS = ((400, "Content-Length is not a byte count"),
           (413, "the file exceeds max_mesh_bytes, its triangles max_mesh_triangles, or its "
                 "parsed arrays the store (mesh_store_bytes)"),
           (415, "Content-Type is not a mesh type and neither format nor filename tells it"),
           (422, "not a usable mesh (empty, unparseable, NaN vertices, indices out of range, "
                 "no triangles...), or bad query params; problems name the field"),
           (503, "server busy (all workers and queue slots taken); retry"),
           (504, "parsing exceeded the time budget timeout_s"))
ERRORS = {status: {"model": ErrorResponse, "description": d} for status, d in _ERRORS}


async def read_mesh_body(request: Request) -> bytes:
    """The raw body, refused with 413 as soon as it is known to exceed max_mesh_bytes (from
    Content-Length before reading, and while streaming)."""
    return await read_limited(request, "max_mesh_bytes", "mesh too large")


def mesh_format(fmt: str | None, filename: str | None, content_type: str | None) -> str:
    """The format: ``format``, else the filename's extension, else the Content-Type."""
    if fmt:
        return fmt
    suffix = PurePosixPath(filename).suffix.lower().lstrip(".") if filename else ""
    if suffix in FORMATS:
        return suffix
    ctype = (content_type or "").split(";")[0].strip().lower()
    if ctype in MIME_FORMATS:
        return MIME_FORMATS[ctype]
    kinds = ", ".join(MIME.values())
    if suffix:
        raise ApiError(422, "unknown mesh format", Problem(None, "filename", (
            f"unsupported extension '.{suffix}': use .obj, .glb, .gltf or .ply (or give "
            "?format=)")))
    if ctype and ctype != "application/octet-stream":
        raise ApiError(415, "unsupported media type", Problem(None, "Content-Type", (
            f"{ctype!r} is not a mesh type: send {kinds}, or give ?format=obj|glb|gltf|ply "
            "or ?filename=")))
    raise ApiError(422, "unknown mesh format", Problem(None, "format", (
        f"cannot tell the mesh format: send Content-Type {kinds}, or give "
        "?format=obj|glb|gltf|ply or a ?filename= with that extension")))


@router.post("", response_model=MeshInfo, summary="Upload a mesh", openapi_extra=_BODY,
             responses={200: {"description": "the stored mesh: its id is a scene geometry "
                                             "source, {'type': 'mesh', 'source': id}"},
                        **ERRORS})
def upload_mesh(
        request: Request,
        format: Literal["obj", "glb", "gltf", "ply"] | None = Query(
            None, description="the file's format (default: from filename, else Content-Type)"),
        filename: str | None = Query(None, min_length=1, max_length=255,
                                     description="the file's name, shown in messages; its "
                                                 "extension can give the format"),
        body: bytes = Depends(read_mesh_body)) -> dict:
    """Parsed once by the renderer's loader; the same bytes again answer the stored mesh
    (``cached``: true) without parsing. Stored in memory (LRU, mesh_store_bytes) until the
    service stops: a render naming an id no longer stored is a 422 asking to upload again."""
    svc = service(request)
    fmt = mesh_format(format, filename, request.headers.get("content-type"))
    name = PurePosixPath(filename.replace("\\", "/")).name if filename else None
    return store_of(request).upload(body, fmt, name or None,
                                    run=lambda job: svc.pool.run(job)[0])


@router.get("", response_model=MeshList, summary="List the meshes")
def list_meshes(request: Request) -> dict:
    """The bundled meshes (scene source 'bundled:<name>') and the uploads still stored
    (source 'sha256:<hex>')."""
    store = store_of(request)
    return {"bundled": store.bundled(), "uploaded": store.uploaded()}
