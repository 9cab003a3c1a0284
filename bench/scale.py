"""Tiled bakes on Dask against the plain in-process bake (issue 16 §4), examples/stone.json.

Every bake runs in a fresh Python subprocess, so each peak RSS (``ru_maxrss``, a lifetime
peak) belongs to that one bake; each tiled run on worker processes gets a fresh
``distributed.LocalCluster`` (2 single-thread workers, ``TEXGRAPH_THREADS=1``, loopback),
started and warmed (numba kernels loaded on every worker) by this script before the client
subprocess calls ``bake_to_folder(..., scheduler=cluster.scheduler_address)``. Cases that
repeat are interleaved round by round (the order rotates each round) and reported as medians:
this 2-core machine is shared and noisy (the load average is printed with each part).

1. Throughput, W x H in ``--sizes`` (default 4096 and 16384), tile ``--tile`` (2048): the
   in-process ``texgraph.bake`` with the default kernel threads (the peer) and with
   ``TEXGRAPH_THREADS=1`` (the one-core rate that efficiency is measured against); tiled on
   the processes cluster; tiled with ``scheduler="threads"`` (one in-process worker, a thread
   per core). Seconds bake (tiles baked and written to Zarr, from connect to the last tile)
   and assemble (PNGs streamed from the Zarr data on the client), Msamples/s, speed-up over
   the in-process peer and efficiency = speed-up over one thread / cores; then the CPU of
   each (cores busy, kernel share, page faults) and the client's assembly by stage (Zarr
   read, encode_channel, png_codes, PNG filter + zlib + write). Sizes above 8192 get
   one tiled run on the processes cluster only (no in-process bake: the whole image would not
   fit in memory; the table says how much it would need, from the measured bytes/sample).
2. Peak RSS of every process: the in-process bake, the client and each worker of the tiled
   runs (from the manifest, checked against the cluster's own worker pids and their
   ``ru_maxrss`` asked through ``client.run``), and the bound they keep.
3. Tile-size sweep 512, 1024, 2048, 4096 on a 4096 x 4096 bake (processes cluster, zarr
   only): seconds, tiles, wall seconds per tile, worker seconds per tile, overhead vs the best;
   then one tile alone on one thread, stage by stage (bake_region, Zarr write, checksum).
4. Scheduler costs (in a fresh process): starting the cluster, warming fresh workers,
   ``client.map`` of N trivial tasks (us/task), one-at-a-time submit/result round trips, and
   the temp folder's write rate.
5. Variant batch (``texgraph.scale.batch.run_batch``, when that module exists): 256 seed
   variants at 256 x 256 on the processes cluster against a plain loop of ``texgraph.bake``
   with the same params in one process (variants/s).
6. What limits it: a paragraph worked out from the numbers above.

    python bench/scale.py [--quick] [--sizes 4096,16384] [--tile 2048] [--rounds 3]
        [--sweep 512,1024,2048,4096] [--sweep-size 4096] [--tasks 2000] [--variants 256]
        [--out FILE]
    (--quick: 4096 only, one round, 64 variants; --out also writes the tables as markdown)
"""

from __future__ import annotations

import argparse
import copy
import inspect
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

STONE = ROOT / "examples" / "stone.json"
WORKERS = 2
SWEEP = (512, 1024, 2048, 4096)
SWEEP_SIZE = 4096
BIG = 8192  # sizes above this: one tiled run on the processes cluster only
BATCH_SIZE = 256
VARY_NODE = "grains"  # its seed is what the batch varies
RSS_BOUND = 1.5 * 2**30  # what every process of a tiled bake should stay under
GiB, MiB = 2**30, 2**20

LINES: list[str] = []


OUT: list[Path] = []  # --out: rewritten after every line, so a killed run keeps its tables


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)
    if OUT:
        OUT[0].write_text("\n".join(LINES) + "\n")


def table(header: list[str], rows: list[list]) -> None:
    say("| " + " | ".join(header) + " |")
    say("|" + "|".join("---" for _ in header) + "|")
    for r in rows:
        say("| " + " | ".join(str(c) for c in r) + " |")
    say()


def load_avg() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def f(x, fmt=".2f", none="–"):
    return none if x is None else format(x, fmt)


def _noop(x):
    return x


# ---------------------------------------------------------------- child processes


