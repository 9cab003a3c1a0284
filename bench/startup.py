"""Start-up cost: fresh process to the first 512 x 512 preview, cold and warm numba cache.

Each measurement is a new Python process (``python -c``) that imports texgraph, loads
examples/marble.json and renders the default sphere scene at 512 x 512 (srgb8). "cold" points
NUMBA_CACHE_DIR at a fresh temporary folder (every kernel compiles); "warm" reuses the folder
a cold run filled. "warm, no scipy" hides scipy from the child (``sys.modules["scipy"] =
None``) to show what numba's first dispatch costs when scipy is installed: numba checks for
BLAS by importing scipy.linalg then. Wall time runs from just before the process is spawned
to the moment the preview is ready (interpreter start included, exit excluded). The child also
reports its import time, per-stage render times and which kernels compiled / loaded (numba
dispatcher cache statistics). Finally ``python -X importtime`` lists the largest imports.

    python bench/startup.py [--cold-runs 3] [--warm-runs 5] [--size 512]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WARM_TARGET, COLD_TARGET = 2.0, 20.0

CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
if {hide_scipy}:
    sys.modules["scipy"] = None
import texgraph
t1 = time.perf_counter()
g = texgraph.load({graph!r})
img, st = texgraph.render(g, None, {size}, {size}, output="srgb8", return_stats=True)
t2 = time.perf_counter()
done = time.time()
import gc
from numba.core.registry import CPUDispatcher
compiled, loaded = [], []
for o in gc.get_objects():
    if isinstance(o, CPUDispatcher) and o.py_func.__module__.startswith("texgraph"):
        name = o.py_func.__module__.split(".")[-1] + "." + o.py_func.__name__
        if sum(o.stats.cache_misses.values()):
            compiled.append(name)
        if sum(o.stats.cache_hits.values()):
            loaded.append(name)
print(json.dumps({{"done": done, "import": t1 - t0, "render": t2 - t1,
                  "stages": st.times, "compiled": sorted(compiled),
                  "loaded": sorted(loaded), "scipy": "scipy" in sys.modules
                  and sys.modules["scipy"] is not None}}))
"""


def _child(cache_dir: str, size: int, hide_scipy: bool = False) -> dict:
    code = CHILD.format(hide_scipy=hide_scipy, graph=str(ROOT / "examples" / "marble.json"),
                        size=size)
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=str(ROOT))
    start = time.time()
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       check=True, cwd=ROOT)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["wall"] = out["done"] - start
    return out


def _median_run(runs: list[dict]) -> dict:
    best = sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]
    return dict(best, walls=[r["wall"] for r in runs])


def import_profile(top: int = 12) -> list[tuple[str, float, float]]:
    """(module, self ms, cumulative ms) of the largest imports of texgraph + its renderer."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-X", "importtime", "-c",
                        "import texgraph, texgraph.renderer"], env=env, capture_output=True,
                       text=True, check=True, cwd=ROOT)
    rows = []
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        rows.append((name.strip(), float(self_us) / 1e3, float(cum_us) / 1e3))
    keep = ("numpy", "numba", "pydantic", "PIL", "scipy", "texgraph", "texgraph.renderer",
            "texgraph.noise", "texgraph.kernels.gradient_noise", "texgraph.renderer.scene",
            "llvmlite")
    picked = [r for r in rows if r[0] in keep]
    picked.sort(key=lambda r: -r[2])
    return picked[:top]


def measure(cold_runs: int = 3, warm_runs: int = 5, size: int = 512) -> dict:
    cold, warm, noscipy = [], [], []
    for _ in range(max(1, cold_runs)):
        with tempfile.TemporaryDirectory(prefix="texgraph-numba-") as tmp:
            cold.append(_child(tmp, size))
            if not warm:  # the warm runs reuse the first folder the cold run filled
                for _ in range(max(1, warm_runs)):
                    warm.append(_child(tmp, size))
                    noscipy.append(_child(tmp, size, hide_scipy=True))
    return {"size": size, "cold": _median_run(cold), "warm": _median_run(warm),
            "warm_noscipy": _median_run(noscipy), "imports": import_profile()}


def markdown(res: dict) -> str:
    """The start-up tables as markdown (for docs/accuracy.md)."""
    s = res["size"]
    lines = [f"Fresh process to the first {s}x{s} preview of examples/marble.json (default "
             "sphere, srgb8); median run, all runs in brackets.", "",
             "| cache | wall s | target | import s | first render s | geometry | evaluate "
             "| shade | post | kernels compiled |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for key, label, target in (("cold", "cold (fresh NUMBA_CACHE_DIR)", COLD_TARGET),
                               ("warm", "warm", WARM_TARGET),
                               ("warm_noscipy", "warm, scipy hidden", WARM_TARGET)):
        r = res[key]
        st = r["stages"]
        walls = ", ".join(f"{w:.2f}" for w in r["walls"])
        ok = "met" if r["wall"] < target else "MISSED"
        lines.append(f"| {label} | {r['wall']:.2f} ({walls}) | < {target:g} s: {ok} | "
                     f"{r['import']:.2f} | {r['render']:.2f} | {st['geometry']:.2f} | "
                     f"{st['evaluate']:.2f} | {st['shade']:.2f} | {st['post']:.2f} | "
                     f"{len(r['compiled'])} |")
    cold = res["cold"]
    lines += ["", "Kernels compiled in the cold run (numba cache misses, helpers included): "
              + ", ".join(f"`{k}`" for k in cold["compiled"]) + ".",
              "Kernels loaded from the cache in the warm run: "
              + ", ".join(f"`{k}`" for k in res["warm"]["loaded"]) + ".", "",
              "Largest imports (`python -X importtime -c \"import texgraph, "
              "texgraph.renderer\"`):", "", "| module | self ms | cumulative ms |",
              "|---|---|---|"]
    lines += [f"| `{m}` | {a:.1f} | {c:.1f} |" for m, a, c in res["imports"]]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cold-runs", type=int, default=3)
    ap.add_argument("--warm-runs", type=int, default=5)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--json", help="also write the raw numbers here")
    args = ap.parse_args()
    res = measure(args.cold_runs, args.warm_runs, args.size)
    print(markdown(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
