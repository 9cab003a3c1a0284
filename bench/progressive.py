"""Progressive preview benchmark: POST /api/render full pass against its coarse pass at 512^2,
the coarse pass answered both ways: upsampled by the service to 512^2 ("upsample": true,
what the page asked before) and as the coarse grid itself ("upsample": false, what it asks
now whenever the factor divides the size: web/preview.js coarseBody).

Per graph: the factor the web page would choose, f = clamp(ceil(sqrt(t_full / 40 ms)), 1, 8)
from a pilot full pass's render time (web/preview.js coarseFactor), and the grid factor d,
the smallest of f..8 dividing 512 (gridFactor); then RUNS rounds, each a full pass, an
upsampled coarse pass of factor f and a grid coarse pass of factor d, each of a freshly
seeded graph (every seed param + the round and pass, so no pass hits the engine cache; the
geometry pass is warm, as during a drag), the order rotating between rounds. Server times are the
answer's stats: render_seconds (for the upsampled pass the coarse render plus the
upsampling) and encode_seconds (the answer's PNG); "server" is their sum. "answer" is the
whole request's wall time in-process (parsing, the job, base64 and JSON included, no
network), KB the JSON answer's size. RMSE: each coarse answer (the grid one upsampled here
as the browser would, server.coarse.upsample) against the full one, 8-bit codes of
premultiplied RGBA, on one more graph. Medians over the rounds.

    python bench/progressive.py [--runs 7] [--factor F] [graph.json ...]   (default: marble,
        stone, and a 16-octave stress graph; --factor forces f instead of the page's pick)
"""

from __future__ import annotations

import argparse
import base64
import io
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fastapi.testclient import TestClient  # noqa: E402

LOOPBACK = "http://127.0.0.1"  # a Host the service accepts (server/access.py)

from server import Settings, create_app  # noqa: E402
from server.coarse import upsample as upsample_grid  # noqa: E402
from texgraph.core.spec import REGISTRY  # noqa: E402

SIZE = 512
TARGET_MS = 40.0
STRESS = {"texgraph": 1, "name": "stress: two 16-octave fBm, one bumped", "nodes": {
    "a": {"type": "fbm", "params": {"octaves": 16, "scale": 9.0, "gain": 0.55, "seed": 3}},
    "b": {"type": "fbm", "params": {"octaves": 16, "scale": 5.0, "seed": 4}},
    "ramp": {"type": "color_ramp", "inputs": {"t": "a"},
             "params": {"stops": [[0.0, [0.1, 0.1, 0.2]], [1.0, [0.9, 0.7, 0.4]]]}}},
    "outputs": {"diffuse": "ramp", "height": "b"}}


def reseeded(graph: dict, k: int) -> dict:
    g = json.loads(json.dumps(graph))
    for node in g["nodes"].values():
        spec = REGISTRY[node["type"]]
        for p in spec.params:
            if p.kind == "seed":
                params = node.setdefault("params", {})
                params[p.name] = int(params.get(p.name, p.default)) + 1000 + k
    return g


def factor(full_ms: float) -> int:
    return min(8, max(1, math.ceil(math.sqrt(full_ms / TARGET_MS))))


def grid_factor(f: int) -> int | None:
    """web/preview.js gridFactor for a SIZE x SIZE view."""
    return next((d for d in range(max(2, f), 9) if SIZE % d == 0), None)


def premultiplied(img: np.ndarray) -> np.ndarray:
    img = img.astype(np.float64)
    return np.concatenate([img[..., :3] * img[..., 3:4] / 255.0, img[..., 3:4]], axis=-1)


