"""Service settings: one ``Settings`` object, read from ``TEXGRAPH_*`` environment variables
and overridable by the CLI (``texgraph serve --textures DIR``) or tests.

Every limit is enforced before any work starts (see server/limits.py); docs/service.md lists
the defaults. Sizes are bytes, times seconds. Environment variable names are
``TEXGRAPH_`` + the upper-case field name, e.g. ``TEXGRAPH_MAX_SIDE=1024``,
``TEXGRAPH_TEXTURES=/srv/textures``, ``TEXGRAPH_WARMUP=0``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from texgraph.kernels.parallel import threads
from texgraph.resources import data_dir

ENV_PREFIX = "TEXGRAPH_"


class Settings(BaseModel):
    """Limits and knobs of one service instance (immutable once the app is built)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    textures: Path | None = Field(None, description="folder of textures (and meshes) graphs "
                                  "and scenes may name; None: the workspace's, else only "
                                  "embedded data: URIs")
    workspace: Path | None = Field(None, description="folder of the editor's graph files "
                                   "(/api/files); None: no file API (texgraph serve: "
                                   "./texgraph-workspace)")
    examples_dir: Path = Field(default_factory=lambda: data_dir("examples"),
                               description="folder of example graphs (default: the shipped "
                                           "examples)")
    web_dir: Path = Field(default_factory=lambda: data_dir("web"),
                          description="the web editor's static files (default: the shipped "
                                      "page)")
    cache_bytes: int = Field(128 << 20, ge=0, description="engine result cache (LRU) bytes")
    max_body_bytes: int = Field(16 << 20, ge=1024, description="request body bytes")
    max_side: int = Field(2048, ge=1, le=16384, description="width and height, pixels")
    max_pixels: int = Field(2048 * 2048, ge=1, description="width x height")
    max_nodes: int = Field(256, ge=1, description="nodes in a graph")
    max_depth: int = Field(64, ge=1, description="longest chain of linked nodes")
    max_octaves: int = Field(16, ge=1, description="params declaring this limit (the octaves "
                             "of fractal nodes)")
    max_image_bytes: int = Field(8 << 20, ge=1, description="one embedded/named image, bytes")
    max_image_pixels: int = Field(4096 * 4096, ge=1, description="one image, pixels")
    max_mesh_bytes: int = Field(64 << 20, ge=1, description="one mesh: an upload's body "
                                "(POST /api/meshes), a data: URI's or a named file's bytes")
    max_mesh_triangles: int = Field(2_000_000, ge=1, description="triangles of one mesh")
    mesh_store_bytes: int = Field(512 << 20, ge=0, description="uploaded meshes kept (LRU, "
                                  "bytes of the file plus its parsed arrays)")
    max_work: int = Field(2_000_000_000, ge=1, description="work estimate per request: "
                          "samples x sum of node weights (see docs/service.md)")
    max_memory: int = Field(3 << 30, ge=1, description="memory estimate per request, bytes: "
                            "samples x node output bytes (see docs/service.md)")
    timeout_s: float = Field(30.0, gt=0, description="time budget of one bake/render "
                             "(kernel compilation not counted)")
    max_concurrent: int = Field(default_factory=threads, ge=1,
                                description="bakes/renders running at once (default: cores)")
    max_queue: int = Field(16, ge=0, description="bakes/renders waiting for a worker")
    max_per_client: int | None = Field(None, ge=1, description="bakes/renders one client "
                                       "(address) runs at once; clients take turns for the "
                                       "workers (default: max_concurrent - 1, at least 1)")
    warmup: bool = Field(True, description="compile the kernels in the background at start")
    warmup_helper: bool = Field(True, description="on a cold kernel cache, the background "
                                "warm-up compiles in a helper process beside the service "
                                "(the first preview's kernels compile on both cores)")
    check_host: bool = Field(True, description="refuse requests whose Host is not a loopback "
                             "name/address or in allow_hosts (DNS rebinding; texgraph serve "
                             "turns it off when bound beyond loopback, where the token "
                             "protects)")
    allow_hosts: tuple[str, ...] = Field((), description="more Host names to accept "
                                         "(comma-separated in the environment)")
    allow_origins: tuple[str, ...] = Field((), description="other origins (scheme://host"
                                           "[:port]) that may POST/PUT/DELETE and get CORS "
                                           "headers (comma-separated in the environment)")
    token: str | None = Field(None, min_length=8, repr=False,
                              description="every request must carry it (Authorization: "
                                          "Bearer, X-Texgraph-Token, cookie or ?token=); "
                                          "None: no token")

    @field_validator("allow_hosts", "allow_origins", mode="before")
    @classmethod
    def _comma_list(cls, v):
        if isinstance(v, str):
            return tuple(x.strip() for x in v.split(",") if x.strip())
        return v

    @field_validator("textures", "workspace", mode="after")
    @classmethod
    def _existing_dir(cls, v: Path | None, info) -> Path | None:
        if v is None:
            return None
        v = Path(v).expanduser().resolve()
        if not v.is_dir():
            noun = "texture" if info.field_name == "textures" else "workspace"
            raise ValueError(f"{noun} folder {str(v)!r} does not exist or is not a folder")
        return v

    @property
    def texture_root(self) -> Path | None:
        """The folder texture and mesh file names resolve in: ``textures``, else the
        workspace (whose ``assets/`` holds the page's uploads), else none."""
        return self.textures or self.workspace

    @property
    def threadpool(self) -> int:
        """Threads for FastAPI's plain-def handlers: every accepted bake/render holds one
        while it waits for a worker, plus a few for the light endpoints."""
        return self.max_concurrent + self.max_queue + 8

    def limits(self) -> dict[str, Any]:
        """The public limits (shown by GET /api/health)."""
        keys = ("max_body_bytes", "max_side", "max_pixels", "max_nodes", "max_depth",
                "max_octaves", "max_image_bytes", "max_image_pixels", "max_mesh_bytes",
                "max_mesh_triangles", "mesh_store_bytes", "max_work", "max_memory", "timeout_s",
                "max_concurrent", "max_queue", "max_per_client")
        out = {k: getattr(self, k) for k in keys}
        out["max_per_client"] = self.max_per_client or max(1, self.max_concurrent - 1)
        return out

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None, **overrides: Any) -> Settings:
        """Settings from ``TEXGRAPH_*`` variables, then ``overrides`` (None values ignored).
        Raises ValueError naming the variable when one is invalid."""
        environ = os.environ if environ is None else environ
        values: dict[str, Any] = {}
        for name in cls.model_fields:
            raw = environ.get(ENV_PREFIX + name.upper())
            if raw is not None and raw != "":
                values[name] = raw
        values.update({k: v for k, v in overrides.items() if v is not None})
        try:
            return cls(**values)
        except ValidationError as e:
            lines = []
            for err in e.errors():
                field = str(err["loc"][0]) if err["loc"] else "?"
                src = ("" if field in overrides else f" (${ENV_PREFIX}{field.upper()})")
                lines.append(f"{field}{src}: {err['msg'].removeprefix('Value error, ')}")
            raise ValueError("invalid settings: " + "; ".join(lines)) from None
