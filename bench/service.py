"""Service benchmark: POST /api/render of a 256 x 256 marble preview over loopback.

Starts `texgraph serve` in a subprocess on a free loopback port, waits for its kernel
warm-up, then runs 4 concurrent clients for DURATION seconds per scenario:

* cold      every request evaluates the whole graph (server started with cache_bytes=0)
* warm      the same request again and again (the node results come from the cache)
* edit      one param of the node feeding ``diffuse`` changes on every request, as an
            editor's slider does (only that node and its downstream re-evaluate)

Throughput is the median over 5 equal windows; latencies are p50 / p99 over all requests.
The peer is the same render called in-process (texgraph.api.render, one thread, same cache
policy), median of >= 5 runs; ``ratio`` = service p50 / in-process p50.

    python bench/service.py [--duration 20] [--clients 4] [--size 256]
    (or TEXGRAPH_BENCH_SECONDS=4 python bench/service.py)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _bench import edit_target, windows_rate  # noqa: E402

from server.process import ServerProcess  # noqa: E402

MAX_REQUESTS = 100_000  # per client per scenario: the loops are bounded in count and time


def run_clients(url: str, make_body, clients: int, duration: float) -> dict:
    """Each client posts make_body(client, k) in a loop until the deadline."""
    lock = threading.Lock()
    samples: list[tuple[float, float]] = []  # (finish time, latency)
    stats: list[tuple[int, int]] = []
    errors: list[str] = []
    start = time.perf_counter() + 0.2
    end = start + duration

    def client(ci: int) -> None:
        with httpx.Client(base_url=url, timeout=60) as c:
            while time.perf_counter() < start:
                time.sleep(0.001)
            for k in range(MAX_REQUESTS):
                if time.perf_counter() >= end:
                    break
                t0 = time.perf_counter()
                r = c.post("/api/render", json=make_body(ci, k))
                t1 = time.perf_counter()
                if r.status_code != 200:
                    with lock:
                        errors.append(f"{r.status_code} {r.text[:200]}")
                    continue
                st = r.json()["stats"]
                with lock:
                    samples.append((t1, t1 - t0))
                    stats.append((st["nodes_evaluated"], st["nodes_cached"]))

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise SystemExit(f"{len(errors)} requests failed, e.g. {errors[0]}")
    lat = sorted(x for _, x in samples)
    return {"rps": windows_rate([t for t, _ in samples], start, duration),
            "p50": lat[len(lat) // 2] * 1e3,
            "p99": lat[min(len(lat) - 1, int(len(lat) * 0.99))] * 1e3, "n": len(lat),
            "evaluated": statistics.mean(s[0] for s in stats),
            "cached": statistics.mean(s[1] for s in stats)}


def in_process(graph: dict, size: int, scene: dict, mode: str, target) -> float:
    """Median ms of the same render called directly (the peer), >= 5 runs."""
    from texgraph import api
    from texgraph.core.engine import Engine

    engine = Engine(cache_bytes=0 if mode == "cold" else 256 << 20)
    g = json.loads(json.dumps(graph))
    nid, pname, base, step = target
    api.render(api.load(g), scene, size, size, output="srgb8", engine=engine)  # compile/fill
    times = []
    for k in range(7):
        if mode == "edit":
            g["nodes"][nid].setdefault("params", {})[pname] = base + step * (k + 1)
        t0 = time.perf_counter()
        api.render(api.load(g), scene, size, size, output="srgb8", engine=engine)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float,
                    default=float(os.environ.get("TEXGRAPH_BENCH_SECONDS", 20)))
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args()
    graph = json.loads((ROOT / "examples" / "marble.json").read_text())
    target = edit_target(graph, 1e-6, 4 * MAX_REQUESTS, start="diffuse")
    if target is None:
        raise SystemExit("no node with a bounded float param to edit")
    scene = {"geometry": "sphere"}
    print(f"graph: examples/marble.json; {args.size}x{args.size} render, {args.clients} "
          f"clients, {args.duration:g} s per scenario; edit: {target[0]}.params.{target[1]}")

    def body(g: dict) -> dict:
        return {"graph": g, "scene": scene, "width": args.size, "height": args.size,
                "format": "json"}

    def edited(ci: int, k: int) -> dict:
        g = json.loads(json.dumps(graph))
        nid, pname, base, step = target
        g["nodes"][nid].setdefault("params", {})[pname] = base + step * (1 + ci * MAX_REQUESTS
                                                                         + k)
        return body(g)

    rows = []
    for mode, cache in (("cold", 0), ("warm", None), ("edit", None)):
        server = ServerProcess(cli=True, env=None if cache is None else
                               {"TEXGRAPH_CACHE_BYTES": str(cache)})
        try:
            server.wait_ready()
            fixed = body(graph)
            make = edited if mode == "edit" else (lambda ci, k, b=fixed: b)
            httpx.post(server.url + "/api/render", json=fixed, timeout=120)  # fill / compile
            res = run_clients(server.url, make, args.clients, args.duration)
        finally:
            server.stop()
        res["direct"] = in_process(graph, args.size, scene, mode, target)
        rows.append((mode, res))

    head = (f"{'scenario':<10}{'req/s':>8}{'p50 ms':>9}{'p99 ms':>9}{'requests':>10}"
            f"{'evaluated':>11}{'cached':>8}{'direct p50':>12}{'ratio':>7}")
    print(head)
    print("-" * len(head))
    for mode, r in rows:
        print(f"{mode:<10}{r['rps']:>8.1f}{r['p50']:>9.1f}{r['p99']:>9.1f}{r['n']:>10}"
              f"{r['evaluated']:>11.1f}{r['cached']:>8.1f}{r['direct']:>10.1f}ms"
              f"{r['p50'] / r['direct']:>7.2f}")
    print("req/s: median of 5 windows; direct: in-process api.render, one thread, median of 7;"
          " ratio = service p50 / direct p50 (4 concurrent clients share the cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
