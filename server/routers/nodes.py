"""GET /api/nodes (the node registry) and GET /api/schema (texgraph/1 JSON Schema)."""

from __future__ import annotations

from functools import lru_cache

from fastapi import APIRouter

from texgraph.core.channels import CHANNELS
from texgraph.core.schema import graph_json_schema
from texgraph.core.spec import REGISTRY

from ..models import NodeList

router = APIRouter(prefix="/api", tags=["registry"])


@lru_cache(maxsize=1)
def node_list() -> dict:
    nodes = [spec.describe() for spec in sorted(REGISTRY.values(),
                                                key=lambda s: (s.category, s.type))]
    channels = [{"name": c.name, "type": c.socket, "default": c.default, "min": c.lo,
                 "max": c.hi, "doc": c.doc} for c in CHANNELS.values()]
    return {"nodes": nodes, "channels": channels}


@router.get("/nodes", response_model=NodeList, summary="Node types")
async def nodes() -> dict:
    """Every node type: inputs and outputs (name, socket type, default, doc) and params
    (name, kind, default, min / max / soft_max, unit, choices, doc); plus the channels."""
    return node_list()


@router.get("/schema", summary="texgraph/1 JSON Schema")
async def schema() -> dict:
    """The JSON Schema of a graph file (generated from the node registry)."""
    return graph_json_schema()
