"""The Python API: load, bake, evaluate, render.

``bake`` returns a ``BakeResult`` and ``render`` a ``RenderResult`` (texgraph.notebook): a
plain ``dict`` of arrays and a plain image array that also show themselves in Jupyter."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, TypeAlias, overload

import numpy as np

from texgraph.core.arrays import private_copy
from texgraph.core.channels import CHANNELS
from texgraph.core.context import EvalContext, check_region, grid_context, supersampled_grid_context
from texgraph.core.engine import Engine, channel_roots, cull, default_engine, uv_readers
from texgraph.core.errors import GraphError, Problem
from texgraph.core.graph import MAX_NODES, Graph, Link, parse_link
from texgraph.core.graph import load as _load_graph
from texgraph.core.stats import Stats
from texgraph.notebook import BakeResult, RenderResult, connect

if TYPE_CHECKING:
    from texgraph.renderer.scene import Scene

GraphSource = Graph | str | os.PathLike[str] | dict[str, Any]
"""A Graph, or what ``load`` reads: a path to a JSON file, JSON text, or texgraph/1 data."""
SceneSource: TypeAlias = "Scene | dict[str, Any] | str | Path | None"


def load(source: GraphSource, *, base_dir: str | os.PathLike[str] | None = None,
         max_nodes: int = MAX_NODES) -> Graph:
    """A validated Graph from a path, JSON text or a dict (raises GraphError naming every
    problem); a Graph is returned as it is. Relative image paths resolve against the graph
    file's folder, or ``base_dir``; more than ``max_nodes`` nodes is a GraphError."""
    if isinstance(source, Graph):
        return source
    return _load_graph(source, base_dir=base_dir, max_nodes=max_nodes)


def evaluate(graph: GraphSource, ctx: EvalContext, channels: Iterable[str] | None = None,
             *, engine: Engine | None = None) -> tuple[dict[str, np.ndarray], Stats]:
    """Channels on the samples of ``ctx``: float32 (N, 3) for colour/vector, (N,) for
    float, linear values clamped to each channel's range; ``channels=None``: the channels
    the graph sets. The arrays are read-only (shared with the engine cache)."""
    return (engine or default_engine()).evaluate(load(graph), ctx, channels)


def node_output(graph: Graph, ref: str) -> tuple[Link, str]:
    """``"id"`` (the node's first output) or ``"id.output"`` -> (Link, socket); GraphError
    naming the field ``node`` when the graph has no such node or output."""
    link, error = parse_link(ref, graph.raw.get("nodes", {})) if isinstance(ref, str) \
        else (None, f"expected 'id' or 'id.output', got {ref!r}")
    if error or link is None:
        raise GraphError(Problem(None, "node", error or f"no output {ref!r}"))
    return link, graph.socket_of(link)


@overload
def bake(graph: GraphSource, width: int, height: int, time: float = 0.0,
         channels: Iterable[str] | None = None, *, node: str | None = None,
         supersample: int = 1, region: tuple[int, int, int, int] | None = None,
         engine: Engine | None = None, return_stats: Literal[False] = False) -> BakeResult: ...
@overload
def bake(graph: GraphSource, width: int, height: int, time: float = 0.0,
         channels: Iterable[str] | None = None, *, node: str | None = None,
         supersample: int = 1, region: tuple[int, int, int, int] | None = None,
         engine: Engine | None = None, return_stats: Literal[True]
         ) -> tuple[BakeResult, Stats]: ...
@overload
def bake(graph: GraphSource, width: int, height: int, time: float = 0.0,
         channels: Iterable[str] | None = None, *, node: str | None = None,
         supersample: int = 1, region: tuple[int, int, int, int] | None = None,
         engine: Engine | None = None, return_stats: bool = False
         ) -> BakeResult | tuple[BakeResult, Stats]: ...