def _peak_rss() -> int:
    import resource

    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _cpu() -> tuple[float, float, int]:
    """(user s, system s, minor page faults) of this process so far (all its threads)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime, r.ru_stime, r.ru_minflt


def _cpu_delta(a, b) -> tuple:
    return tuple(y - x for x, y in zip(a, b, strict=True))


def _sum(rows) -> tuple:
    return tuple(sum(r[i] for r in rows) for i in range(3))


class _Stages:
    """Seconds spent in some attributes (functions) of objects while active: each is wrapped,
    then restored. A generator function is timed per item it yields."""

    def __init__(self, targets):  # {stage name: (object, attribute)}
        self.targets, self.times = targets, {k: 0.0 for k in targets}

    def _wrap(self, name, fn):
        if inspect.isgeneratorfunction(fn):
            def gen(*a, **k):
                it = fn(*a, **k)
                while True:
                    t0 = time.perf_counter()
                    try:
                        item = next(it)
                    except StopIteration:
                        return
                    finally:
                        self.times[name] += time.perf_counter() - t0
                    yield item
            return gen

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.times[name] += time.perf_counter() - t0
        return timed

    def __enter__(self):
        self.saved = {k: getattr(o, a) for k, (o, a) in self.targets.items()}
        for k, (o, a) in self.targets.items():
            setattr(o, a, self._wrap(k, self.saved[k]))
        return self.times

    def __exit__(self, *exc):
        for k, (o, a) in self.targets.items():
            setattr(o, a, self.saved[k])


def _graph_variant(data: dict, k: int) -> dict:
    """Variant k of stone as ``run_batch(..., ["grains.seed=0..N-1"])`` builds it."""
    data = copy.deepcopy(data)
    data["nodes"][VARY_NODE].setdefault("params", {})["seed"] = k
    return data


def child_inproc(spec: dict) -> dict:
    import texgraph
    from texgraph.kernels.parallel import threads

    g = texgraph.load(STONE)
    texgraph.bake(g, 64, 64)  # load the kernels from the numba cache
    base = _peak_rss()
    c0, t0 = _cpu(), time.perf_counter()
    maps = texgraph.bake(g, spec["size"], spec["size"])
    dt, cpu = time.perf_counter() - t0, _cpu_delta(c0, _cpu())
    del maps
    return {"seconds": dt, "rss": _peak_rss(), "rss_base": base, "pid": os.getpid(),
            "threads": threads(), "cpu": cpu}


def _du(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def child_tiled(spec: dict) -> dict:
    import texgraph
    from texgraph.scale import bake_to_folder

    g = texgraph.load(STONE)
    if spec["scheduler"] == "threads":  # the workers are threads of this process: warm it
        texgraph.bake(g, 16, 16)
    from texgraph.images import pngstream
    from texgraph.scale import output

    folder = Path(spec["folder"])
    marks = {}
    spy = None  # a second client, only to read the workers' CPU at the bake's ends
    if "://" in spec["scheduler"]:
        from distributed import Client

        spy = Client(spec["scheduler"])

    def workers_cpu():
        return _sum(spy.run(_cpu).values()) if spy else (0.0, 0.0, 0)

    def on_tile(prog):
        if prog.done == prog.total:  # the bake part ends with the last tile
            marks["cpu_bake"] = _cpu_delta(c0, _cpu())
            marks["cpu_workers"] = _cpu_delta(w0, workers_cpu())

    stages = {"read Zarr bands": (output, "_bands"), "encode_channel": (output, "encode_channel"),
              "png_codes": (output, "png_codes"),
              "PNG filter + zlib + write": (pngstream.PNGStripWriter, "write")}
    w0, c0 = workers_cpu(), _cpu()
    with _Stages(stages) as times:
        m = bake_to_folder(g, spec["size"], spec["size"], folder, tile=spec["tile"],
                           formats=tuple(spec["formats"]), scheduler=spec["scheduler"],
                           on_tile=on_tile)
    tile_s = [json.loads(p.read_text())["seconds"] for p in (folder / ".tiles").glob("*.json")]
    sizes = {"zarr": sum(_du(p) for p in folder.glob("*.zarr")),
             "png": sum(_du(p) for p in folder.glob("*.png"))}
    return {"seconds": m["seconds"], "tiles": m["tiles"], "peak_rss": m["peak_rss"],
            "pid": os.getpid(), "tile_seconds": tile_s, "bytes": sizes,
            "cpu_bake": marks.get("cpu_bake"), "cpu_workers": marks.get("cpu_workers"),
            "cpu_total": _cpu_delta(c0, _cpu()), "assembly": times}


def child_loop(spec: dict) -> dict:
    """The batch's peer: the same variants baked one after another in this process, then
    (timed apart) their PNGs encoded and written as run_batch's workers write them."""
    import texgraph
    from texgraph.core.fileio import write_atomic
    from texgraph.images.imagecodec import encode_png
    from texgraph.images.maps import encode_channel

    data = json.loads(STONE.read_text())
    texgraph.bake(texgraph.load(data), 16, 16)
    bake = write = 0.0
    with tempfile.TemporaryDirectory(prefix="texgraph-loop-") as folder:
        for k in range(spec["variants"]):
            t0 = time.perf_counter()
            maps = texgraph.bake(texgraph.load(_graph_variant(data, k)), spec["size"],
                                 spec["size"])
            t1 = time.perf_counter()
            d = Path(folder) / f"{k:04d}"
            d.mkdir()
            for name, arr in maps.items():
                pixels, bits, srgb, _ = encode_channel(name, arr)
                write_atomic(d / f"{name}.png", encode_png(pixels, bits, srgb))
            bake += t1 - t0
            write += time.perf_counter() - t1
    return {"seconds": bake, "write": write, "rss": _peak_rss()}


def child_batch(spec: dict) -> dict:
    from texgraph.scale.batch import run_batch

    n = spec["variants"]
    r = run_batch(str(STONE), [f"{VARY_NODE}.seed=0..{n - 1}"], width=spec["size"],
                  scheduler=spec["scheduler"], out_dir=spec["folder"])
    return {"seconds": r["seconds"], "peak_rss": r["peak_rss"], "count": r["count"],
            "baked": r["baked"], "pid": os.getpid(), "bytes": _du(Path(spec["folder"]))}


def child_sched(spec: dict) -> dict:
    """Part 4 in a fresh interpreter: cluster start, warm, N trivial tasks, round trips."""
    cl = Cluster()
    try:
        c = cl.client
        c.gather(c.map(_noop, range(100), pure=False))  # warm-up
        maps, trips = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            c.gather(c.map(_noop, range(spec["tasks"]), pure=False))
            maps.append((time.perf_counter() - t0) / spec["tasks"])
            t0 = time.perf_counter()
            for i in range(100):
                c.submit(_noop, i, pure=False).result()
            trips.append((time.perf_counter() - t0) / 100)
    finally:
        cl.close()
    return {"start": cl.start_s, "warm": cl.warm_s, "maps": maps, "trips": trips,
            "disk": disk_rate()}


