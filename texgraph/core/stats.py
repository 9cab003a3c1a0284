"""``Stats``: what one bake, render or evaluation did -- the one stats type of texgraph.

``texgraph.bake(..., return_stats=True)``, ``texgraph.render(..., return_stats=True)`` and
``texgraph.evaluate`` all give a ``Stats``; read it by attribute (``stats.nodes_cached``) or
as plain data (``stats.to_dict()``, which the service answers with). Fields that do not apply
to the call stay None and are left out of ``to_dict``: a bake has no ``points_shaded``.
Times are seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, NoReturn

_RENDER = ("points_shaded", "pixels", "supersample", "geometry_cached", "channels_requested",
           "evaluate_calls", "times", "uv_source")


@dataclass
class Stats:
    """What one bake, render or evaluation did (see the module doc). ``nodes_evaluated`` /
    ``nodes_cached`` count nodes, ``node_times`` gives seconds per evaluated node id and
    ``seconds`` the whole call's wall time. ``warnings`` (text, no duplicates): the graph's
    warnings (set params / inputs that have no effect, ``Graph.warnings``), then those raised
    while evaluating (e.g. non-finite values replaced); a fully cached answer still has the
    graph's. ``evaluated`` and ``cached`` list node ids. Render fields: ``points_shaded``
    (visible sub-samples), ``pixels`` (the image's or bake's pixel count), ``supersample``
    (sub-samples per pixel side), ``geometry_cached``, ``channels_requested``,
    ``evaluate_calls`` ({samples, channels} per engine call), ``times`` (seconds per stage:
    geometry, evaluate, shade, post, total) and ``uv_source`` (where the uv the graph saw
    came from: ``analytic`` for the built-in shapes; a mesh's ``file``, ``spherical`` or
    ``box``)."""

    nodes_evaluated: int = 0
    nodes_cached: int = 0
    node_times: dict[str, float] = field(default_factory=dict)
    evaluated: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0
    points_shaded: int | None = None
    pixels: int | None = None
    supersample: int | None = None
    geometry_cached: bool | None = None
    channels_requested: list[str] | None = None
    evaluate_calls: list[dict[str, Any]] | None = None
    times: dict[str, float] | None = None
    uv_source: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (the service's ``stats``): the evaluation fields always (times
        rounded to microseconds), the render fields that are set."""
        d: dict[str, Any] = {
            "nodes_evaluated": self.nodes_evaluated, "nodes_cached": self.nodes_cached,
            "node_times": {k: round(v, 6) for k, v in self.node_times.items()},
            "evaluated": list(self.evaluated), "cached": list(self.cached),
            "warnings": list(self.warnings), "seconds": round(self.seconds, 6)}
        for key in _RENDER:
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        return d

    @classmethod
    def from_render(cls, d: dict[str, Any]) -> Stats:
        """From the renderer's plain stats (texgraph.renderer.render_scene)."""
        known = {f.name for f in fields(cls)}
        out = cls(**{k: v for k, v in d.items() if k in known})
        out.seconds = float((d.get("times") or {}).get("total", 0.0))
        return out

    def __getitem__(self, key: str) -> NoReturn:
        raise TypeError(f"stats are a texgraph Stats since 0.2: read stats.{key} (or "
                        f"stats.to_dict()[{key!r}]) instead of stats[{key!r}]")