def bake(graph: GraphSource, width: int, height: int, time: float = 0.0,
         channels: Iterable[str] | None = None, *, node: str | None = None,
         supersample: int = 1, region: tuple[int, int, int, int] | None = None,
         engine: Engine | None = None, return_stats: bool = False
         ) -> BakeResult | tuple[BakeResult, Stats]:
    """Bake channels over a W x H grid (pixels) at ``time`` seconds: float32 (H, W, 3) for
    colour/vector channels, (H, W) for scalar ones, linear values, row 0 at the top (v up;
    ``texgraph.grid_context``). ``channels=None``: the channels the graph sets.

    ``node="id"`` or ``"id.output"`` bakes that node output instead of channels (an editor's
    per-node thumbnail): ``{"id.output": array}``, colour and vector outputs (H, W, 3), float
    ones (H, W), unclamped; it shares the engine cache with channel bakes.

    ``supersample=n`` evaluates n x n stratified-jittered samples per pixel and averages
    them (in linear space): the expensive, accurate option; the default relies on the
    nodes' own band-limiting (footprint = one pixel). ``return_stats=True`` returns
    (images, Stats) -- the same Stats type as ``render``'s. The images are a ``BakeResult``:
    a ``dict`` that Jupyter shows as channel thumbnails (texgraph.notebook).

    ``region=(x0, y0, w, h)`` evaluates only those pixels of the W x H image (x0 from the
    left, y0 from the top): (h, w) arrays equal, bit for bit, to that slice of the whole
    bake (same sample positions, footprints and supersampling jitter). A graph that needs
    a node declared ``spatial`` ``neighbours`` or ``global`` is refused (GraphError naming
    the node)."""
    width, height, n = int(width), int(height), int(supersample)
    if region is not None:
        region = check_region(width, height, region)
        if region == (0, 0, width, height):
            region = None
    if n == 1:
        ctx = grid_context(width, height, float(time), region)
    else:
        ctx = supersampled_grid_context(width, height, n, float(time), region=region)
    if region is not None:
        graph = load(graph)
        check_pointwise(graph, channels, node)
        width, height = region[2], region[3]
    if node is None:
        out, stats = evaluate(graph, ctx, channels, engine=engine)
        sockets = {ch: CHANNELS[ch].socket for ch in out}
    else:
        graph = load(graph)
        link, socket = node_output(graph, node)
        values, stats = (engine or default_engine()).evaluate_node(graph, link.node, ctx)
        name = f"{link.node}.{link.output}"
        out, sockets = {name: values[link.output].astype(np.float32)}, {name: socket}
    if n > 1:
        out = {ch: a.reshape(width * height, n * n, *a.shape[1:]).mean(axis=1,
                                                                         dtype=np.float64)
               .astype(np.float32) for ch, a in out.items()}
    # the engine's arrays are read-only and may be its cache's: copied; a supersampled mean
    # or a node output's astype is already the caller's own
    images = BakeResult({ch: (a if a.flags.writeable else private_copy(a)).reshape(
        (height, width, 3) if sockets[ch] != "float" else (height, width))
        for ch, a in out.items()}, sockets=sockets)
    stats.pixels, stats.supersample = width * height, n
    return (images, stats) if return_stats else images


def check_pointwise(graph: Graph, channels: Iterable[str] | None = None,
                    node: str | None = None) -> None:
    """GraphError naming each node the bake needs whose declaration says it reads other
    samples (``spatial`` ``neighbours`` / ``global``): such a graph cannot be baked by
    regions or tiles."""
    if node is not None:
        roots = [node_output(graph, node)[0].node]
    else:
        wanted = graph.outputs if channels is None else channels
        roots = [r.node for r in channel_roots(graph, wanted).values() if isinstance(r, Link)]
    reads = {"neighbours": "other samples", "global": "statistics of the whole image"}
    bad = [Problem(nid, "type", f"{graph.nodes[nid].type} reads "
                   f"{reads[graph.nodes[nid].spec.spatial]}; this graph cannot be baked by "
                   "regions or tiles (bake it whole)")
           for nid in cull(graph, roots) if graph.nodes[nid].spec.spatial != "point"]
    if bad:
        raise GraphError(bad)