def child_tile_parts(spec: dict) -> dict:
    """One tile as a worker runs it (texgraph.scale.tiles.run_tile), alone in this process
    on one thread, stage by stage."""
    import numpy as np

    from texgraph.scale import output
    from texgraph.scale.tiles import bake_region, checksum, make_job, plan

    size, tile = spec["size"], spec["tile"]
    job = make_job(STONE, size, size)
    t = plan(size, size, tile)[0]
    bake_region(job, (0, 0, 4, 4))
    times = {}
    with tempfile.TemporaryDirectory(prefix="texgraph-tile-") as d:
        output.create_arrays(Path(d), job, tile, overwrite=True)
        import zarr

        t0 = time.perf_counter()
        arrays = bake_region(job, t.region)
        times["bake_region"] = time.perf_counter() - t0
        times["Zarr write (zstd)"] = times["checksum"] = times["min/max"] = 0.0
        for ch, arr in arrays.items():
            t0 = time.perf_counter()
            z = zarr.open_array(os.path.join(d, f"{ch}.zarr"), mode="r+")
            z[t.y0:t.y0 + t.h, t.x0:t.x0 + t.w] = arr
            t1 = time.perf_counter()
            checksum(arr)
            t2 = time.perf_counter()
            float(np.min(arr)), float(np.max(arr))
            t3 = time.perf_counter()
            times["Zarr write (zstd)"] += t1 - t0
            times["checksum"] += t2 - t1
            times["min/max"] += t3 - t2
    return {"times": times, "samples": t.w * t.h}


CHILDREN = {"inproc": child_inproc, "tiled": child_tiled, "loop": child_loop,
            "batch": child_batch, "sched": child_sched, "tile_parts": child_tile_parts}


def run_child(spec: dict, env: dict | None = None) -> dict:
    """Run one case in a fresh interpreter; its RESULT line as a dict."""
    full = dict(os.environ)
    full.update(env or {})
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                        json.dumps(spec)], cwd=ROOT, env=full, capture_output=True, text=True)
    for line in r.stdout.splitlines()[::-1]:
        if line.startswith("RESULT "):
            out = json.loads(line[7:])
            out["load"] = load_avg()
            return out
    raise RuntimeError(f"case {spec} failed (exit {r.returncode}):\n{r.stderr[-3000:]}")


# ---------------------------------------------------------------- the processes cluster


class Cluster:
    """A fresh LocalCluster of WORKERS single-thread worker processes, warmed for stone."""

    def __init__(self, warm_size: int = 4096):
        from distributed import Client, LocalCluster

        from texgraph.scale.cluster import warm
        from texgraph.scale.tiles import make_job

        t0 = time.perf_counter()
        self.cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                                    host="127.0.0.1", dashboard_address=None,
                                    env={"TEXGRAPH_THREADS": "1"}, silence_logs=40)
        self.client = Client(self.cluster)
        self.client.wait_for_workers(WORKERS)
        self.start_s = time.perf_counter() - t0
        self.address = self.cluster.scheduler_address
        self.pids = set(self.client.run(os.getpid).values())
        t0 = time.perf_counter()
        warm(self.client, make_job(STONE, warm_size, warm_size))
        self.warm_s = time.perf_counter() - t0

    def worker_rss(self) -> dict[int, int]:
        from texgraph.scale.tiles import peak_rss

        pids = self.client.run(os.getpid)
        rss = self.client.run(peak_rss)
        return {pids[a]: rss[a] for a in pids}

    def close(self) -> None:
        self.client.close()
        self.cluster.close()


STARTS: list[float] = []
WARMS: list[float] = []


def tiled(size: int, tile: int, scheduler: str, formats=("zarr", "png")) -> dict:
    """One tiled bake in a client subprocess; on a fresh processes cluster when scheduler
    is "processes" (pids and RSS checked against the cluster), else as given."""
    folder = tempfile.mkdtemp(prefix="texgraph-scale-")
    cl = None
    try:
        spec = {"size": size, "tile": tile, "formats": list(formats),
                "folder": str(Path(folder) / "out")}
        if scheduler == "processes":
            cl = Cluster()
            STARTS.append(cl.start_s)
            WARMS.append(cl.warm_s)
            spec["scheduler"] = cl.address
        else:
            spec["scheduler"] = scheduler
        r = run_child({"kind": "tiled", **spec})
        r["kind"] = scheduler
        if cl is not None:
            r["cluster_pids"] = sorted(cl.pids)
            r["checked_rss"] = cl.worker_rss()
        return r
    finally:
        if cl is not None:
            cl.close()
        shutil.rmtree(folder, ignore_errors=True)


def inproc(size: int, nthreads: int | None) -> dict:
    env = {"TEXGRAPH_THREADS": str(nthreads)} if nthreads else {}
    r = run_child({"kind": "inproc", "size": size}, env)
    r["kind"] = "inproc1" if nthreads == 1 else "inproc"
    return r


def mem_available() -> int:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


# ---------------------------------------------------------------- part 1 and 2


def rotate(xs: list, k: int) -> list:
    k %= len(xs)
    return xs[k:] + xs[:k]


def _cases(results: dict, sizes: list[int]):
    """(size, samples, case, runs or None) for every size and bake case of part 1, in the
    tables' order."""
    for size in sizes:
        for case in ("inproc", "inproc1", "processes", "threads"):
            yield size, size * size, case, results[size].get(case)


