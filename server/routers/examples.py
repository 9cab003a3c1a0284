"""GET /api/examples and GET /api/examples/{name}: the example graphs."""

from __future__ import annotations

from fastapi import APIRouter, Path, Request

from texgraph.core.errors import Problem

from ..errors import ApiError
from ..models import ErrorResponse, ExampleList
from ..service import service

router = APIRouter(prefix="/api/examples", tags=["examples"])


@router.get("", response_model=ExampleList, summary="List the examples")
async def list_examples(request: Request) -> dict:
    svc = service(request)
    return {"examples": [{"name": name, "title": svc.example_title(name),
                          "description": str(data.get("description", ""))}
                         for name, data in svc.examples.items()]}


@router.get("/{name}", summary="One example graph",
            responses={200: {"description": "a texgraph/1 graph",
                             "content": {"application/json": {"schema": {
                                 "$ref": "#/components/schemas/TexGraph"}}}},
                       404: {"model": ErrorResponse, "description": "no such example"},
                       422: {"model": ErrorResponse, "description": "invalid name"}})
async def get_example(request: Request,
                      name: str = Path(max_length=200, examples=["marble"])) -> dict:
    svc = service(request)
    if name not in svc.examples:
        raise ApiError(404, "no such example", Problem(None, "name", (
            f"no example named {name!r}; examples are {', '.join(svc.examples) or 'none'}")))
    return svc.examples[name]
