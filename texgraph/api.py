"""The Python API: load, bake, evaluate, render."""

from __future__ import annotations

import os
from collections.abc import Iterable

import numpy as np

from texgraph.core.channels import CHANNELS
from texgraph.core.context import EvalContext, check_region, grid_context, supersampled_grid_context
from texgraph.core.engine import Engine, channel_roots, cull, default_engine, uv_readers
from texgraph.core.errors import GraphError, Problem
from texgraph.core.graph import Graph, Link, parse_link
from texgraph.core.graph import load as _load_graph
from texgraph.core.stats import Stats


def load(source: str | os.PathLike | dict, **kw) -> Graph:
    """A validated Graph from a path, JSON text or a dict (raises GraphError)."""
    if isinstance(source, Graph):
        return source
    return _load_graph(source, **kw)


def evaluate(graph: Graph | str | dict, ctx: EvalContext, channels: Iterable[str] | None = None,
             *, engine: Engine | None = None) -> tuple[dict[str, np.ndarray], Stats]:
    """Channels on arbitrary samples: float32 (N, 3) for colour/vector, (N,) for float.
    The arrays are read-only (shared with the engine cache)."""
    return (engine or default_engine()).evaluate(load(graph), ctx, channels)


def node_output(graph: Graph, ref: str) -> tuple[Link, str]:
    """``"id"`` (the node's first output) or ``"id.output"`` -> (Link, socket); GraphError
    naming the field ``node`` when the graph has no such node or output."""
    link, error = parse_link(ref, graph.raw.get("nodes", {})) if isinstance(ref, str) \
        else (None, f"expected 'id' or 'id.output', got {ref!r}")
    if error:
        raise GraphError(Problem(None, "node", error))
    return link, graph.socket_of(link)


def bake(graph: Graph | str | dict, width: int, height: int, time: float = 0.0,
         channels: Iterable[str] | None = None, *, node: str | None = None,
         supersample: int = 1, region: tuple[int, int, int, int] | None = None,
         engine: Engine | None = None, return_stats: bool = False):
    """Bake channels over a W x H grid: float32 (H, W, 3) for colour/vector channels,
    (H, W) for scalar ones, linear values. ``channels=None``: the channels the graph sets.

    ``node="id"`` or ``"id.output"`` bakes that node output instead of channels (an editor's
    per-node thumbnail): ``{"id.output": array}``, colour and vector outputs (H, W, 3), float
    ones (H, W), unclamped; it shares the engine cache with channel bakes.

    ``supersample=n`` evaluates n x n stratified-jittered samples per pixel and averages
    them (in linear space): the expensive, accurate option; the default relies on the
    nodes' own band-limiting (footprint = one pixel). ``return_stats=True`` returns
    (images, Stats) -- the same Stats type as ``render``'s.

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
    images = {ch: a.reshape((height, width, 3) if sockets[ch] != "float"
                            else (height, width)).copy() for ch, a in out.items()}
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


def render(graph: Graph | str | dict, scene=None, width: int = 512, height: int = 512,
           time: float = 0.0, output: str = "linear", *, supersample: int = 1,
           engine: Engine | None = None, return_stats: bool = False):
    """Phong / Blinn-Phong preview of a graph's channels on a scene (default: a sphere).

    ``output="linear"`` gives float32 (H, W, 4): RGB (after exposure) plus coverage alpha;
    ``output="srgb8"`` gives uint8 (H, W, 4) after exposure, tone map and sRGB encoding.
    Only the visible surface points are evaluated, and only the channels the shading uses.
    ``supersample=n`` shades n x n stratified-jittered sub-samples per pixel (footprint =
    pixel / n) and averages them in linear space before the tone map: the expensive,
    accurate option; the default relies on the nodes' band-limiting (footprint = one pixel).
    ``return_stats=True`` returns (image, Stats), with the render fields filled in.
    """
    from texgraph.renderer import load_scene, render_scene

    graph = load(graph)
    scene = load_scene(scene)
    engine = engine or default_engine()

    def evaluate_on(ctx, channels):  # the renderer is a leaf: it sees plain stats
        out, stats = engine.evaluate(graph, ctx, channels)
        return out, stats.to_dict()

    image, info = render_scene(scene, int(width), int(height), evaluate_on, time=float(time),
                               graph_channels=frozenset(graph.outputs), output=output,
                               supersample=supersample)
    warning = _projected_uv_warning(graph, scene, info)
    if warning and warning not in info["warnings"]:
        info["warnings"].append(warning)
    return (image, Stats.from_render(info)) if return_stats else image


def _projected_uv_warning(graph: Graph, scene, info: dict) -> str | None:
    """The warning for a mesh without uv whose render used nodes that read uv (they see the
    ``auto`` fallback, a spherical projection: docs/scene.md, "Meshes without uv")."""
    geometry = scene.geometry
    if (getattr(geometry, "uv_projection", None) != "auto"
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