def part12(sizes: list[int], tile: int, rounds: int, ctx: dict) -> None:
    results: dict[int, dict[str, list]] = {}
    bytes_per_sample = None
    for size in sizes:
        res = results.setdefault(size, {})
        n = size * size
        if size > BIG:
            print(f"[{size}^2: one tiled run on the processes cluster, tile {tile}; this "
                  "takes a while]", flush=True)
            res["processes"] = [tiled(size, tile, "processes")]
            continue
        need = n * (bytes_per_sample or 800)
        cases = ["inproc", "processes", "inproc1", "threads"]
        if need > 0.8 * mem_available():
            print(f"[{size}^2: in-process bake skipped: needs ~{need / GiB:.0f} GiB, "
                  f"{mem_available() / GiB:.0f} GiB available]", flush=True)
            cases = ["processes", "threads"]
        for r in range(rounds):
            for case in rotate(cases, r):
                print(f"[{size}^2 round {r + 1}/{rounds}: {case}]", flush=True)
                if case == "inproc":
                    out = inproc(size, None)
                elif case == "inproc1":
                    out = inproc(size, 1)
                else:
                    out = tiled(size, tile, case)
                res.setdefault(case, []).append(out)
        if "inproc" in res:
            bytes_per_sample = med((x["rss"] - x["rss_base"]) / n for x in res["inproc"])
    ctx["part1"] = results
    ctx["bytes_per_sample"] = bytes_per_sample

    # the in-process rates (samples/s) every speed-up is measured against
    peer = one = None
    peer_threads = None
    for size in sizes:
        res = results[size]
        if "inproc" in res:
            peer = med(size * size / x["seconds"] for x in res["inproc"])
            peer_threads = res["inproc"][0]["threads"]
        if "inproc1" in res:
            one = med(size * size / x["seconds"] for x in res["inproc1"])
    ctx["peer_rate"], ctx["one_rate"], ctx["peer_threads"] = peer, one, peer_threads
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    ctx["cores"] = cores

    say(f"## 1. Throughput: examples/stone.json, tile {tile}, medians of {rounds} interleaved "
        "rounds (one run above 8192^2)")
    say()
    say(f"Speed-up is over the in-process `texgraph.bake` ({peer_threads} kernel threads), "
        f"efficiency = speed-up over the one-thread in-process bake / {cores} cores "
        f"(= 1.0 when {cores} cores do {cores}x one core's work). Sizes without an "
        "in-process run are compared with the 4096^2 rates (a sample costs the same at any "
        "size). Msamples/s (total) includes PNG assembly; the in-process bake writes no files.")
    say()
    names = {"inproc": f"in-process texgraph.bake ({peer_threads} threads)",
             "inproc1": "in-process texgraph.bake (TEXGRAPH_THREADS=1)",
             "processes": f"tiled, LocalCluster {WORKERS} procs x 1 thread",
             "threads": 'tiled, scheduler="threads"'}
    workers_of = {"inproc": peer_threads, "inproc1": 1, "processes": WORKERS,
                  "threads": f"1 x {cores} thr"}
    rows = []
    for size, n, case, runs in _cases(results, sizes):
        if not runs:
            if case == "inproc":
                need = n * (bytes_per_sample or 500)
                bps = f(bytes_per_sample, ".0f")
                rows.append([f"{size}^2", names[case], "–", "not run: the whole image "
                             f"needs ~{need / 1e9:.0f} GB (measured {bps} B/sample)",
                             "", "", "", "", "", "", "", ""])
            elif size > BIG and case == "threads":
                rows.append([f"{size}^2", names[case], "–", "not run (one run at this "
                             "size)", "", "", "", "", "", "", "", ""])
            continue
        if case.startswith("inproc"):
            bake = med(x["seconds"] for x in runs)
            asm, total = None, bake
        else:
            bake = med(x["seconds"]["bake"] for x in runs)
            asm = med(x["seconds"]["assemble"] for x in runs)
            total = med(x["seconds"]["total"] for x in runs)
        rate = n / bake
        up = rate / peer if peer else None
        eff = rate / one / cores if one else None
        rows.append([f"{size}^2", names[case], workers_of[case], f(bake, ".1f"),
                     f(asm, ".1f"), f(total, ".1f"), f(rate / 1e6), f(n / total / 1e6),
                     f(up), f(eff), len(runs), f(med(x["load"] for x in runs), ".1f")])
    table(["size", "run", "workers", "bake s", "assemble s", "total s", "Msamples/s (bake)",
           "Msamples/s (total)", "speed-up vs in-process", "efficiency", "runs",
           "load avg"], rows)

    # ---- 1b: where the seconds go
    say("CPU of the bake part (in-process: the bake; tiled: the workers' CPU, their Dask "
        "threads included, plus the client's, from the call to the last tile; getrusage), "
        "cores busy = CPU s / wall s, sys % = the kernel's share, minor page faults per "
        "sample, and the client's assembly seconds by stage (the rest: opening arrays, the "
        "manifest):")
    say()
    rows = []
    for size, n, case, runs in _cases(results, sizes):
        if not runs:
            continue
        cpus, walls = [], []
        for x in runs:
            if case.startswith("inproc"):
                c, w = x["cpu"], x["seconds"]
            else:
                c = _sum([x.get("cpu_bake") or (0.0, 0.0, 0),
                          x.get("cpu_workers") or (0.0, 0.0, 0)])
                w = x["seconds"]["bake"]
            cpus.append(c)
            walls.append(w)
        tot = [u + k for u, k, _ in cpus]
        ctx.setdefault("cpu", {})[(size, case)] = (
            med(t / w for t, w in zip(tot, walls, strict=True)),
            med(k / (u + k) for u, k, _ in cpus), med(t / n for t in tot))
        row = [f"{size}^2", names[case], f(med(tot), ".1f"),
               f(med(t / w for t, w in zip(tot, walls, strict=True))),
               f(med(k / (u + k) * 100 for u, k, _ in cpus), ".0f"),
               f(med(t / n * 1e6 for t in tot), ".1f"),
               f(med(m / n for _, _, m in cpus), ".3f")]
        if case.startswith("inproc"):
            row += ["–"] * 5
        else:
            st = {k: med(x["assembly"][k] for x in runs) for k in runs[0]["assembly"]}
            asm = med(x["seconds"]["assemble"] for x in runs)
            row += [f(st[k], ".1f") for k in st] + [f(asm - sum(st.values()), ".1f")]
        rows.append(row)
    stage_names = ["read Zarr bands", "encode_channel", "png_codes",
                   "PNG filter + zlib + write"]
    table(["size", "run", "CPU s (bake)", "cores busy", "sys %", "CPU us/sample",
           "minor faults/sample",
           *(f"assemble: {k} s" for k in stage_names), "assemble: rest s"], rows)

    # ---- part 2
    say(f"## 2. Peak RSS per process (ru_maxrss), tile {tile}")
    say()
    rows = []
    worst = {}
    pid_ok = True
    for size in sizes:
        res = results[size]
        for case in ("inproc", "inproc1"):
            for x in res.get(case, [])[:1]:
                rows.append([f"{size}^2", names[case], x["pid"], "the whole bake",
                             f(x["rss"] / MiB, ".0f"),
                             f"{(x['rss'] - x['rss_base']) / (size * size):.0f} B/sample "
                             f"over {x['rss_base'] / MiB:.0f} MiB at start"])
        for case in ("processes", "threads"):
            runs = res.get(case)
            if not runs:
                continue
            x = max(runs, key=lambda x: max([x["peak_rss"]["client"],
                                              *x["peak_rss"]["workers"].values()]))
            client = x["peak_rss"]["client"]
            note = ("client and worker are one process" if case == "threads" else
                    "submits, records tiles, assembles PNGs")
            rows.append([f"{size}^2", names[case], x["pid"], "client", f(client / MiB, ".0f"),
                         note])
            sizes_seen = [client]
            if case == "processes":
                for pid, rss in sorted(x["peak_rss"]["workers"].items()):
                    own = int(pid) in x["cluster_pids"] and int(pid) != x["pid"]
                    pid_ok &= own
                    check = x["checked_rss"].get(int(pid), x["checked_rss"].get(pid))
                    rows.append([f"{size}^2", names[case], pid, "worker", f(rss / MiB, ".0f"),
                                 ("pid is a cluster worker" if own else "PID NOT A WORKER")
                                 + (f"; client.run ru_maxrss {check / MiB:.0f} MiB"
                                    if check else "")])
                    sizes_seen.append(rss)
                worst[size] = (max(sizes_seen), max(x["peak_rss"]["workers"].values()),
                               client)
            else:
                pids = set(x["peak_rss"]["workers"])
                rows.append([f"{size}^2", names[case], ", ".join(sorted(pids)), "worker(s)",
                             "(= client)", "reported pid = client pid"
                             if pids == {str(x["pid"])} else "pids differ from the client"])
    table(["size", "run", "pid", "process", "peak RSS MiB", "note"], rows)
    for size, (w, wk, cl) in worst.items():
        ok = "holds" if w < RSS_BOUND else "DOES NOT HOLD"
        say(f"Bound, {size}^2 with {tile}^2 tiles on {WORKERS} worker processes: every process "
            f"< {w / GiB:.2f} GiB (workers {wk / GiB:.2f} GiB, client {cl / GiB:.2f} GiB); "
            f"the {RSS_BOUND / GiB:.1f} GiB bound {ok}.")
    say("Worker pids in the manifests are the cluster's own worker pids: "
        + ("yes, every one" if pid_ok else "NO (see the table)") + ".")
    for size in worst:
        rows = min(tile, 1024)  # texgraph.scale.output.BAND
        band = rows * size * 12
        say(f"At {size}^2 the client's assembly holds a band of {rows} rows of an RGB channel "
            f"({rows} x {size} x 12 B = {band / MiB:.0f} MiB), filled chunk by chunk; the "
            f"client peaks at {worst[size][2] / MiB:.0f} MiB: its memory grows with W, not "
            "with the image.")
    if bytes_per_sample:
        say(f"The in-process bake peaks at about {bytes_per_sample:.0f} bytes per sample, so "
            f"16384^2 whole would need ~{bytes_per_sample * 16384**2 / 1e9:.0f} GB.")
    say()


