"""Progressive preview benchmark: POST /api/render full pass against its coarse pass at 512^2.

Per graph: the factor the web page would choose, f = clamp(ceil(sqrt(t_full / 40 ms)), 1, 8)
from a pilot full pass's render time (web/preview.js coarseFactor), then RUNS rounds, each a
full pass and a coarse pass of the same freshly seeded graph (every seed param + the round,
so neither pass hits the engine cache; the geometry pass is warm, as during a drag), the
order alternating between rounds. Server times are the answer's stats: render_seconds (the
part a coarse pass shrinks: for it, the coarse render plus the upsampling) and
encode_seconds (the W x H PNG, the same work for both). RMSE: the coarse answer against the
full one, 8-bit codes of premultiplied RGBA. Medians over the rounds.

    python bench/progressive.py [--runs 7] [graph.json ...]   (default: marble, stone, and
        a 16-octave stress graph)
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
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fastapi.testclient import TestClient  # noqa: E402

from server import Settings, create_app  # noqa: E402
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


def premultiplied(png: bytes) -> np.ndarray:
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA")).astype(np.float64)
    return np.concatenate([img[..., :3] * img[..., 3:4] / 255.0, img[..., 3:4]], axis=-1)


def timed(client, graph, coarse=1):
    r = client.post("/api/render", json={"graph": graph, "width": SIZE, "height": SIZE,
                                         "coarse": coarse, "format": "json"})
    assert r.status_code == 200, r.text
    data = r.json()
    return base64.b64decode(data["image"]), data["stats"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("graphs", nargs="*")
    args = ap.parse_args()
    graphs = ([(Path(p).stem, json.loads(Path(p).read_text())) for p in args.graphs] or
              [(n, json.loads((ROOT / "examples" / f"{n}.json").read_text()))
               for n in ("marble", "stone")] + [("stress", STRESS)])
    rows = []
    with TestClient(create_app(Settings(warmup=False, timeout_s=900))) as c:
        for name, graph in graphs:
            for k in range(2):  # compile / load kernels and build the geometry passes
                timed(c, reseeded(graph, -10 - k))
                timed(c, reseeded(graph, -10 - k), 2)
            _, pilot = timed(c, reseeded(graph, -1))
            f = factor(pilot["render_seconds"] * 1000)
            res = {"full": [], "coarse": [], "full_enc": [], "coarse_enc": [], "rmse": [],
                   "ratio": [], "points": []}
            for k in range(args.runs):
                g = reseeded(graph, k)
                order = (1, f) if k % 2 == 0 else (f, 1)
                out = {p: timed(c, g, p) for p in order}
                (full_png, full), (coarse_png, coarse) = out[1], out[f]
                res["full"].append(full["render_seconds"] * 1000)
                res["coarse"].append(coarse["render_seconds"] * 1000)
                res["full_enc"].append(full["encode_seconds"] * 1000)
                res["coarse_enc"].append(coarse["encode_seconds"] * 1000)
                res["ratio"].append(full["render_seconds"] / coarse["render_seconds"])
                res["points"].append((full["points_shaded"], coarse["points_shaded"]))
                d = premultiplied(full_png) - premultiplied(coarse_png)
                res["rmse"].append(float(np.sqrt(np.mean(d * d))))
            med = {k: statistics.median(v) for k, v in res.items() if k != "points"}
            rows.append((name, f, med, res["points"][0]))
            print(name, f, {k: round(v, 2) for k, v in med.items()}, flush=True)
    print()
    print("| graph (512²) | factor | full pass render ms | coarse pass render ms | "
          "full / coarse | PNG encode ms (full, coarse) | points (full, coarse) | "
          "RMSE coarse vs full |")
    print("|---|---|---|---|---|---|---|---|")
    for name, f, m, pts in rows:
        print(f"| {name} | {f} | {m['full']:.0f} | {m['coarse']:.1f} | {m['ratio']:.1f}x | "
              f"{m['full_enc']:.0f}, {m['coarse_enc']:.0f} | {pts[0]:,}, {pts[1]:,} | "
              f"{m['rmse']:.1f} |")
    load = os.getloadavg()[0]
    print(f"\n{args.runs} interleaved rounds, medians; load average {load:.1f} on "
          f"{os.cpu_count()} CPUs; TEXGRAPH_THREADS={os.environ.get('TEXGRAPH_THREADS', '-')}")


if __name__ == "__main__":
    main()
