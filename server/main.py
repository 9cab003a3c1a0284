"""The texgraph service: ``create_app(settings)`` builds the FastAPI app; ``serve()`` runs it.

Run it as ``texgraph serve --host 127.0.0.1 --port 8000 [--textures DIR]``, or with several
worker processes as ``uvicorn server.main:app --workers 2`` (settings from ``TEXGRAPH_*``
environment variables, see server/settings.py) or ``uvicorn --factory server.main:create_app``.
"""

from __future__ import annotations

import logging
import sys
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import anyio.to_thread
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.routing import Match, Mount

import texgraph
from texgraph import plugins

from . import errors
from .access import AccessControl, is_loopback, split_host
from .meshes import MeshStore
from .openapi import openapi_builder
from .routers import (
    assets,
    bake,
    examples,
    export,
    files,
    health,
    meshes,
    nodes,
    render,
    thumbnails,
)
from .service import Service
from .settings import Settings

log = logging.getLogger("texgraph.server")


class WebMount(Mount):
    """The web preview at ``/``, leaving ``/api/...`` to the API so that an unknown API path
    is a JSON 404 and a wrong method a 405 with ``Allow`` (a mount at ``/`` would otherwise
    answer both with the static 404)."""

    def matches(self, scope):
        path = scope.get("path", "")
        if path == "/api" or path.startswith("/api/"):
            return Match.NONE, {}
        return super().matches(scope)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    svc = Service(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Plain-def handlers run in anyio's thread pool: size it to what the work pool can
        # hold (running + queued) plus a few, so waiting requests never starve it.
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.threadpool
        if settings.warmup:
            svc.warmup.start(svc.examples)  # by name: the page opens the first
        else:
            svc.warmup.done.set()
        yield
        svc.warmup.stop()
        svc.pool.shutdown()

    app = FastAPI(title="texgraph", version=texgraph.__version__, lifespan=lifespan,
                  description="Procedural-texture graphs: node registry, bakes, Phong "
                              "previews. Errors are JSON {error, problems: [{node, field, "
                              "message, text}]}; see docs/service.md for the limits.")
    app.state.service = svc
    app.state.meshes = MeshStore(settings)  # uploaded meshes (POST /api/meshes)
    errors.install(app)
    app.add_middleware(AccessControl, settings=settings)
    for module in (nodes, examples, bake, render, export, meshes, files, assets, thumbnails,
                   health):
        app.include_router(module.router)
    app.openapi = openapi_builder(app)  # type: ignore[method-assign]
    if settings.web_dir.is_dir():
        app.router.routes.append(WebMount("/", StaticFiles(directory=settings.web_dir, html=True),
                                          name="web"))
    return app


def __getattr__(name: str):
    """``server.main:app`` for uvicorn, built on first access from the environment."""
    if name == "app":
        value = create_app()
        globals()["app"] = value
        return value
    raise AttributeError(name)


def _url(host: str, port: int) -> str:
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/"


def serve(host: str = "127.0.0.1", port: int = 8000, textures: str | None = None,
          token: str | None = None, no_auth: bool = False, workspace: str | None = None,
          **overrides: Any) -> int:
    """Run the service with uvicorn until interrupted; returns an exit status.

    Bound to loopback it checks Host and Origin and needs no token (unless one is given);
    bound beyond (``0.0.0.0``, a LAN address) it needs a token -- ``token``, else
    ``$TEXGRAPH_TOKEN``, else one generated here and printed in the URL -- unless
    ``no_auth``, which prints a warning."""
    import secrets

    import uvicorn

    loopback = is_loopback(split_host(host)[0])
    try:
        env = Settings.from_env()
        folder = Path(workspace or env.workspace or "texgraph-workspace")
        folder.mkdir(parents=True, exist_ok=True)
        overrides["workspace"] = folder
        token = token or env.token
        if not loopback and not token and not no_auth:
            token = secrets.token_urlsafe(24)
        settings = Settings.from_env(textures=textures, check_host=overrides.pop(
            "check_host", loopback), token=None if no_auth else token, **overrides)
        if no_auth:  # also without $TEXGRAPH_TOKEN's
            settings = settings.model_copy(update={"token": None})
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(levelname)s:     %(name)s: %(message)s")
    app = create_app(settings)
    url = _url("127.0.0.1" if host in ("0.0.0.0", "::") else host, port)
    login = f"?token={settings.token}" if settings.token else ""
    print(f"texgraph editor: {url}{login}   (API docs: {url}docs)", flush=True)
    if no_auth and not loopback:
        print(f"warning: --no-auth on {host}: anyone who can reach this port can use the "
              "service", file=sys.stderr, flush=True)
    if settings.textures:
        print(f"textures from {settings.textures}", flush=True)
    print(f"workspace: {settings.workspace}", flush=True)
    for line in plugins.lines():  # loaded, failed (reported, not fatal) or disabled
        print(line, flush=True)
    uvicorn.run(app, host=host, port=port, log_level="info")
    return 0