# ---------------------------------------------------------------- part 3


def part3(rounds: int, ctx: dict, sweep=SWEEP, size: int = SWEEP_SIZE) -> None:
    res: dict[int, list] = {}
    for r in range(rounds):
        for t in rotate(list(sweep), r):
            print(f"[sweep round {r + 1}/{rounds}: tile {t}]", flush=True)
            res.setdefault(t, []).append(tiled(size, t, "processes", ("zarr",)))
    n = size * size
    secs = {t: med(x["seconds"]["bake"] for x in res[t]) for t in sweep}
    best = min(secs.values())
    ctx["sweep"] = secs
    ctx["sweep_runs"] = res
    ctx["sweep_size"] = size
    say(f"## 3. Tile-size sweep: {size}^2 stone, processes cluster ({WORKERS} x 1 "
        f"thread), zarr only, medians of {rounds} interleaved rounds")
    say()
    say("Wall s/tile = bake seconds / tiles (with 2 workers in parallel); worker s/tile = the "
        "median of the tiles' own seconds (bake + Zarr write inside the worker); one-core "
        "bake s/tile = tile samples / the in-process one-thread rate of part 1.")
    say()
    rows = []
    for t in sweep:
        xs = res[t]
        tiles = xs[0]["tiles"]["total"]
        wts = med(med(x["tile_seconds"]) for x in xs)
        pred = min(t, size) ** 2 / ctx["one_rate"] if ctx.get("one_rate") else None
        rows.append([t, tiles, f(secs[t], ".1f"), f(secs[t] / tiles, ".3f"), f(wts, ".3f"),
                     f(pred, ".3f"), f(n / secs[t] / 1e6), f"{(secs[t] / best - 1) * 100:+.0f}%",
                     f(med(max(x["checked_rss"].values()) for x in xs) / MiB, ".0f"),
                     f(med(x["load"] for x in xs), ".1f")])
    table(["tile", "tiles", "bake s", "wall s/tile", "worker s/tile", "one-core bake s/tile",
           "Msamples/s",
           "overhead vs best", "worker peak RSS MiB", "load avg"], rows)
    t = ctx.get("tile", 2048)
    print(f"[one {t}^2 tile alone, stage by stage]", flush=True)
    tp = run_child({"kind": "tile_parts", "size": size, "tile": t}, {"TEXGRAPH_THREADS": "1"})
    ctx["tile_parts"] = tp
    total = sum(tp["times"].values())
    say(f"One {t}^2 tile ({tp['samples'] / 1e6:.1f} Msamples) as a worker runs it, alone on one "
        f"thread in a fresh process (load average {tp['load']:.1f}), one run:")
    say()
    table(["stage", "seconds", "share"], [[k, f(v), f"{v / total:.0%}"]
                                          for k, v in tp["times"].items()]
          + [["total", f(total), "100%"]])


