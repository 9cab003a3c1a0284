"""GET /api/health: liveness, warm-up state, cache, limits and plugins."""

from __future__ import annotations

from fastapi import APIRouter, Request

import texgraph
from texgraph import plugins

from ..models import Health
from ..service import service

router = APIRouter(prefix="/api", tags=["service"])


@router.get("/health", response_model=Health, summary="Service health")
async def health(request: Request) -> dict:
    svc = service(request)
    cache = svc.engine.cache
    return {"status": "ok", "version": texgraph.__version__, "warm": svc.warmup.done.is_set(),
            "textures": svc.settings.textures is not None, "busy": svc.pool.pending,
            "cache": {"bytes": cache.bytes, "max_bytes": cache.max_bytes, "items": len(cache),
                      "hits": cache.hits, "misses": cache.misses},
            "limits": svc.settings.limits(), "plugins": plugins.report()}
