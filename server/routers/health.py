"""GET /api/health: liveness, warm-up state, cache, limits, plugins and the editor's files."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import APIRouter, Request

import texgraph
from texgraph import plugins

from ..models import Health
from ..service import service

router = APIRouter(prefix="/api", tags=["service"])

# The web editor's node-canvas library: pinned in web/package.json and web/package-lock.json,
# installed by `make run` / `make test` (`npm ci` in web/) into web/node_modules, which the
# service serves at /node_modules/... and the wheel ships (docs/editor.md).
CANVAS_LIBRARY = "@comfyorg/litegraph"
CANVAS_FILES = ("dist/litegraph.es.js", "dist/css/litegraph.css")


def canvas_library(web_dir: Path) -> dict:
    """Whether ``web_dir/node_modules`` holds the canvas library: its name and installed
    version (from its package.json), or installed false with how to install it."""
    folder = web_dir / "node_modules" / CANVAS_LIBRARY
    try:
        meta = json.loads((folder / "package.json").read_text(encoding="utf-8"))
        version = meta["version"] if meta.get("name") == CANVAS_LIBRARY else None
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        version = None
    if isinstance(version, str) and all((folder / name).is_file() for name in CANVAS_FILES):
        return {"canvas_library": f"{CANVAS_LIBRARY} {version}", "installed": True}
    return {"canvas_library": CANVAS_LIBRARY, "installed": False,
            "message": f"{CANVAS_LIBRARY} is not installed in {web_dir / 'node_modules'}: run "
                       "`make run` in the texgraph checkout (or `npm ci --ignore-scripts` in "
                       "web/)"}


@router.get("/health", response_model=Health, summary="Service health")
async def health(request: Request) -> dict:
    svc = service(request)
    cache = svc.engine.cache
    return {"status": "ok", "version": texgraph.__version__, "warm": svc.warmup.done.is_set(),
            "textures": svc.settings.texture_root is not None,
            "workspace": svc.workspace is not None, "busy": svc.pool.pending,
            "cache": {"bytes": cache.bytes, "max_bytes": cache.max_bytes, "items": len(cache),
                      "hits": cache.hits, "misses": cache.misses},
            "limits": svc.settings.limits(), "plugins": plugins.report(),
            "editor": canvas_library(svc.settings.web_dir)}