# ---------------------------------------------------------------- part 4


DISK_MB = 256


def disk_rate() -> float:
    """MiB/s of writing DISK_MB MiB of incompressible bytes (+ fsync) where the bakes write."""
    import numpy as np

    block = np.random.default_rng(0).integers(0, 256, 4 * MiB, np.uint8).tobytes()
    with tempfile.TemporaryDirectory(prefix="texgraph-disk-") as d:
        t0 = time.perf_counter()
        with open(Path(d) / "x", "wb") as fh:
            for _ in range(DISK_MB // 4):
                fh.write(block)
            fh.flush()
            os.fsync(fh.fileno())
        return DISK_MB / (time.perf_counter() - t0)


def part4(ntasks: int, ctx: dict) -> None:
    print("[scheduler costs]", flush=True)
    r = run_child({"kind": "sched", "tasks": ntasks})
    STARTS.append(r["start"])
    WARMS.append(r["warm"])
    maps, trips = r["maps"], r["trips"]
    ctx["disk"] = r["disk"]
    ctx["task_us"] = med(maps) * 1e6
    ctx["trip_us"] = med(trips) * 1e6
    ctx["start_s"] = med(STARTS)
    ctx["warm_s"] = med(WARMS)
    say(f"## 4. Scheduler costs: LocalCluster of {WORKERS} worker processes x 1 thread, "
        f"loopback (tasks timed in a fresh process, load average {r['load']:.1f})")
    say()
    table(["what", "median", "min", "max", "samples"], [
        ["cluster start (LocalCluster + Client, workers up), every cluster of this run, s",
         f(med(STARTS)), f(min(STARTS)), f(max(STARTS)), len(STARTS)],
        ["first warm of fresh workers (numba cache load, stone), s", f(med(WARMS)),
         f(min(WARMS)), f(max(WARMS)), len(WARMS)],
        [f"client.map of {ntasks} trivial tasks + gather, us/task", f(ctx["task_us"], ".0f"),
         f(min(maps) * 1e6, ".0f"), f(max(maps) * 1e6, ".0f"), len(maps)],
        ["submit + result one at a time (round trip), us/task", f(ctx["trip_us"], ".0f"),
         f(min(trips) * 1e6, ".0f"), f(max(trips) * 1e6, ".0f"), f"{len(trips)} x 100"],
        [f"disk write (the temp folder, {DISK_MB} MiB + fsync), MiB/s", f(ctx["disk"], ".0f"),
         "", "", 1],
    ])


# ---------------------------------------------------------------- part 5


def _find_batch():
    """(run_batch, None), or (None, why this part is skipped)."""
    try:
        from texgraph.scale import batch
    except ImportError as exc:
        if getattr(exc, "name", "") == "texgraph.scale.batch":
            return None, "texgraph.scale.batch does not exist yet"
        return None, f"texgraph.scale.batch does not import ({exc})"
    fn = getattr(batch, "run_batch", None)
    if fn is None:
        return None, "texgraph.scale.batch has no run_batch yet"
    params = inspect.signature(fn).parameters
    missing = [p for p in ("graph", "varies", "width", "scheduler", "out_dir") if p not in params]
    if missing:
        return None, (f"run_batch{inspect.signature(fn)} does not take {', '.join(missing)} "
                      "(this bench calls run_batch(graph, varies, width=, scheduler=, "
                      "out_dir=))")
    return fn, None


def part5(variants: int, rounds: int, ctx: dict) -> None:
    say(f"## 5. Variant batch: {variants} variants of stone ({VARY_NODE}.seed=0..{variants - 1}) "
        f"at {BATCH_SIZE}^2")
    say()
    fn, why = _find_batch()
    ctx["batch"] = None
    if fn is None:
        say(f"Skipped: {why}. This part runs once it does.")
        say()
        return
    say(f"`run_batch{inspect.signature(fn)}`, called as `run_batch('examples/stone.json', "
        f"['{VARY_NODE}.seed=0..{variants - 1}'], width={BATCH_SIZE}, "
        "scheduler=cluster.scheduler_address, out_dir=TMP)` from a client subprocess on a "
        f"fresh, warmed LocalCluster ({WORKERS} procs x 1 thread). Each variant is a whole "
        "bake written as PNGs (plus a thumbnail on the client's contact sheet); the peer bakes "
        "the same graphs in a loop in one process (default threads), and its PNG encoding + "
        f"writing is timed apart. Medians of {rounds} interleaved rounds.")
    say()
    loops, batches = [], []
    for r in range(rounds):
        for case in rotate(["loop", "batch"], r):
            print(f"[batch round {r + 1}/{rounds}: {case}]", flush=True)
            if case == "loop":
                loops.append(run_child({"kind": "loop", "variants": variants,
                                        "size": BATCH_SIZE}))
                continue
            folder = tempfile.mkdtemp(prefix="texgraph-batch-")
            cl = Cluster(BATCH_SIZE)
            STARTS.append(cl.start_s)
            WARMS.append(cl.warm_s)
            try:
                x = run_child({"kind": "batch", "variants": variants, "size": BATCH_SIZE,
                               "scheduler": cl.address, "folder": str(Path(folder) / "out")})
                x["own_pids"] = set(map(int, x["peak_rss"]["workers"])) <= cl.pids
                batches.append(x)
            finally:
                cl.close()
                shutil.rmtree(folder, ignore_errors=True)
    n = variants * BATCH_SIZE**2
    lo = med(x["seconds"] for x in loops)
    lw = med(x["seconds"] + x["write"] for x in loops)
    bb = med(x["seconds"]["bake"] for x in batches)
    bt = med(x["seconds"]["total"] for x in batches)
    ctx["batch"] = (variants / lo, variants / lw, variants / bt)
    rss_w = max(max(x["peak_rss"]["workers"].values()) for x in batches)
    rss_c = max(x["peak_rss"]["client"] for x in batches)
    table(["run", "seconds", "variants/s", "Msamples/s", "vs loop (bake only)", "peak RSS MiB",
           "runs", "load avg"], [
        [f"in-process loop of texgraph.bake ({ctx.get('peer_threads')} threads), bake only",
         f(lo, ".1f"), f(variants / lo, ".1f"), f(n / lo / 1e6), "1.00",
         f(max(x["rss"] for x in loops) / MiB, ".0f"), len(loops),
         f(med(x["load"] for x in loops), ".1f")],
        ["the same loop + PNG files as run_batch writes", f(lw, ".1f"), f(variants / lw, ".1f"),
         f(n / lw / 1e6), f(lo / lw), "", len(loops), ""],
        [f"run_batch, LocalCluster {WORKERS} procs x 1 thread (bake {bb:.1f} s + index)",
         f(bt, ".1f"), f(variants / bt, ".1f"), f(n / bt / 1e6), f(lo / bt),
         f"workers {rss_w / MiB:.0f}, client {rss_c / MiB:.0f}", len(batches),
         f(med(x["load"] for x in batches), ".1f")]])
    say("Batch worker pids are the cluster's own: "
        + ("yes" if all(x["own_pids"] for x in batches) else "NO") + f"; variants baked per "
        f"run: {', '.join(str(x['baked']) for x in batches)} of {variants}.")
    say()


# ---------------------------------------------------------------- part 6


def part6(sizes: list[int], tile: int, ctx: dict) -> None:
    say("## 6. What limits it")
    say()
    out = []
    res = ctx["part1"]
    cores = ctx["cores"]
    one, peer = ctx.get("one_rate"), ctx.get("peer_rate")
    small = [s for s in sizes if s <= BIG and "processes" in res[s]]
    if small and one:
        s = small[-1]
        p = med(s * s / x["seconds"]["bake"] for x in res[s]["processes"])
        th = med(s * s / x["seconds"]["bake"] for x in res[s].get("threads", [])) \
            if res[s].get("threads") else None
        out.append(f"Compute: one core bakes stone at {one / 1e6:.2f} Msamples/s; the "
                   f"in-process bake on {ctx['peer_threads']} threads reaches "
                   f"{peer / 1e6:.2f} ({peer / one / cores:.0%} efficiency), {WORKERS} worker "
                   f"processes {p / 1e6:.2f} ({p / one / cores:.0%})"
                   + (f", the threads scheduler {th / 1e6:.2f} ({th / one / cores:.0%})"
                      if th else "")
                   + f". {WORKERS} workers on {cores} cores shared with other jobs (see "
                   f"the load averages) can at best reach {cores}x one core; past that it "
                   "takes more cores or machines (a tcp:// cluster), not another scheduler.")
    cpu = ctx.get("cpu", {})
    tp = ctx.get("tile_parts")
    if small and (small[-1], "inproc1") in cpu and (small[-1], "processes") in cpu:
        s = small[-1]
        b1, sys1, c1 = cpu[(s, "inproc1")]
        bp, sysp, cp = cpu[(s, "processes")]
        ta = sum(tp["times"].values()) / tp["samples"] if tp else c1
        text = (f"CPU: at {s}^2 the one-thread in-process bake spends {c1 * 1e6:.1f} CPU us "
                f"per sample ({sys1:.0%} in the kernel), one {ctx.get('tile')}^2 tile alone "
                f"on one thread {ta * 1e6:.1f} us (part 3), the {WORKERS} workers running "
                f"together {cp * 1e6:.1f} us ({cp / ta - 1:+.0%} over the tile alone, "
                f"{sysp:.0%} kernel) with {bp:.2f} cores busy")
        if (s, "inproc") in cpu:
            b2, _, c2 = cpu[(s, "inproc")]
            text += (f", the {ctx['peer_threads']}-thread in-process bake {c2 * 1e6:.1f} us "
                     f"with {b2:.2f} cores busy")
        text += "."
        if bp < 0.8 * WORKERS:
            la = med(x["load"] for x in res[s]["processes"])
            text += (f" The {WORKERS} workers had only {bp:.2f} cores between them (load "
                     f"average {la:.1f} on {cores} cores: other jobs took the rest), so "
                     "much of the missing speed-up is CPU they never got.")
        if (s, "threads") in cpu and cpu[(s, "threads")][0] < 1.2:
            text += (f" The threads scheduler kept {cpu[(s, 'threads')][0]:.2f} cores busy: "
                     "its tiles share one process and one GIL.")
        if cp / ta > 1.2:
            text += (f" The same tile work costs {cp / ta - 1:.0%} more CPU when both "
                     "workers run at once: the two processes slow each other down (shared "
                     "caches and memory bandwidth, or a host whose 2 vCPUs are not 2 full "
                     "cores; this VM's speed also drifts with its neighbours' load), and that,"
                     " not the scheduler, is where most of the missing speed-up goes.")
        out.append(text)
    if tp:
        tt = tp["times"]
        tot = sum(tt.values())
        out.append(f"Inside a tile ({ctx.get('tile')}^2, one thread, alone): "
                   + ", ".join(f"{k} {v / tot:.0%}" for k, v in tt.items())
                   + f" of {tot:.1f} s.")
    big = max(sizes)
    xs = res[big].get("processes")
    if xs:
        bake = med(x["seconds"]["bake"] for x in xs)
        asm = med(x["seconds"]["assemble"] for x in xs)
        tot = med(x["seconds"]["total"] for x in xs)
        zb = med(x["bytes"]["zarr"] for x in xs)
        pb = med(x["bytes"]["png"] for x in xs)
        n = big * big
        out.append(f"Assembly: at {big}^2 the PNGs take {asm:.0f} s of {tot:.0f} s "
                   f"({asm / tot:.0%}), serial on the client ({n / asm / 1e6:.1f} Msamples/s "
                   f"for all channels, {pb / MiB:.0f} MiB of PNG) while the workers sit idle; "
                   f"the tiles took {bake:.0f} s on {WORKERS} workers. Adding workers shrinks "
                   "only the bake part; the assembly stays one process (zarr alone skips it).")
        disk = ctx.get("disk")
        out.append(f"Disk: the workers wrote {zb / MiB:.0f} MiB of Zarr chunks "
                   f"({zb / bake / MiB:.1f} MiB/s over the bake) and the client "
                   f"{pb / MiB:.0f} MiB of PNG ({pb / asm / MiB:.1f} MiB/s)"
                   + (f", against {disk:.0f} MiB/s this disk writes (part 4)" if disk else "")
                   + ": " + ("compute-bound, not I/O-bound." if not disk or
                             max(zb / bake, pb / asm) / MiB < 0.2 * disk else
                             "the disk is a real share of the time."))
    sw = ctx.get("sweep")
    if sw:
        best, worst = min(sw, key=sw.get), max(sw, key=sw.get)
        ss = ctx["sweep_size"]
        text = (f"Tiles: on {ss}^2 the best tile is {best} ({sw[best]:.1f} s); {worst} costs "
                f"{sw[worst] / sw[best] - 1:+.0%}")
        if worst >= ss:
            text += f" (one {ss}^2 tile is one task: one of the {WORKERS} workers idles)"
        if one:
            over = {t: med(med(x["tile_seconds"]) for x in ctx["sweep_runs"][t])
                    / (min(t, ss) ** 2 / one) - 1 for t in sw}
            text += ("; a worker's seconds per tile exceed the one-core in-process bake of "
                     "the same samples by " + ", ".join(f"{over[t]:+.0%} ({t})" for t in sw))
            tp = ctx.get("tile_parts")
            if tp:
                alone = sum(tp["times"].values()) / (tp["samples"] / one) - 1
                text += (f", while one {ctx.get('tile')}^2 tile alone in a process exceeds it "
                         f"by {alone:+.0%} (its Zarr write, checksum and strip loop): the rest "
                         "is the two workers running at once")
        out.append(text + ".")
    if ctx.get("task_us"):
        tile_s = None
        if sw:
            runs = ctx["sweep_runs"].get(tile) or ctx["sweep_runs"][min(sw, key=sw.get)]
            tile_s = med(med(x["tile_seconds"]) for x in runs)
        out.append(f"Scheduler: a task costs ~{ctx['task_us']:.0f} us in bulk and "
                   f"~{ctx['trip_us']:.0f} us as a round trip"
                   + (f", against ~{tile_s:.1f} s of work per {tile}^2 tile "
                      f"({ctx['trip_us'] * 1e-6 / tile_s:.1e} of it)" if tile_s else "")
                   + f"; starting a cluster takes {ctx['start_s']:.1f} s and warming fresh "
                   f"workers {ctx['warm_s']:.1f} s, once per job.")
    if ctx.get("batch"):
        lo, lw, ba = ctx["batch"]
        out.append(f"Batches: {ba:.1f} variants/s on the cluster against {lo:.1f} baked "
                   f"({lw:.1f} baked and written) in one process: {ba / lo:.2f}x and "
                   f"{ba / lw:.2f}x. A {BATCH_SIZE}^2 variant is {1e3 / lo:.0f} ms of "
                   f"in-process bake, so the ~{ctx.get('trip_us', 0) / 1e3:.0f} ms scheduler "
                   "round trip, each variant's graph load and its PNG encoding (on the workers)"
                   " weigh far more than in tiles.")
    for p in out:
        say(p)
        say()


# ---------------------------------------------------------------- main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="4096 only, one round, 64 variants")
    ap.add_argument("--sizes", default=None, help="comma-separated, default 4096,16384")
    ap.add_argument("--tile", type=int, default=2048)
    ap.add_argument("--rounds", type=int, default=None, help="default 3 (--quick: 1)")
    ap.add_argument("--sweep", default=",".join(map(str, SWEEP)), help="tile sizes of part 3")
    ap.add_argument("--sweep-size", type=int, default=SWEEP_SIZE, help="W = H of part 3")
    ap.add_argument("--tasks", type=int, default=2000)
    ap.add_argument("--variants", type=int, default=None, help="default 256 (--quick: 64)")
    ap.add_argument("--out", default=None, help="also write the tables to this markdown file")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        spec = json.loads(a.child)
        print("RESULT " + json.dumps(CHILDREN[spec["kind"]](spec)), flush=True)
        return
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else (
        [4096] if a.quick else [4096, 16384])
    rounds = a.rounds or (1 if a.quick else 3)
    variants = a.variants or (64 if a.quick else 256)
    from texgraph.kernels.parallel import threads

    if a.out:
        OUT.append(Path(a.out))
    t0 = time.perf_counter()
    say("# bench/scale.py: tiled bakes on Dask vs the in-process bake")
    say()
    import dask
    import distributed
    say(f"{os.cpu_count()} CPUs, default kernel threads {threads()}, load average "
        f"{load_avg():.1f} at start (shared machine); dask {dask.__version__}, distributed "
        f"{distributed.__version__}; sizes {sizes}, tile {a.tile}, {rounds} round(s)"
        + (" (--quick)" if a.quick else ""))
    say()
    ctx: dict = {"tile": a.tile}
    part12(sizes, a.tile, rounds, ctx)
    part3(rounds, ctx, [int(t) for t in a.sweep.split(",")], a.sweep_size)
    part4(a.tasks, ctx)
    part5(variants, rounds, ctx)
    part6(sizes, a.tile, ctx)
    say(f"Whole run {(time.perf_counter() - t0) / 60:.1f} min, load average {load_avg():.1f} "
        "at the end.")



if __name__ == "__main__":
    main()
