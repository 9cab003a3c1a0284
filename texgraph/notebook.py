"""Rich display in Jupyter: graphs, bakes and renders show themselves as images and tables.

* A ``Graph`` (``_repr_html_`` / ``_repr_png_``, texgraph.core.graph) shows a preview -- a
  ``PREVIEW_SIZE``-pixel Phong render of the default scene (a sphere), ``output="srgb8"`` --
  thumbnails of the channels the graph sets (a ``THUMB_SIZE``-pixel bake) and a table of its
  nodes: id, type, the params and inputs as written in the graph. A graph that fails to
  evaluate shows the table and the error text; a repr never raises.
* ``texgraph.bake`` returns a ``BakeResult`` (a ``dict``) whose ``_repr_html_`` is a row of
  channel thumbnails, each with its name, array shape and min / max (of the full array).
* ``texgraph.render`` returns a ``RenderResult`` (an ``np.ndarray``) whose ``_repr_png_`` is
  the image: uint8 ``srgb8`` codes as they are, float ``linear`` values clipped to [0, 1] and
  sRGB-encoded (alpha stays linear).

Conventions. Pixels are encoded as ``texgraph bake`` writes channel PNGs
(texgraph.images.maps), in 8 bits: colour channels (linear values) clipped to [0, 1] and
sRGB-encoded; ``normal`` as 0.5 + 0.5 v; ``height`` grey over its min .. max, ``shininess``
over 0 .. max; ``opacity`` and ``reflectivity`` grey as they are. A node output baked with
``node=`` is sRGB when a colour, else grey over its range. NaN becomes 0 and +-inf +-1e30
before any of that, so no displayed pixel is undefined. An image larger than the display
size is box-filtered by the smallest whole factor that fits it (k x k pixels averaged, in
linear values), so a 1500 x 700 bake shows as 187 x 87 in a 192-pixel thumbnail.

Caps. No displayed image exceeds ``MAX_SIDE`` pixels on a side, whatever size is asked for;
at most ``MAX_CHANNELS`` thumbnails are shown (then "... n more"); node tables stop after
``MAX_ROWS`` nodes ("... n more nodes"); long param values are cut at ``MAX_TEXT``
characters. Sizes are pixels.

Caching. A graph's display is evaluated once per graph content: the LRU (``CACHE_ENTRIES``
entries) is keyed by ``graph_key`` (the graph as written, its nodes' digests and links, its
image files' identities, its folder) and the sizes, so showing a graph again, or Jupyter
asking for both its HTML and its PNG, costs no evaluation. ``clear_cache()`` empties it.

The graph core sits below ``texgraph.api`` (docs/architecture.md), so this module imports
neither: ``texgraph.api`` hands itself over with ``connect`` when it is imported, and a
graph's display calls ``bake`` and ``render`` through it. For the same reason ``graph``
arguments (texgraph Graphs) are typed ``Any`` here.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import struct
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from texgraph.core.channels import CHANNELS
from texgraph.images.imagecodec import encode_png
from texgraph.images.maps import encode_channel, encode_output

PREVIEW_SIZE = 192  # a graph's preview render, pixels on a side
THUMB_SIZE = 96  # a graph's channel thumbnails, pixels on a side
RESULT_THUMB = 192  # a bake result's thumbnails, largest side in pixels
MAX_SIDE = 512  # no displayed image is larger on either side
MAX_CHANNELS = 12  # thumbnails shown per graph or bake result
MAX_ROWS = 40  # node table rows
MAX_TEXT = 80  # characters of one table cell
CACHE_ENTRIES = 32  # graph displays kept (LRU)
FINITE = 1e30  # +-inf is displayed as +-FINITE, NaN as 0

_api: Any = None  # texgraph.api, handed over by ``connect``
_cache: OrderedDict[tuple[str, int, int], dict[str, Any]] = OrderedDict()
_lock = threading.Lock()


def connect(api: Any) -> None:
    """Use ``api.bake`` and ``api.render`` (looked up at each call) for graph displays;
    texgraph.api calls this with itself when it is imported."""
    global _api
    _api = api


def clear_cache() -> None:
    """Forget every cached graph display."""
    with _lock:
        _cache.clear()


def clamp_size(size: int) -> int:
    """A requested display size (pixels) within 1 .. MAX_SIDE."""
    return max(1, min(int(size), MAX_SIDE))


# -- pixels -------------------------------------------------------------------------------
def shrink(a: np.ndarray, side: int) -> np.ndarray:
    """``a`` (H, W[, C]) box-filtered so neither side exceeds ``side`` (float64 means, or
    rounded codes for integer input); unchanged when it already fits. Very large arrays are
    first subsampled to at most 4 x ``side`` so a thumbnail costs little."""
    h, w = a.shape[:2]
    side = max(1, int(side))
    if max(h, w) <= side:
        return a
    step = max(h, w) // (4 * side)
    if step > 1:
        a = a[::step, ::step]
        h, w = a.shape[:2]
    k = -(-max(h, w) // side)
    ky, kx = min(k, h), min(k, w)  # a strip thinner than k becomes one pixel thick
    hh, ww = h // ky, w // kx
    blocks = a[: hh * ky, : ww * kx].reshape(hh, ky, ww, kx, *a.shape[2:])
    mean: np.ndarray = blocks.mean(axis=(1, 3), dtype=np.float64)
    return np.rint(mean).astype(a.dtype) if a.dtype.kind in "ui" else mean


def _finite(a: np.ndarray) -> np.ndarray:
    return np.nan_to_num(np.asarray(a, np.float64), nan=0.0, posinf=FINITE, neginf=-FINITE)


def socket_of(name: str, arr: np.ndarray, socket: str | None = None) -> str:
    """The socket a baked array is displayed as: ``socket`` when given, a channel's own,
    else by shape ((H, W) float, (H, W, 3) color)."""
    if socket:
        return socket
    if name in CHANNELS:
        return CHANNELS[name].socket
    return "float" if np.ndim(arr) == 2 else "color"


def channel_png(name: str, arr: np.ndarray, socket: str | None = None,
                side: int = RESULT_THUMB) -> bytes:
    """8-bit PNG of one baked channel or node output (the module's conventions), at most
    ``side`` (capped at MAX_SIDE) pixels on a side."""
    a = _finite(shrink(np.asarray(arr), clamp_size(side)))
    socket = socket_of(name, arr, socket)
    pixels, _, srgb, _ = encode_channel(name, a) if name in CHANNELS \
        else encode_output(socket, a)
    return encode_png(np.clip(pixels, 0.0, 1.0), 8, srgb)


def image_png(image: np.ndarray, side: int = MAX_SIDE) -> bytes | None:
    """PNG of a render (H, W, 3|4) or grey (H, W) image, at most ``side`` (capped at
    MAX_SIDE) pixels on a side: uint8 as sRGB codes, float as linear values (clipped to
    [0, 1], colour sRGB-encoded, alpha linear). None for anything that is not an image."""
    a = np.asarray(image)
    if a.ndim not in (2, 3) or 0 in a.shape or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        return None
    if a.dtype.kind not in "uif" or (a.dtype.kind in "ui" and a.dtype != np.uint8):
        return None
    a = shrink(a, clamp_size(side))
    if a.dtype == np.uint8:
        return encode_png(np.ascontiguousarray(a), 8, True)
    return encode_png(np.clip(_finite(a), 0.0, 1.0), 8, True)


def _img(png: bytes, alt: str) -> str:
    w, h = struct.unpack(">II", png[16:24])  # the PNG's IHDR width and height
    data = base64.b64encode(png).decode("ascii")
    return (f'<img src="data:image/png;base64,{data}" width="{w}" height="{h}" '
            f'alt="{html.escape(alt)}" style="border:1px solid #8884">')


def _short(value: Any, limit: int = MAX_TEXT) -> str:
    text = value if isinstance(value, str) else json.dumps(value, default=str)
    return text if len(text) <= limit else text[: limit - 1] + "\u2026"


def _figure(png: bytes, name: str, caption: str) -> str:
    return (f'<figure style="margin:0 8px 4px 0;display:inline-block;vertical-align:top">'
            f"{_img(png, name)}<figcaption style=\"font-size:smaller\">{caption}</figcaption>"
            "</figure>")


def _range(arr: np.ndarray) -> str:
    a = np.asarray(arr)
    if a.size == 0:
        return "empty"
    return f"{float(np.min(a)):.4g} .. {float(np.max(a)):.4g}"


def thumbnails(images: dict[str, np.ndarray], sockets: dict[str, str] | None = None,
               side: int = RESULT_THUMB, details: bool = True) -> str:
    """HTML: one captioned thumbnail per array (name; with ``details`` its shape and
    min .. max), at most MAX_CHANNELS of them."""
    parts = []
    items = list(images.items())
    for name, arr in items[:MAX_CHANNELS]:
        caption = f"<b>{html.escape(str(name))}</b>"
        try:
            png = channel_png(name, arr, (sockets or {}).get(name), side)
        except Exception as e:  # a repr never raises
            parts.append(f"<div>{caption}: cannot display ({html.escape(str(e))})</div>")
            continue
        if details:
            shape = "\u00d7".join(str(n) for n in np.shape(arr))
            caption += f"<br>{shape} {html.escape(str(np.asarray(arr).dtype))}<br>" \
                       f"{html.escape(_range(arr))}"
        parts.append(_figure(png, str(name), caption))
    if len(items) > MAX_CHANNELS:
        parts.append(f"<div>\u2026 {len(items) - MAX_CHANNELS} more</div>")
    return ('<div class="texgraph-channels" style="display:flex;flex-wrap:wrap;'
            'align-items:flex-start">' + "".join(parts) + "</div>")


# -- results ------------------------------------------------------------------------------
class BakeResult(dict[str, np.ndarray]):
    """What ``texgraph.bake`` returns: a plain ``dict`` of channel name -> float32 array
    (equality, keys, copying and pickling as a dict), shown in Jupyter as a row of
    thumbnails. ``sockets`` maps names to their socket types when the bake knew them."""

    def __init__(self, *args: Any, sockets: dict[str, str] | None = None, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.sockets = dict(sockets or {})

    def _repr_html_(self) -> str:
        try:
            if not self:
                return "<div><i>no channels</i></div>"
            return thumbnails(self, getattr(self, "sockets", None))
        except Exception as e:  # a repr never raises
            return f"<pre>cannot display: {html.escape(str(e))}</pre>"


class RenderResult(np.ndarray):
    """What ``texgraph.render`` returns: the image array itself (a view: same dtype, shape
    and bytes), shown in Jupyter as a PNG. Slices and ufunc results stay RenderResults;
    reductions give NumPy scalars, as for a plain array."""

    def __array_finalize__(self, obj: object) -> None:  # no attributes of its own to carry over
        pass

    def __array_wrap__(self, obj: Any, context: Any = None, return_scalar: bool = False) -> Any:
        if return_scalar or np.ndim(obj) == 0:
            return np.asarray(obj)[()]
        return super().__array_wrap__(obj, context)

    def _repr_png_(self) -> bytes | None:
        try:
            return image_png(self)
        except Exception:  # a repr never raises
            return None


# -- graphs -------------------------------------------------------------------------------
def graph_key(graph: Any) -> str:
    """Hash of what a graph's display depends on: the graph as written (minus editor-only
    ``ui``), each node's digest and links, image files' identities (the nodes' cache
    tokens, as the engine's cache keys use) and the folder file params resolve in."""
    raw = {k: v for k, v in (graph.raw or {}).items() if k != "ui"}
    nodes = []
    for nid, node in graph.nodes.items():
        spec = node.spec
        token = spec.cache_token(node.params) if spec.cache_token else None
        nodes.append([nid, node.digest, sorted((k, repr(r)) for k, r in node.inputs.items()),
                      token])
    outputs = sorted((ch, repr(r)) for ch, r in graph.outputs.items())
    payload = json.dumps([raw, nodes, outputs, str(graph.base_dir), graph.name],
                         sort_keys=True, default=str)
    return hashlib.blake2b(payload.encode(), digest_size=16).hexdigest()


def _evaluate(graph: Any, preview: int, thumb: int) -> dict[str, Any]:
    """The expensive part of a graph's display: a preview render and a channel bake."""
    out: dict[str, Any] = {"png": None, "thumbs": "", "errors": []}
    if _api is None:
        out["errors"].append("texgraph.api is not loaded: nothing can be evaluated")
        return out
    try:
        out["png"] = image_png(_api.render(graph, None, preview, preview, output="srgb8"))
    except Exception as e:  # shown, not raised
        out["errors"].append(f"preview: {type(e).__name__}: {e}")
    try:
        wanted = list(graph.outputs)[:MAX_CHANNELS]
        if wanted:
            maps = _api.bake(graph, thumb, thumb, channels=wanted)
            out["thumbs"] = thumbnails(maps, side=thumb, details=False)
            if len(graph.outputs) > MAX_CHANNELS:
                out["thumbs"] += f"<div>\u2026 {len(graph.outputs) - MAX_CHANNELS} more</div>"
    except Exception as e:
        out["errors"].append(f"channels: {type(e).__name__}: {e}")
    return out


def _display(graph: Any, preview: int, thumb: int) -> dict[str, Any]:
    key = (graph_key(graph), preview, thumb)
    with _lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    entry = _evaluate(graph, preview, thumb)
    with _lock:
        _cache[key] = entry
        while len(_cache) > CACHE_ENTRIES:
            _cache.popitem(last=False)
    return entry


def node_table(graph: Any) -> str:
    """HTML table of the graph's nodes (at most MAX_ROWS): id, type, the params and the
    inputs as written in the graph (links as ``id`` or ``id.output``)."""
    raw_nodes = (graph.raw or {}).get("nodes", {})
    rows = []
    for nid, node in list(graph.nodes.items())[:MAX_ROWS]:
        if raw_nodes:  # as written
            raw = raw_nodes.get(nid) if isinstance(raw_nodes.get(nid), dict) else {}
            params, inputs = raw.get("params", {}), raw.get("inputs", {})
        else:  # a Graph built in code: its validated values
            params, inputs = node.params, {k: str(v) for k, v in node.inputs.items()}
        cells = [nid, node.type,
                 ", ".join(f"{k}={_short(v)}" for k, v in (params or {}).items()),
                 ", ".join(f"{k} \u2190 {v}" if isinstance(v, str) else f"{k}={_short(v)}"
                           for k, v in (inputs or {}).items())]
        rows.append("<tr>" + "".join(f"<td style=\"text-align:left\">{html.escape(str(c))}"
                                     "</td>" for c in cells) + "</tr>")
    if len(graph.nodes) > MAX_ROWS:
        rows.append(f'<tr><td colspan="4">\u2026 {len(graph.nodes) - MAX_ROWS} more nodes'
                    "</td></tr>")
    head = "".join(f'<th style="text-align:left">{h}</th>'
                   for h in ("id", "type", "params set", "inputs"))
    return (f'<table class="texgraph-nodes" style="font-size:smaller"><tr>{head}</tr>'
            + "".join(rows) + "</table>")


def graph_html(graph: Any, preview: int = PREVIEW_SIZE, thumb: int = THUMB_SIZE) -> str:
    """A graph's rich display: name, preview, channel thumbnails, outputs, node table and
    any evaluation error. Never raises; evaluates once per graph content and sizes."""
    try:
        preview, thumb = clamp_size(preview), clamp_size(thumb)
        try:
            shown = _display(graph, preview, thumb)
        except Exception as e:  # e.g. a broken cache token
            shown = {"png": None, "thumbs": "", "errors": [f"{type(e).__name__}: {e}"]}
        name = html.escape(str(graph.name))
        desc = html.escape(str(graph.description or ""))
        parts = [f'<div class="texgraph-graph"><div><b>{name}</b> '
                 f"<small>{len(graph.nodes)} nodes</small>"
                 + (f"<br><small>{desc}</small>" if desc else "") + "</div>"]
        pics = ""
        if shown["png"]:
            pics += _figure(shown["png"], "preview", "preview")
        parts.append('<div style="display:flex;flex-wrap:wrap;align-items:flex-end">'
                     f"{pics}{shown['thumbs']}</div>")
        outputs = ", ".join(f"{ch} \u2190 {_short(v)}"
                            for ch, v in (graph.raw or {}).get("outputs", {}).items())
        if outputs:
            parts.append(f"<div><small>outputs: {html.escape(outputs)}</small></div>")
        for err in shown["errors"]:
            parts.append('<pre class="texgraph-error" style="color:#b00;white-space:pre-wrap">'
                         f"{html.escape(err)}</pre>")
        for w in graph.warnings[:MAX_ROWS]:
            parts.append(f"<div><small>warning: {html.escape(str(w))}</small></div>")
        parts.append(node_table(graph) + "</div>")
        return "".join(parts)
    except Exception as e:  # a repr never raises
        return f"<pre>texgraph: cannot display this graph: {html.escape(str(e))}</pre>"


def graph_png(graph: Any, preview: int = PREVIEW_SIZE) -> bytes | None:
    """A graph's preview as PNG bytes (None when it cannot be rendered); shares the cached
    evaluation with ``graph_html`` at the default thumbnail size."""
    try:
        png = _display(graph, clamp_size(preview), THUMB_SIZE)["png"]
        return png if isinstance(png, bytes) else None
    except Exception:  # a repr never raises
        return None