@overload
def render(graph: GraphSource, scene: SceneSource = None, width: int = 512, height: int = 512,
           time: float = 0.0, output: str = "linear", *, supersample: int = 1,
           engine: Engine | None = None, return_stats: Literal[False] = False
           ) -> RenderResult: ...
@overload
def render(graph: GraphSource, scene: SceneSource = None, width: int = 512, height: int = 512,
           time: float = 0.0, output: str = "linear", *, supersample: int = 1,
           engine: Engine | None = None, return_stats: Literal[True]
           ) -> tuple[RenderResult, Stats]: ...
@overload
def render(graph: GraphSource, scene: SceneSource = None, width: int = 512, height: int = 512,
           time: float = 0.0, output: str = "linear", *, supersample: int = 1,
           engine: Engine | None = None, return_stats: bool = False
           ) -> RenderResult | tuple[RenderResult, Stats]: ...
def render(graph: GraphSource, scene: SceneSource = None, width: int = 512, height: int = 512,
           time: float = 0.0, output: str = "linear", *, supersample: int = 1,
           engine: Engine | None = None, return_stats: bool = False
           ) -> RenderResult | tuple[RenderResult, Stats]:
    """Phong / Blinn-Phong preview of a graph's channels on a scene: a Scene, its JSON
    form (a dict, JSON text or a path; docs/scene.md) or None for the default (a sphere),
    rendered at W x H pixels at ``time`` seconds.

    ``output="linear"`` gives float32 (H, W, 4): RGB (after exposure) plus coverage alpha;
    ``output="srgb8"`` gives uint8 (H, W, 4) after exposure, tone map and sRGB encoding.
    Only the visible surface points are evaluated, and only the channels the shading uses.
    ``supersample=n`` shades n x n stratified-jittered sub-samples per pixel (footprint =
    pixel / n) and averages them in linear space before the tone map: the expensive,
    accurate option; the default relies on the nodes' band-limiting (footprint = one pixel).
    ``return_stats=True`` returns (image, Stats), with the render fields filled in. The
    image is a ``RenderResult``: the array itself (same dtype, shape and bytes), which
    Jupyter shows as a PNG (texgraph.notebook).
    """
    from texgraph.renderer import load_scene, render_scene

    graph = load(graph)
    scene = load_scene(scene)
    engine = engine or default_engine()

    def evaluate_on(ctx: EvalContext, channels: Iterable[str] | None
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:  # the renderer: plain stats
        out, stats = engine.evaluate(graph, ctx, channels)
        return out, stats.to_dict()

    image, info = render_scene(scene, int(width), int(height), evaluate_on, time=float(time),
                               graph_channels=frozenset(graph.outputs), output=output,
                               supersample=supersample)
    warning = _projected_uv_warning(graph, scene, info)
    if warning and warning not in info["warnings"]:
        info["warnings"].append(warning)
    result = image.view(RenderResult)
    return (result, Stats.from_render(info)) if return_stats else result


def _projected_uv_warning(graph: Graph, scene: Scene, info: dict[str, Any]) -> str | None:
    """The warning for a mesh without uv whose render used nodes that read uv (they see the
    ``auto`` fallback, a spherical projection: docs/scene.md, "Meshes without uv")."""
    from texgraph.renderer.scene import Mesh

    geometry = scene.geometry
    if (not isinstance(geometry, Mesh) or geometry.uv_projection != "auto"
            or info.get("uv_source") not in ("spherical", "box")):
        return None
    readers = uv_readers(graph, info.get("channels_requested") or ())
    if not readers:
        return None
    from texgraph.images.imageio import describe_source

    many = len(readers) > 1
    return (f"mesh {describe_source(geometry.source)} has no uv, but node{'s' if many else ''} "
            f"{', '.join(repr(r) for r in readers)} read{'' if many else 's'} uv: "
            f"{'they see' if many else 'it sees'} a {info['uv_source']} projection about the "
            "mesh's centre (set scene.geometry.uv_projection to 'spherical' or 'box' to "
            "choose it, or give the mesh uv)")


connect(sys.modules[__name__])  # a Graph's rich display bakes and renders through this module
