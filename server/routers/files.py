"""The workspace's graph files (server/workspace.py): ``GET /api/files`` lists them,
``GET/PUT/DELETE /api/files/{path}`` read, save and delete one (ETag versions, 409 on a
conflict), ``PATCH /api/files/{path}`` renames it. Without a workspace (``--workspace``,
$TEXGRAPH_WORKSPACE) every call is 404."""

from __future__ import annotations

import json

from fastapi import APIRouter, Depends, Header, Request, Response

from texgraph.core.errors import Problem

from ..errors import ApiError
from ..models import ErrorResponse, FileList
from ..service import read_body, service
from ..workspace import Workspace

router = APIRouter(prefix="/api/files", tags=["files"])

_ERRORS = ((404, "no workspace, or no such file"),
           (409, "version conflict: the file changed since the If-Match version, or exists "
                 "(If-None-Match: *, a rename's target); the current ETag is in the header"),
           (413, "the body exceeds max_body_bytes"),
           (422, "an invalid file name (problems say why) or a body that is not a JSON "
                 "object"),
           (428, "the file exists: send If-Match with the ETag it was read with"))
ERRORS = {status: {"model": ErrorResponse, "description": d} for status, d in _ERRORS}
_GRAPH = {"application/json": {"schema": {"type": "object"}}}
IF_MATCH = Header(None, alias="If-Match", description="the ETag the edit was based on")
IF_NONE_MATCH = Header(None, alias="If-None-Match", description="*: only if the file is new")


def workspace(request: Request) -> Workspace:
    ws = service(request).workspace
    if ws is None:
        raise ApiError(404, "no workspace", Problem(None, None, (
            "this service has no workspace folder (texgraph serve --workspace DIR)")))
    return ws


@router.get("", response_model=FileList, summary="List the workspace's graph files",
            responses={404: ERRORS[404]})
def list_files(request: Request) -> dict:
    ws = workspace(request)
    return {"root": str(ws.root), "files": ws.list()}


@router.get("/{path:path}", summary="Read a graph file (its bytes as saved, and its ETag)",
            responses={200: {"content": _GRAPH, "description": "the file; ETag: its version"},
                       404: ERRORS[404], 422: ERRORS[422]})
def read_file(request: Request, path: str) -> Response:
    data, etag = workspace(request).read(path)
    return Response(data, media_type="application/json", headers={"ETag": etag})


@router.put("/{path:path}", status_code=200,
            summary="Save a graph file (atomic; If-Match: the version it was based on)",
            responses={200: {"description": "saved over the If-Match version"},
                       201: {"description": "created"},
                       **{k: ERRORS[k] for k in (404, 409, 413, 422, 428)}},
            openapi_extra={"requestBody": {"required": True, "content": _GRAPH}})
def save_file(request: Request, path: str, response: Response,
              body: bytes = Depends(read_body), if_match: str | None = IF_MATCH,
              if_none_match: str | None = IF_NONE_MATCH) -> dict:
    etag, created = workspace(request).write(path, body, if_match, if_none_match)
    response.headers["ETag"] = etag
    response.status_code = 201 if created else 200
    return {"path": path, "etag": etag, "created": created}


@router.delete("/{path:path}", status_code=204, summary="Delete a graph file (If-Match)",
               responses={**{k: ERRORS[k] for k in (404, 409, 422, 428)}})
def delete_file(request: Request, path: str, if_match: str | None = IF_MATCH) -> Response:
    workspace(request).delete(path, if_match)
    return Response(status_code=204)


@router.patch("/{path:path}", summary="Rename a graph file: body {\"rename_to\": PATH}",
              responses={**{k: ERRORS[k] for k in (404, 409, 413, 422, 428)}},
              openapi_extra={"requestBody": {"required": True, "content": {
                  "application/json": {"schema": {
                      "type": "object", "required": ["rename_to"],
                      "properties": {"rename_to": {"type": "string"}}}}}}})
def rename_file(request: Request, path: str, body: bytes = Depends(read_body),
                if_match: str | None = IF_MATCH) -> dict:
    try:
        to = json.loads(body).get("rename_to")
    except (ValueError, AttributeError):
        to = None
    if not isinstance(to, str):
        raise ApiError(422, "invalid request", Problem(None, "rename_to", (
            'the body is {"rename_to": "new/name.json"}')))
    etag = workspace(request).rename(path, to, if_match)
    return {"path": to, "etag": etag}
