"""Cold compilation of texgraph's kernels: per kernel, the warm-up's wall time, the first preview.

    python bench/compile.py [--repeat 3] [--modes kernels,warmup1,warmup2,marble] [--all]
        [--trees DIR,DIR] [--widths 512,256] [--top N] [--json FILE]

Every measurement is a fresh process with an empty ``NUMBA_CACHE_DIR`` (nothing compiled):

* ``kernels``: ``warm_up(1)`` with a listener on numba's ``numba:compile`` event
  (``numba.core.event``), which brackets each dispatcher's compilation of one signature.
  A kernel's callees compile inside its bracket (typing a call compiles the callee), so a
  kernel's time here is *exclusive*: its bracket minus its callees' brackets, and the times
  sum to the whole compile time once. Table: kernel (``module.function``), signatures
  compiled, seconds (sum over its signatures), share of the total.
* ``warmup1`` / ``warmup2``: the warm-up's wall time (``Report.seconds``) with 1 and 2
  processes, plus the process wall time (import included).
* ``marble``: the first preview of examples/marble.json from cold, as the web page asks for
  it (a 384 x 384 Blinn-Phong sphere in sRGB and 96 x 96 thumbnails of its channels): only
  the kernels one graph needs, the "lazy" number. Reported from process start (import
  included) and for the render + bake alone.

``--trees A,B`` measures other source trees (checkouts; each first on PYTHONPATH) side by
side, ``--widths 512,256`` both vector widths (``TEXGRAPH_VECTOR_WIDTH``; 512 = the default
rule, which is 512 on AVX-512 CPUs): every (tree, width) is a variant, run in each round.
``--all`` runs the full warm-up (``warm_up(..., everything=True)``: the lazy kernels too).
Modes run interleaved (mode after mode, ``--repeat`` rounds); every figure is the median over
the rounds, with min-max. Seconds are wall time on a shared machine: compare rows of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODES = ("kernels", "warmup1", "warmup2", "marble")
SCENE = {"geometry": "sphere", "model": "blinn-phong"}


class _Compiles:
    """numba:compile listener: exclusive seconds and signatures per kernel."""

    def __init__(self):
        from numba.core import event

        class Listener(event.Listener):
            def on_start(inner, ev):  # noqa: N805
                self.stack.append([time.perf_counter(), 0.0])

            def on_end(inner, ev):  # noqa: N805
                t0, children = self.stack.pop()
                took = time.perf_counter() - t0
                if self.stack:
                    self.stack[-1][1] += took
                d = ev.data["dispatcher"]
                name = f"{d.py_func.__module__.removeprefix('texgraph.')}.{d.py_func.__qualname__}"
                row = self.kernels.setdefault(name, {"seconds": 0.0, "signatures": []})
                row["seconds"] += took - children
                row["signatures"].append(", ".join(str(a) for a in ev.data["args"]))

        self.stack: list[list[float]] = []
        self.kernels: dict[str, dict] = {}
        event.register("numba:compile", Listener())


def _child(mode: str, everything: bool, tree: Path) -> dict:
    t0 = time.perf_counter()
    compiles = _Compiles()
    from texgraph import api, warmup

    out: dict = {"import_s": time.perf_counter() - t0}
    if mode == "marble":
        t1 = time.perf_counter()
        g = api.load(json.loads((tree / "examples" / "marble.json").read_text()))
        api.render(g, SCENE, 384, 384, output="srgb8")
        api.bake(g, 96, 96)
        out["preview_s"] = time.perf_counter() - t1
    else:
        procs = 2 if mode == "warmup2" else 1
        kwargs = {"everything": True} if everything else {}
        report = warmup.warm_up(procs, **kwargs)
        out["warmup_s"] = report.seconds
        out["failures"] = report.failures
        out["unreached"] = sorted(report.unreached)
    out["process_s"] = time.perf_counter() - t0
    out["kernels"] = compiles.kernels
    out["compile_s"] = sum(k["seconds"] for k in compiles.kernels.values())
    return out


def _run(mode: str, everything: bool, timeout: float, tree: Path = ROOT,
         width: str = "") -> dict:
    with tempfile.TemporaryDirectory(prefix="texgraph-cold-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache,
               "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")])}
        env.pop("TEXGRAPH_VECTOR_WIDTH", None)
        if width == "256":
            env["TEXGRAPH_VECTOR_WIDTH"] = "256"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--child", mode,
               "--tree", str(tree)]
        cmd += ["--all"] if everything else []
        p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True,
                           timeout=timeout)
    if p.returncode:
        raise SystemExit(f"{mode} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def _spread(values: list[float]) -> str:
    return (f"{statistics.median(values):8.2f} | {min(values):7.2f} | {max(values):7.2f}"
            if values else "     - | - | -")


def _kernel_table(runs: list[dict], top: int) -> list[str]:
    names = sorted({n for r in runs for n in r["kernels"]})
    rows = []
    for n in names:
        secs = [r["kernels"].get(n, {"seconds": 0.0})["seconds"] for r in runs]
        sigs = max(len(r["kernels"].get(n, {"signatures": []})["signatures"]) for r in runs)
        rows.append((statistics.median(secs), n, sigs))
    rows.sort(reverse=True)
    total = sum(s for s, _, _ in rows) or 1.0
    lines = ["| kernel | signatures | compile s | share % |", "|---|---:|---:|---:|"]
    shown = rows[:top] if top else rows
    lines += [f"| {n} | {k} | {s:.2f} | {100 * s / total:.1f} |" for s, n, k in shown]
    if len(shown) < len(rows):
        rest = rows[len(shown):]
        lines.append(f"| ({len(rest)} others) | {sum(k for _, _, k in rest)} | "
                     f"{sum(s for s, _, _ in rest):.2f} | "
                     f"{100 * sum(s for s, _, _ in rest) / total:.1f} |")
    lines.append(f"| **total ({len(rows)} kernels)** | {sum(k for _, _, k in rows)} | "
                 f"{sum(s for s, _, _ in rows):.2f} | 100.0 |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--all", action="store_true", help="the full warm-up (lazy kernels too)")
    ap.add_argument("--top", type=int, default=0, help="kernel rows shown (0: all)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per process")
    ap.add_argument("--json", help="write every run's figures here")
    ap.add_argument("--trees", default="", help="source trees to compare (default: this one)")
    ap.add_argument("--widths", default="", help="vector widths to compare: 512,256")
    ap.add_argument("--report", help="print the tables of a --json file and exit")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--tree", default=str(ROOT), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child, args.all, Path(args.tree))))
        return 0
    if args.report:
        _print(json.loads(Path(args.report).read_text()), args.top)
        return 0
    modes = [m for m in args.modes.split(",") if m]
    bad = [m for m in modes if m not in MODES]
    trees = [Path(t).resolve() for t in args.trees.split(",") if t] or [ROOT]
    widths = [w for w in args.widths.split(",") if w] or [""]
    if bad or args.repeat < 1 or set(widths) - {"", "512", "256"}:
        ap.error(f"unknown mode(s) {bad} (choose from {MODES}), --repeat < 1 or a width "
                 "other than 512, 256")
    variants = [(t, w) for t in trees for w in widths]
    runs: dict = {"all": args.all, "repeat": args.repeat, "variants": {}}
    print(f"load average at start: {os.getloadavg()}", file=sys.stderr)
    for r in range(args.repeat):
        for m in modes if r % 2 == 0 else modes[::-1]:
            for t, w in variants if r % 2 == 0 else variants[::-1]:
                res = _run(m, args.all, args.timeout, t, w)
                name = f"{t}" + (f" @{w}" if w else "")
                runs["variants"].setdefault(name, {}).setdefault(m, []).append(res)
                print(f"round {r + 1} {m} {name}: {res['process_s']:.1f} s process, "
                      f"{res['compile_s']:.1f} s compiling", file=sys.stderr)
                if args.json:  # after every run: a long measurement's partial results
                    Path(args.json).write_text(json.dumps(runs, indent=1))
    print(f"load average at end: {os.getloadavg()}", file=sys.stderr)
    _print(runs, args.top)
    return 0


def _print(data: dict, top: int) -> None:
    print(f"# Cold compilation ({'full' if data['all'] else 'default'} warm-up), medians of "
          f"up to {data['repeat']}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}\n")
    for name, runs in data["variants"].items():
        print(f"## {name}\n")
        _print_variant(runs, top)


def _print_variant(runs: dict, top: int) -> None:
    if "kernels" in runs:
        print("\n".join(_kernel_table(runs["kernels"], top)) + "\n")
    print("| measurement | median s | min s | max s |\n|---|---:|---:|---:|")
    for m, rs in runs.items():
        if m == "marble":
            print(f"| first preview marble, process | {_spread([r['process_s'] for r in rs])} |")
            print(f"| first preview marble, render+bake | "
                  f"{_spread([r['preview_s'] for r in rs])} |")
            print(f"| first preview marble, compiling | {_spread([r['compile_s'] for r in rs])} |")
        else:
            label = {"kernels": "warm-up 1 process (listened)", "warmup1": "warm-up 1 process",
                     "warmup2": "warm-up 2 processes"}[m]
            print(f"| {label} | {_spread([r['warmup_s'] for r in rs])} |")
            print(f"| {label}, process | {_spread([r['process_s'] for r in rs])} |")
            if m == "kernels":
                print(f"| {label}, compiling | {_spread([r['compile_s'] for r in rs])} |")
    problems = {f for rs in runs.values() for r in rs for f in r.get("failures", [])}
    if problems:
        print("\nwarm-up failures: " + "; ".join(sorted(problems)))
    print()


if __name__ == "__main__":
    sys.exit(main())