def decoded(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def timed(client, graph, coarse=1, upsample=True):
    """(image as (H, W, 4) uint8 at SIZE^2, stats, wall ms, answer bytes)."""
    t0 = time.perf_counter()
    r = client.post("/api/render", json={"graph": graph, "width": SIZE, "height": SIZE,
                                         "coarse": coarse, "upsample": upsample,
                                         "format": "json"})
    wall = (time.perf_counter() - t0) * 1000
    assert r.status_code == 200, r.text
    data = r.json()
    img = decoded(base64.b64decode(data["image"]))
    if not upsample and coarse > 1:
        assert img.shape[:2] == (-(-SIZE // coarse),) * 2, img.shape
        img = upsample_grid(img, SIZE, SIZE, coarse)
    return img, data["stats"], wall, len(r.content)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--factor", type=int, default=None)
    ap.add_argument("graphs", nargs="*")
    args = ap.parse_args()
    graphs = ([(Path(p).stem, json.loads(Path(p).read_text())) for p in args.graphs] or
              [(n, json.loads((ROOT / "examples" / f"{n}.json").read_text()))
               for n in ("marble", "stone")] + [("stress", STRESS)])
    rows = []
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False, timeout_s=900))) as c:
        for name, graph in graphs:
            for k in range(2):  # compile / load kernels and build the geometry passes
                timed(c, reseeded(graph, -10 - k))
                for f in (2, 3, 4, 8):
                    timed(c, reseeded(graph, -10 - k), f)
                    timed(c, reseeded(graph, -10 - k), f, False)
            _, pilot, _, _ = timed(c, reseeded(graph, -1))
            # a graph the page gives no coarse pass (f = 1) is measured at f = 2
            f = args.factor or max(2, factor(pilot["render_seconds"] * 1000))
            d = grid_factor(f)
            kinds = {"full": (1, True), "up": (f, True), "grid": (d, False)}
            res: dict[str, list] = {}
            names = list(kinds)
            for k in range(args.runs):
                order = names[k % 3:] + names[:k % 3]
                # a graph of its own for each pass: the upsampled and the grid pass of one
                # graph and factor render the same points (the second from the engine cache)
                out = {n: timed(c, reseeded(graph, 3 * k + names.index(n)), *kinds[n])
                       for n in order}
                for n, (_, st, wall, size) in out.items():
                    render, enc = st["render_seconds"] * 1000, st["encode_seconds"] * 1000
                    for key, v in (("render", render), ("enc", enc), ("server", render + enc),
                                   ("wall", wall), ("kb", size / 1000),
                                   ("points", st["points_shaded"])):
                        res.setdefault(f"{n}_{key}", []).append(v)
            med = {k: statistics.median(v) for k, v in res.items()}
            g = reseeded(graph, -2)  # the RMSE: one graph, all three passes (untimed)
            full = premultiplied(timed(c, g)[0])
            for n in ("up", "grid"):
                diff = full - premultiplied(timed(c, g, *kinds[n])[0])
                med[f"{n}_rmse"] = float(np.sqrt(np.mean(diff * diff)))
            rows.append((name, f, d, med))
            print(name, f, d, {k: round(v, 1) for k, v in med.items()}, flush=True)
    print()
    print("| graph (512²) | answer | factor | points | render ms | encode ms | server ms "
          "(render + encode) | answer ms (in-process) | answer KB | RMSE vs full |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    labels = {"full": "full pass", "up": "coarse, upsampled (before)",
              "grid": "coarse, grid (after)"}
    for name, f, d, m in rows:
        for n, label in labels.items():
            points = f"{m[n + '_points']:,.0f}"
            rmse = f"{m[n + '_rmse']:.1f}" if n != "full" else "-"
            fac = {"full": 1, "up": f, "grid": d}[n]
            print(f"| {name} | {label} | {fac} | {points} | {m[n + '_render']:.1f} | "
                  f"{m[n + '_enc']:.1f} | {m[n + '_server']:.1f} | {m[n + '_wall']:.1f} | "
                  f"{m[n + '_kb']:.0f} | {rmse} |")
    load = os.getloadavg()[0]
    print(f"\n{args.runs} interleaved rounds, medians; load average {load:.1f} on "
          f"{os.cpu_count()} CPUs; TEXGRAPH_THREADS={os.environ.get('TEXGRAPH_THREADS', '-')}")


if __name__ == "__main__":
    main()
