"""Time from "the service listens" to "the first preview is answered", as `make run` gives it.

Each run starts ``<repo>/.venv/bin/texgraph serve`` on a free loopback port in ``<repo>``
(default: this checkout, after `make warm`), polls the port until it accepts a connection,
and at once makes the web page's first requests for its default example (the first in
alphabetical order): GET /api/examples, GET /api/examples/NAME, then POST /api/render (384 x
384, the page's default scene, JSON answer) and POST /api/bake (96 x 96 thumbnails of the
graph's channels) at the same time, as the page does. Reported: seconds from listening to
each answer, per run, and the median; the target is the first preview within 3 s.

``--cold`` points TEXGRAPH_CACHE_DIR at a fresh folder (nothing compiled: what a user would
see without set-up's `texgraph warmup`). ``--make`` runs `make run` in ``<repo>`` instead
(set-up included, port 8000), as a user on a clean clone would. ``--ab NAME=VALUE`` runs
each round twice, as is and with that environment variable (e.g. a service setting,
``TEXGRAPH_WARMUP_HELPER=0``), interleaved, and reports both.

    python bench/first_preview.py [--repo DIR] [--runs 3] [--cold | --make] [--ab NAME=VALUE]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from server.process import free_port  # noqa: E402

TARGET_S = 3.0
SCENE = {"geometry": "sphere", "model": "blinn-phong", "exposure": 0.0,
         "lights": [{"type": "ambient", "intensity": 0.05},
                    {"type": "directional", "direction": [0.469846, -0.573576, -0.671010],
                     "intensity": 1.0}]}


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def one_run(repo: Path, cache_dir: str | None, make: bool = False,
            extra: dict[str, str] | None = None) -> dict[str, float]:
    port = 8000 if make else free_port()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | (extra or {})
    if cache_dir:
        env["TEXGRAPH_CACHE_DIR"] = cache_dir
    cmd = ["make", "run"] if make else [str(repo / ".venv" / "bin" / "texgraph"), "serve",
                                         "--port", str(port)]
    t_start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=repo, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        while not _listening(port):
            if proc.poll() is not None:
                raise RuntimeError("the service exited during start-up")
            time.sleep(0.01)
        t0 = time.perf_counter()
        url = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=url, timeout=600) as client:
            name = client.get("/api/examples").json()["examples"][0]["name"]
            graph = client.get(f"/api/examples/{name}").json()
            times: dict[str, float] = {}

            def post(what: str, body: dict) -> None:
                r = client.post(f"/api/{what}", json=body)
                r.raise_for_status()
                times[what] = time.perf_counter() - t0

            bake = {"graph": graph, "width": 96, "height": 96,
                    "channels": list(graph["outputs"]) or ["diffuse"], "format": "json"}
            thumbs = threading.Thread(target=post, args=("bake", bake))
            thumbs.start()
            post("render", {"graph": graph, "scene": SCENE, "width": 384, "height": 384,
                            "format": "json"})
            thumbs.join()
        return {"example": name, "start_to_listen": t0 - t_start, **times}
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # make and the service it started
        proc.wait(timeout=30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repo", type=Path, default=ROOT)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="fresh kernel cache for every run")
    ap.add_argument("--make", action="store_true", help="start the service with `make run`")
    ap.add_argument("--ab", metavar="NAME=VALUE",
                    help="also run every round with this environment variable, interleaved")
    args = ap.parse_args()
    variants: dict[str, dict[str, str]] = {"as is": {}}
    if args.ab:
        name, _, value = args.ab.partition("=")
        variants[args.ab] = {name: value}
    rows: dict[str, list[dict]] = {v: [] for v in variants}
    for _ in range(args.runs):
        for label, extra in variants.items():
            with tempfile.TemporaryDirectory() as tmp:
                rows[label].append(one_run(args.repo.resolve(), tmp if args.cold else None,
                                           args.make, extra))
    how = "make run" if args.make else "cold kernel cache" if args.cold else "warm kernel cache"
    met = True
    for label, rs in rows.items():
        print(f"first preview of {rs[0]['example']!r} ({how}, {args.repo}, {label})")
        print("| run | start -> listening s | listening -> preview s | "
              "listening -> thumbnails s |")
        print("|---|---|---|---|")
        for k, r in enumerate(rs, 1):
            print(f"| {k} | {r['start_to_listen']:.2f} | {r['render']:.2f} | {r['bake']:.2f} |")
        med = statistics.median(r["render"] for r in rs)
        met = met and med <= TARGET_S
        print(f"| median | {statistics.median(r['start_to_listen'] for r in rs):.2f} | "
              f"{med:.2f} | {statistics.median(r['bake'] for r in rs):.2f} |\n")
    print(f"target: first preview within {TARGET_S:g} s of listening: "
          f"{'met' if met else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
