"""Load benchmark: bounded loopback load on the service, with latency, errors and memory.

Starts the service (``uvicorn server.main:app``) in a subprocess on a free 127.0.0.1 port,
waits for its kernel warm-up, then runs CLIENTS concurrent clients (threads, keep-alive
connections) for DURATION seconds over a fixed mix of requests on the example graphs:

* render   POST /api/render, an example at 96 x 96 (PNG)
* bake     POST /api/bake, an example at 64 x 64, every channel (JSON, base64 PNGs)
* edit     one float param of an example changed to a value never sent before, rendered
           or baked (only the edited node and its downstream evaluate)

Reported: requests/s (median of 5 equal time windows, and overall), p50/p95/p99 latency per
kind and overall, errors (any answer but 200 counts: must be 0, these are all valid
requests), the service's RSS (sampled every 0.1 s with psutil: peak, after the first 500
answers and after 5,000) and the engine cache's bytes against its limit (GET /api/health).
If DURATION ends before 5,000 answers, the run continues until there are 5,000 (at most
``--max-seconds``), so the memory criterion (RSS after 5,000 within 100 MB of RSS after 500)
is always checked. The peer is the same request made in-process (texgraph.api, one thread,
same cache size, including the PNG / JSON encoding), median of >= 5 runs of each example;
``ratio`` = service p50 / in-process median. ``--exporter`` adds a 17th client exporting a
1024^2 texture set of stone without pause (POST /api/export): compare the others' latency
with a run without it (per-client fairness, server/work.py).

``--workers 2 --kill-worker`` runs ``uvicorn --workers 2`` instead, SIGKILLs one worker
halfway through, and has the clients retry on connection errors and 503 (and open a new
connection per request, so that accepts spread over the workers: with keep-alive, a
replacement worker only gets connections opened after it started): it reports the
requests lost (must be 0), the retries, and how long uvicorn took to start a new worker
and until that worker held a client connection.

    python bench/load.py                              # 16 clients, 60 s (the issue's run)
    python bench/load.py --clients 4 --duration 5     # a quick run (still 5,000 requests)
    python bench/load.py --workers 2 --kill-worker    # the worker-kill run
    python bench/load.py --exporter                   # 16 clients plus one exporting
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import sys
import threading
import time
from pathlib import Path

import httpx
import psutil

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _bench import WINDOWS, edit_target, windows_rate  # noqa: E402

from server.process import ServerProcess  # noqa: E402

RSS_EARLY, RSS_LATE = 500, 5000
RSS_BOUND_MB = 100
MAX_REQUESTS_PER_CLIENT = 50_000  # the loops are bounded in count as well as in time
EXPORT_SIZE = 1024


# -- the request mix ----------------------------------------------------------------------
class Mix:
    """Deterministic request sequence; edits draw from a shared counter (never repeated)."""

    def __init__(self, seed: int = 1):
        self.graphs = {p.stem: json.loads(p.read_text())
                       for p in sorted((ROOT / "examples").glob("*.json"))}
        self.targets = {k: edit_target(g, 1e-7, 2_000_000, skip=("octaves",))
                        for k, g in self.graphs.items()}
        self.rng = random.Random(seed)
        self.lock = threading.Lock()
        self.counter = 0

    def next(self) -> tuple[str, str, dict]:
        with self.lock:
            kind = self.rng.choice(("render", "render", "bake", "edit", "edit"))
            name = self.rng.choice(sorted(self.graphs))
            self.counter += 1
            k = self.counter
            to_render = self.rng.random() < 0.5
        graph = self.graphs[name]
        if kind == "edit" and self.targets[name] is not None:
            nid, param, base, step = self.targets[name]
            graph = json.loads(json.dumps(graph))
            graph["nodes"][nid].setdefault("params", {})[param] = base + step * k
        elif kind == "edit":
            kind = "render"
        if kind == "render" or (kind == "edit" and to_render):
            return kind, "/api/render", {"graph": graph, "width": 96, "height": 96}
        return kind, "/api/bake", {"graph": graph, "width": 64, "height": 64}


# -- the server ------------------------------------------------------------------------------
def start_server(workers: int, cache_bytes: int, log: Path) -> ServerProcess:
    env = {"TEXGRAPH_CACHE_BYTES": str(cache_bytes), "TEXGRAPH_MAX_QUEUE": "64"}
    if workers > 1:  # the processes together use the cores, not each of them
        env.update(TEXGRAPH_MAX_CONCURRENT="1", TEXGRAPH_THREADS="1")
    return ServerProcess(workers=workers, env=env, log=log)


# -- the load --------------------------------------------------------------------------------
class Load:
    def __init__(self, server: ServerProcess, mix: Mix, clients: int, duration: float,
                 max_seconds: float, retry: bool, exporter: bool = False):
        self.server, self.mix = server, mix
        self.exporter = exporter
        self.exports: list[float] = []  # the exporter's answers, seconds (not in records)
        self.clients, self.duration, self.max_seconds = clients, duration, max_seconds
        self.retry = retry
        self.lock = threading.Lock()
        self.records: list[tuple[float, float, str]] = []  # (finished, seconds, kind)
        self.errors: list[str] = []
        self.retries = 0
        self.lost = 0
        self.rss_at: dict[int, int] = {}
        self.peak_rss = 0
        self.done = threading.Event()

    def _one(self, client: httpx.Client) -> httpx.Client:
        kind, endpoint, body = self.mix.next()
        data = json.dumps(body).encode()
        headers = {"content-type": "application/json"}
        if self.retry:  # a new connection per request: the kernel spreads them over workers
            headers["connection"] = "close"
        t0 = time.perf_counter()
        for attempt in range(30 if self.retry else 1):
            try:
                r = client.post(endpoint, content=data, headers=headers)
                if r.status_code == 200:
                    self._record(t0, kind)
                    return client
                if not (self.retry and r.status_code == 503):
                    with self.lock:
                        self.errors.append(f"{endpoint} {r.status_code}: {r.text[:200]}")
                    return client
            except httpx.TransportError as e:
                if not self.retry:
                    with self.lock:
                        self.errors.append(f"{endpoint}: {type(e).__name__}: {e}")
                    return client
                client.close()
                client = httpx.Client(base_url=self.server.url, timeout=120)
            with self.lock:
                self.retries += 1
            time.sleep(0.05 * (attempt + 1))
        with self.lock:
            self.lost += 1
            self.errors.append(f"{endpoint}: lost after 30 attempts")
        return client

    def _record(self, t0: float, kind: str) -> None:
        t1 = time.perf_counter()
        with self.lock:
            self.records.append((t1, t1 - t0, kind))
            n = len(self.records)
        if n in (RSS_EARLY, RSS_LATE):
            self.rss_at[n] = self.server.rss()

    def _client(self) -> None:
        client = httpx.Client(base_url=self.server.url, timeout=120)
        try:
            for _ in range(MAX_REQUESTS_PER_CLIENT):
                if self.done.is_set():
                    break
                client = self._one(client)
        finally:
            client.close()

    def _export(self) -> None:
        """One more client, on its own connection: a 1024^2 texture-set export of stone,
        again and again (server/work.py's turn-taking keeps it to its share)."""
        body = json.dumps({"graph": self.mix.graphs["stone"], "format": "textures",
                           "size": EXPORT_SIZE}).encode()
        with httpx.Client(base_url=self.server.url, timeout=300) as client:
            while not self.done.is_set():
                t0 = time.perf_counter()
                try:
                    r = client.post("/api/export", content=body,
                                    headers={"content-type": "application/json"})
                except httpx.TransportError as e:
                    with self.lock:
                        self.errors.append(f"/api/export: {type(e).__name__}: {e}")
                    return
                with self.lock:
                    if r.status_code == 200:
                        self.exports.append(time.perf_counter() - t0)
                    else:
                        self.errors.append(f"/api/export {r.status_code}: {r.text[:200]}")

    def _sample_rss(self) -> None:
        while not self.done.is_set():
            self.peak_rss = max(self.peak_rss, self.server.rss())
            time.sleep(0.1)

    def run(self, on_half=None) -> float:
        threads = [threading.Thread(target=self._client) for _ in range(self.clients)]
        if self.exporter:
            threads.append(threading.Thread(target=self._export))
        sampler = threading.Thread(target=self._sample_rss, daemon=True)
        self.t0 = time.perf_counter()
        sampler.start()
        for t in threads:
            t.start()
        half_done = on_half is None
        while True:
            time.sleep(0.05)
            elapsed = time.perf_counter() - self.t0
            if not half_done and elapsed >= self.duration / 2:
                half_done = True
                on_half()
            with self.lock:
                n = len(self.records)
            if elapsed >= self.max_seconds or (elapsed >= self.duration and n >= RSS_LATE):
                break
            if all(not t.is_alive() for t in threads):
                break
        self.done.set()
        for t in threads:
            t.join(timeout=180)
        self.peak_rss = max(self.peak_rss, self.server.rss())
        return time.perf_counter() - self.t0


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))] if s else float("nan")


