"""Error responses: every refusal is JSON ``{"error": ..., "problems": [...]}``.

Each problem is ``{"node", "field", "message", "text"}`` (texgraph.core.errors.Problem.to_dict):
``node`` is the graph node id (or None), ``field`` the path inside the node or request
(``params.octaves``, ``inputs.t``, ``width``, ``scene.lights[0].intensity``...), ``text`` a
one-line human reading. Input-caused exceptions map to 4xx; anything else is a bug, logged
with its traceback and answered with a generic 500 that reveals nothing.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from texgraph.core.errors import EvaluationError, GraphError, Problem

from .encode import dumps

log = logging.getLogger("texgraph.server")


class ApiError(Exception):
    """A refusal with an HTTP status, a summary and the problems that caused it."""

    def __init__(self, status: int, error: str, problems: list[Problem] | Problem | None = None,
                 headers: dict[str, str] | None = None):
        self.status, self.error = status, error
        self.problems = [problems] if isinstance(problems, Problem) else list(problems or [])
        self.headers = headers
        super().__init__(f"{status} {error}")

    def body(self) -> dict[str, Any]:
        return {"error": self.error, "problems": [p.to_dict() for p in self.problems]}


def field_path(loc: tuple | list, prefix: str = "") -> str:
    """``("lights", 0, "intensity")`` -> ``"lights[0].intensity"``."""
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def pydantic_problems(errors: list[dict], prefix: str = "", skip: tuple = ("body",)
                      ) -> list[Problem]:
    problems = []
    for err in errors:
        loc = [p for p in err.get("loc", ()) if p not in skip]
        msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        problems.append(Problem(None, field_path(loc, prefix) or None, msg))
    return problems


def scene_problems(exc: ValueError) -> list[Problem]:
    """Problems from a scene error's ``errors`` list of (field path, message) (the
    renderer's SceneError)."""
    return [Problem(None, str(path), str(msg)) for path, msg in exc.errors]


def evaluation_problem(e: EvaluationError) -> Problem:
    """The node and, when the failure is attributed to one, the field (``params.source``,
    ``inputs.t``, ``outputs.value``) with the message."""
    return e.problem()


class AsciiJSONResponse(JSONResponse):
    """JSON encoded by encode.dumps (non-ASCII escaped: an error may quote the client's
    own strings, lone surrogates included)."""

    def render(self, content: Any) -> bytes:
        return dumps(content)


def _json(status: int, body: dict, headers: dict[str, str] | None = None) -> JSONResponse:
    return AsciiJSONResponse(body, status_code=status, headers=headers)


def install(app: FastAPI) -> None:
    """Register the handlers that turn every exception into the JSON error shape."""

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return _json(exc.status, exc.body(), exc.headers)

    @app.exception_handler(GraphError)
    async def _graph_error(request: Request, exc: GraphError):
        return _json(422, exc.to_dict())

    @app.exception_handler(EvaluationError)
    async def _evaluation_error(request: Request, exc: EvaluationError):
        log.info("evaluation refused: %s", exc)
        return _json(422, {"error": "evaluation failed",
                           "problems": [evaluation_problem(exc).to_dict()]})

    @app.exception_handler(ValueError)
    async def _value_error(request: Request, exc: ValueError):
        # texgraph signals bad input with ValueError subclasses (SceneError from the
        # renderer, ImageError from image loading); logged in case one is really a bug.
        log.warning("request refused by a ValueError: %s", exc, exc_info=exc)
        if isinstance(getattr(exc, "errors", None), list):
            return _json(422, {"error": "invalid scene",
                               "problems": [p.to_dict() for p in scene_problems(exc)]})
        return _json(422, {"error": "evaluation failed",
                           "problems": [Problem(None, None, str(exc)).to_dict()]})

    @app.exception_handler(RequestValidationError)
    async def _request_validation(request: Request, exc: RequestValidationError):
        problems = pydantic_problems(list(exc.errors()), skip=("body", "path", "query"))
        return _json(422, {"error": "invalid request",
                           "problems": [p.to_dict() for p in problems]})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else "request refused"
        return _json(exc.status_code, {"error": detail, "problems": []},
                     getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.error("internal error on %s %s", request.method, request.url.path, exc_info=exc)
        return _json(500, {"error": "internal error (logged on the server)", "problems": []})
