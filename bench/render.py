"""Preview-renderer benchmark: 512 x 512 sphere previews (median of RUNS runs per case).

Part 1 (always): the render pipeline with a fake ``evaluate`` that returns precomputed channel
arrays (what an engine cache hit costs at most), per stage, plus the same shading + compositing
+ sRGB encoding written in plain numpy (the peer, same inputs, same run) and the ratio.
Part 2: every example graph (or the given ones) warm, after a one-parameter graph edit, and
after a light-only scene edit.

    python bench/render.py [graph.json ...]   (default: examples/*.json; TEXGRAPH_THREADS
                                               bounds the kernel threads)
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph import load, render  # noqa: E402
from texgraph.core.channels import CHANNELS  # noqa: E402
from texgraph.renderer import load_scene, render_scene  # noqa: E402
from texgraph.renderer.geometry import CACHE  # noqa: E402
from texgraph.renderer.lights import pack_lights  # noqa: E402

RUNS = 7
SIZE = 512
STAGES = ("geometry", "evaluate", "shade", "post", "total")


class CachedEval:
    """Channel arrays computed once per (context key, channel), then returned as-is."""

    def __init__(self, **values):
        self.values = values
        self.memo = {}

    def __call__(self, ctx, channels):
        out = {}
        for c in channels:
            k = (ctx.key, c)
            if k not in self.memo:
                d = self.values.get(c, CHANNELS[c].default)
                if isinstance(d, str):  # a default naming another channel: its given value
                    d = self.values.get(d, CHANNELS[d].default)
                if callable(d):
                    a = d(ctx)
                else:
                    a = np.asarray(d, np.float32)
                    a = np.broadcast_to(a, (ctx.n,) + a.shape)
                self.memo[k] = np.ascontiguousarray(a, np.float32)
            out[c] = self.memo[k]
        return out, {"nodes_evaluated": 0, "nodes_cached": 1}


def _median_stats(fn, runs=RUNS):
    fn()  # warm-up (numba cache load, first geometry)
    rows = [fn() for _ in range(runs)]
    return {s: statistics.median(r[s] for r in rows) for s in STAGES}


def _row(name, t, extra=""):
    cells = " ".join(f"{t[s] * 1e3:8.2f}" for s in STAGES)
    fps = 1.0 / t["total"] if t["total"] > 0 else float("inf")
    print(f"{name:<34} {cells} {fps:8.1f} {extra}")


def _header(title):
    print(f"\n{title}")
    print(f"{'case':<34} " + " ".join(f"{s + ' ms':>8}" for s in STAGES) + f" {'fps':>8}")


def numpy_peer(gp, ch, scene, bg):
    """Blinn-Phong + composite + sRGB8 of the same visible points in plain float32 numpy."""
    n_ = gp.normal
    v = gp.view
    amb, rows = pack_lights(scene.lights)
    rgb = ch["emission"] + amb.astype(np.float32) * ch["ambient"]
    for r in rows:
        lv = np.broadcast_to(r[1:4].astype(np.float32), n_.shape)
        ndl = np.einsum("ij,ij->i", n_, lv)
        h = lv + v
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.maximum(np.einsum("ij,ij->i", n_, h), 0.0)
        spec = np.where(ndl > 0, ndh ** ch["shininess"], 0.0)[:, None]
        rgb = rgb + r[7:10].astype(np.float32) * ch["diffuse"] * np.maximum(ndl, 0)[:, None]
        rgb = rgb + r[10:13].astype(np.float32) * ch["specular"] * spec
    a = ch["opacity"][:, None]
    img = np.broadcast_to(np.asarray(bg, np.float32), (gp.width * gp.height, 3)).copy()
    sel = gp.pix2pt >= 0
    img[sel] = a * rgb + (1 - a) * img[sel]
    x = np.clip(img, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    out = np.empty((gp.width * gp.height, 4), np.uint8)
    out[:, :3] = np.floor(255 * y + 0.5)
    out[:, 3] = np.where(sel, 255, 0)
    return out


def part1():
    scene = load_scene({"lights": [{"type": "ambient", "intensity": 0.05},
                                   {"type": "directional", "direction": [1, -1, -1]}]})
    ev = CachedEval(specular=(0.5, 0.5, 0.5),
                    diffuse=lambda c: np.stack([c.uv[:, 0], c.uv[:, 1], 0.5 + 0 * c.uv[:, 0]],
                                               1).astype(np.float32),
                    height=lambda c: (0.02 * np.sin(40 * c.p[:, 0])).astype(np.float32))
    k = [0]

    def light_edit(gc=frozenset(), cold=False):
        def run():
            k[0] += 1
            if cold:
                CACHE.clear()
            s = scene.model_copy(update={"lights": [
                scene.lights[0], scene.lights[1].model_copy(
                    update={"intensity": (1.0 + 1e-3 * k[0],) * 3})]})
            _, st = render_scene(s, SIZE, SIZE, ev, graph_channels=gc, output="srgb8")
            return st["times"]
        return run

    _header(f"render pipeline, fake evaluate, {SIZE}x{SIZE} sphere, srgb8")
    _row("cold geometry (camera edit)", _median_stats(light_edit(cold=True)))
    t = _median_stats(light_edit())
    _row("light-only edit", t)
    _row("light-only edit + bump (3N height)", _median_stats(light_edit(frozenset({"height"}))))
    gp, _ = CACHE.get(scene.geometry, scene.camera, SIZE, SIZE)
    ch = {c: ev(gp.ctx, (c,))[0][c] for c in ("emission", "ambient", "diffuse", "specular",
                                             "shininess", "opacity")}
    peer = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        numpy_peer(gp, ch, scene, scene.background_rgb())
        peer.append(time.perf_counter() - t0)
    ours = t["shade"] + t["post"]
    p = statistics.median(peer)
    print(f"\nshade + post, {gp.n} visible points: ours {ours * 1e3:.2f} ms, numpy peer "
          f"{p * 1e3:.2f} ms, ratio peer/ours {p / ours:.1f}x")


def _edit_param(data: dict, k: int) -> dict:
    """A copy of the graph JSON with one float param of the first eligible node nudged."""
    import copy

    from texgraph.core.spec import REGISTRY

    data = copy.deepcopy(data)
    for node in data["nodes"].values():
        spec = REGISTRY.get(node.get("type"))
        if spec is None:
            continue
        for p in spec.params:
            if p.kind == "float":
                base = node.setdefault("params", {}).get(p.name, p.default)
                val = float(base) + 1e-4 * k
                if p.max is not None and val > p.max:
                    val = float(base) - 1e-4 * k
                node["params"][p.name] = val
                return data
    return data


def _bench_example(path: Path) -> None:
    data = json.loads(path.read_text())
    graph = load(path)
    scene = load_scene(None)
    k = [0]

    def warm():
        _, st = render(graph, scene, SIZE, SIZE, output="srgb8", return_stats=True)
        return st.times

    def graph_edit():
        k[0] += 1  # a new value every run, so the edited node really re-evaluates
        _, st = render(load(_edit_param(data, k[0])), scene, SIZE, SIZE, output="srgb8",
                       return_stats=True)
        return st.times

    def light_edit():
        k[0] += 1
        lights = [li.model_copy(update={"intensity": (1.0 + 1e-3 * k[0],) * 3})
                  if li.type == "directional" else li for li in scene.lights]
        _, st = render(graph, scene.model_copy(update={"lights": lights}), SIZE, SIZE,
                       output="srgb8", return_stats=True)
        return st.times

    for name, fn in (("warm", warm), ("one-param graph edit", graph_edit),
                     ("light-only edit", light_edit)):
        try:
            _row(f"{path.stem}: {name}", _median_stats(fn))
        except Exception as e:  # keep benchmarking the other graphs
            print(f"{path.stem}: {name}: failed: {type(e).__name__}: {e}")


def part2(paths: list[str]):
    examples = [Path(p) for p in paths] or sorted((ROOT / "examples").glob("*.json"))
    _header(f"example graphs, {SIZE}x{SIZE} sphere preview, srgb8 (engine: texgraph.render)")
    for path in examples:
        _bench_example(path)


if __name__ == "__main__":
    import os

    from texgraph.kernels.parallel import threads

    print(f"threads: {threads()} (TEXGRAPH_THREADS={os.environ.get('TEXGRAPH_THREADS')}), "
          f"median of {RUNS} runs")
    part1()
    part2(sys.argv[1:])