def in_process_peer(mix: Mix, cache_bytes: int, runs: int = 7) -> dict[str, float]:
    """Median seconds of each kind in-process (one thread, a cache of the same size)."""
    from server.encode import channel_json, rgba8_png
    from texgraph import api
    from texgraph.core.engine import Engine

    engine = Engine(cache_bytes=cache_bytes)
    peer = Mix(seed=99)
    peer.counter = 10_000_000  # edits the service never saw
    out: dict[str, list[float]] = {"render": [], "bake": [], "edit": []}
    for g in peer.graphs.values():  # compile / load the kernels first
        api.bake(g, 16, 16, engine=Engine(1 << 20))
        api.render(g, None, 16, 16, output="srgb8", engine=Engine(1 << 20))
    while min(len(v) for v in out.values()) < runs * len(peer.graphs):
        kind, endpoint, body = peer.next()
        t0 = time.perf_counter()
        if endpoint == "/api/render":  # evaluation and encoding, as the service does
            rgba8_png(api.render(body["graph"], None, body["width"], body["height"],
                                 output="srgb8", engine=engine))
        else:
            images = api.bake(body["graph"], body["width"], body["height"], engine=engine)
            json.dumps({ch: channel_json(ch, arr) for ch, arr in images.items()})
        out[kind].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=16)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds (at least)")
    ap.add_argument("--max-seconds", type=float, default=600.0,
                    help="hard stop, even before 5,000 answers")
    ap.add_argument("--cache-mb", type=float, default=128.0,
                    help="TEXGRAPH_CACHE_BYTES (default: the service default, 128 MiB)")
    ap.add_argument("--workers", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--kill-worker", action="store_true",
                    help="SIGKILL one worker halfway through (needs --workers >= 2)")
    ap.add_argument("--no-peer", action="store_true", help="skip the in-process peer")
    ap.add_argument("--exporter", action="store_true",
                    help="one more client exporting a 1024^2 texture set continuously (its "
                         "answers are reported apart, not in the latency table)")
    args = ap.parse_args(argv)
    if args.kill_worker and args.workers < 2:
        ap.error("--kill-worker needs --workers 2 or more")
    cache_bytes = int(args.cache_mb * (1 << 20))
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"texgraph-load-{os.getpid()}.log"
    server = start_server(args.workers, cache_bytes, log)
    kill_info: dict = {}
    try:
        server.wait_ready()
        if args.workers > 1:
            deadline = time.monotonic() + 60
            while len(server.workers()) < args.workers and time.monotonic() < deadline:
                time.sleep(0.1)
        mix = Mix()
        load = Load(server, mix, args.clients, args.duration, args.max_seconds,
                    retry=args.kill_worker, exporter=args.exporter)

        def kill_one():
            before = {w.pid for w in server.workers()}
            victim = min(before)
            t_kill = time.perf_counter()
            os.kill(victim, signal.SIGKILL)
            kill_info.update(victim=victim, at=t_kill - load.t0)

            def watch():  # a new pid, then that process holding a client connection
                new = None
                while time.perf_counter() - t_kill < 120:
                    if new is None:
                        fresh = [w for w in server.workers() if w.pid not in before]
                        if fresh:
                            new = fresh[0]
                            kill_info["replaced_after"] = time.perf_counter() - t_kill
                    else:
                        try:
                            conns = new.net_connections(kind="tcp")
                        except psutil.Error:
                            conns = []
                        if any(c.status == psutil.CONN_ESTABLISHED and c.laddr
                               and c.laddr.port == server.port for c in conns):
                            kill_info["serving_after"] = time.perf_counter() - t_kill
                            return
                    time.sleep(0.02)

            threading.Thread(target=watch, daemon=True).start()

        seconds = load.run(kill_one if args.kill_worker else None)
        health = httpx.get(server.url + "/api/health", timeout=10).json()
    finally:
        server.stop()
    records = load.records
    print(f"texgraph load: {args.clients} clients, {seconds:.1f} s, uvicorn --workers "
          f"{args.workers}, cache {args.cache_mb:g} MiB, loopback ({os.cpu_count()} cores "
          "shared by clients and server)")
    peer = {} if args.no_peer or args.kill_worker else in_process_peer(mix, cache_bytes)
    print(f"{'kind':<8} {'requests':>8} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8} "
          f"{'direct ms':>9} {'ratio':>6}")
    for kind in ("render", "bake", "edit", "all"):
        sel = [s for _, s, k in records if kind in ("all", k)]
        if not sel:
            continue
        direct = peer.get(kind)
        d = f"{direct * 1e3:9.2f}" if direct else f"{'-':>9}"
        ratio = f"{pct(sel, 50) / direct:6.2f}" if direct else f"{'-':>6}"
        print(f"{kind:<8} {len(sel):>8} {pct(sel, 50) * 1e3:8.1f} {pct(sel, 95) * 1e3:8.1f} "
              f"{pct(sel, 99) * 1e3:8.1f} {d} {ratio}")
    if args.exporter:
        ex = load.exports
        print(f"exporter: {len(ex)} exports of {EXPORT_SIZE}^2 texture sets, p50 "
              f"{pct(ex, 50) if ex else float('nan'):.2f} s (one more client, not above)")
    rate = windows_rate([t for t, _, _ in records], load.t0, seconds)
    print(f"throughput: {rate:.1f} req/s (median of {WINDOWS} windows), "
          f"{len(records) / seconds:.1f} req/s overall; errors: {len(load.errors)}")
    for e in load.errors[:5]:
        print("  error:", e)
    mb = 1 / (1 << 20)
    early, late = load.rss_at.get(RSS_EARLY), load.rss_at.get(RSS_LATE)
    growth = (late - early) * mb if early and late else None
    print(f"service RSS: peak {load.peak_rss * mb:.0f} MB; after {RSS_EARLY} answers "
          f"{early * mb if early else float('nan'):.0f} MB; after {RSS_LATE} "
          f"{late * mb if late else float('nan'):.0f} MB; growth "
          f"{growth if growth is not None else float('nan'):+.0f} MB (bound {RSS_BOUND_MB})")
    cache = health.get("cache", {})
    print(f"engine cache: {cache.get('bytes', 0) * mb:.1f} MB of {cache_bytes * mb:.0f} MB, "
          f"{cache.get('items', '?')} entries (one worker's view)")
    ok = not load.errors
    if args.kill_worker:
        print(f"worker kill: pid {kill_info.get('victim')} at {kill_info.get('at', 0):.1f} s; "
              f"new worker started after {kill_info.get('replaced_after', float('nan')):.1f} s, "
              f"serving after {kill_info.get('serving_after', float('nan')):.1f} s; "
              f"retries {load.retries}; lost {load.lost}")
        ok = ok and load.lost == 0 and "serving_after" in kill_info
    else:
        ok = ok and growth is not None and growth <= RSS_BOUND_MB
        ok = ok and cache.get("bytes", 0) <= cache_bytes
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
