"""Noise throughput: 3-D Perlin fBm, 6 octaves, 1024 x 1024 samples, Msamples/s.

Peers, all measured in this run on the same coordinates (a 1024^2 grid on a plane,
8 noise cells across): texgraph.noise.fbm3 (threaded kernel), texgraph.bake of a one-node fbm
graph, FastNoiseLite (pyfastnoiselite, Perlin fBm 6 octaves, gen_from_coords), opensimplex
(noise3array per octave) and a vectorised NumPy Perlin fBm. Median of --runs runs (>= 5).
"threads" is process CPU time / wall time during the call (1.0 = single-threaded).
Also: numba compile time with a cold cache and process start to first fbm with a warm one.

    python bench/noise.py [--runs 7] [--size 1024] [--precision]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _bench import threads  # noqa: E402

import texgraph  # noqa: E402
from texgraph import noise  # noqa: E402
from texgraph.core.engine import Engine  # noqa: E402
from texgraph.kernels.gradient_noise import KEN_PERM, OCTAVE_SHIFT  # noqa: E402
from texgraph.kernels.parallel import threads as n_threads  # noqa: E402

OCT = 6


def measure(cases, runs: int):
    """Time every case ``(name, fn, threads_env, note)`` ``runs`` times, interleaved (one run of
    each case per round, so a noisy neighbour slows all of them alike). Returns
    {name: (median seconds, median cpu/wall, last result)}."""
    for _, fn, env, _ in cases:  # warm-up: compilation, caches, thread pool
        with threads(env):
            fn()
    walls = {c[0]: [] for c in cases}
    ratios = {c[0]: [] for c in cases}
    last = {}
    for _ in range(runs):
        for name, fn, env, _ in cases:
            with threads(env):
                c0, t0 = time.process_time(), time.perf_counter()
                last[name] = fn()
                t1, c1 = time.perf_counter(), time.process_time()
            walls[name].append(t1 - t0)
            ratios[name].append((c1 - c0) / max(t1 - t0, 1e-9))
    return {k: (float(np.median(walls[k])), float(np.median(ratios[k])), last[k]) for k in walls}


# --- a plain vectorised NumPy Perlin fBm (Ken Perlin's reference, float64) ---------------
_P = np.array(KEN_PERM * 2, np.int64)


def _fade(t):
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def _grad(h, x, y, z):
    h = h & 15
    u = np.where(h < 8, x, y)
    v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
    return np.where(h & 1, -u, u) + np.where(h & 2, -v, v)


def np_perlin3(x, y, z):
    fx, fy, fz = np.floor(x), np.floor(y), np.floor(z)
    xi, yi, zi = (fx.astype(np.int64) & 255, fy.astype(np.int64) & 255,
                  fz.astype(np.int64) & 255)
    x, y, z = x - fx, y - fy, z - fz
    u, v, w = _fade(x), _fade(y), _fade(z)
    a = _P[xi] + yi
    b = _P[xi + 1] + yi
    aa, ab, ba, bb = _P[a] + zi, _P[a + 1] + zi, _P[b] + zi, _P[b + 1] + zi

    def lerp(t, p, q):
        return p + t * (q - p)

    return lerp(w, lerp(v, lerp(u, _grad(_P[aa], x, y, z), _grad(_P[ba], x - 1, y, z)),
                        lerp(u, _grad(_P[ab], x, y - 1, z), _grad(_P[bb], x - 1, y - 1, z))),
                lerp(v, lerp(u, _grad(_P[aa + 1], x, y, z - 1),
                             _grad(_P[ba + 1], x - 1, y, z - 1)),
                     lerp(u, _grad(_P[ab + 1], x, y - 1, z - 1),
                          _grad(_P[bb + 1], x - 1, y - 1, z - 1))))


def np_fractal3(q, octaves, turbulence=False):
    """texgraph's octave loop in NumPy float64: the sum over i < ceil(octaves) of
    0.5^i min(1, octaves - i) n(2^i q + i OCTAVE_SHIFT), n = Perlin (|Perlin| for
    turbulence)."""
    acc = np.zeros(len(q))
    f, amp = 1.0, 1.0
    for o in range(int(np.ceil(octaves))):
        v = np_perlin3(*(q[:, k] * f + o * OCTAVE_SHIFT[k] for k in range(3)))
        acc += amp * min(1.0, octaves - o) * (np.abs(v) if turbulence else v)
        f, amp = f * 2.0, amp * 0.5
    return acc


def np_fbm3(p, chunk=1 << 18):
    return np.concatenate([np_fractal3(p[lo:lo + chunk], OCT)
                           for lo in range(0, p.shape[0], chunk)])


# --- helpers run in fresh processes ------------------------------------------------------
_FIRST_FBM = ("import time; t0 = time.perf_counter(); import numpy as np; "
              "from texgraph import noise; t1 = time.perf_counter(); "
              "noise.fbm3(np.random.rand(4096, 3), octaves=6); t2 = time.perf_counter(); "
              "print(t1 - t0, t2 - t1)")
_FIRST_BAKE = ("import time; t0 = time.perf_counter(); import texgraph; "
               "t1 = time.perf_counter(); g = texgraph.load('examples/marble.json'); "
               "texgraph.bake(g, 1024, 1024); print(t1 - t0, time.perf_counter() - t1)")
_ALL_KERNELS = ("import time; import numpy as np; from texgraph import noise; "
                "t = time.perf_counter(); noise.fbm3(np.random.rand(64, 3)); "
                "t1 = time.perf_counter(); noise.fbm3(0.5, 0.5, 0.5); "
                "noise.fbm4(np.random.rand(64, 4)); "
                "noise.fbm4(0.5, 0.5, 0.5, 0.5); noise.cells3(np.random.rand(64, 3)); "
                "import texgraph.kernels.pattern as kp, texgraph.nodes.pattern_nodes; "
                "from texgraph.core.context import grid_context; "
                "from texgraph.core.spec import REGISTRY; "
                "ctx = grid_context(8, 8); "
                "[REGISTRY[k].fn(ctx, {'p': None}, {p.name: p.default for p in REGISTRY[k].params})"
                " for k in ('checker', 'bricks', 'gradient')]; "
                "print(t1 - t, time.perf_counter() - t)")


def _python(code: str, env_extra: dict) -> tuple[float, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), **env_extra)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       cwd=ROOT,
                       check=True)
    return time.perf_counter() - t0, r.stdout.strip()


def startup_numbers() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        _, out = _python(_ALL_KERNELS, {"NUMBA_CACHE_DIR": tmp})
        first, total = (float(v) for v in out.split())
        print(f"numba compile, cold cache: fbm3 float32 kernel {first:.1f} s; "
              f"all noise/pattern kernels (fractal3/4 x float32/64, cells, patterns) "
              f"{total:.1f} s")
    _python(_FIRST_FBM, {})  # make sure the regular cache is warm
    walls = []
    for _ in range(3):
        wall, out = _python(_FIRST_FBM, {})
        walls.append((wall, *(float(v) for v in out.split())))
    wall, imp, call = sorted(walls)[1]
    print(f"process start to first fbm3 (warm cache): {wall:.2f} s "
          f"(import texgraph.noise {imp:.2f} s, first call incl. cache load {call:.2f} s)")
    _python(_FIRST_BAKE, {})
    walls = sorted((w, *(float(v) for v in out.split()))
                   for w, out in (_python(_FIRST_BAKE, {}) for _ in range(3)))
    wall, imp, call = walls[1]
    print(f"process start to first 1024^2 bake of examples/marble.json (warm cache): "
          f"{wall:.2f} s (import texgraph {imp:.2f} s, load + bake {call:.2f} s)")


def precision_numbers() -> None:
    """Max |single - double| per function and coordinate range (for texgraph/noise.py)."""
    rng = np.random.default_rng(7)
    for lim in (1.0, 1e3, 1e7):
        p = rng.uniform(-lim, lim, (20000, 3))
        t = rng.uniform(-1e6, 1e6, 20000)
        p4 = np.column_stack([p, t])
        rows = [("perlin3", lambda pr, p=p: noise.perlin3(p, precision=pr)),
                ("fbm3 6 oct", lambda pr, p=p: noise.fbm3(p, octaves=6, precision=pr)),
                ("fbm3 16 oct", lambda pr, p=p: noise.fbm3(p, octaves=16, precision=pr)),
                ("perlin4 |t|<=1e6", lambda pr, p4=p4: noise.perlin4(p4, precision=pr))]
        for name, fn in rows:
            err = np.abs(fn("single").astype(np.float64) - fn("double")).max()
            print(f"|p| <= {lim:g}: {name:18s} max |single - double| = {err:.2e}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--precision", action="store_true", help="print the precision table only")
    ap.add_argument("--no-startup", action="store_true")
    args = ap.parse_args()
    if args.precision:
        precision_numbers()
        return
    runs = max(5, args.runs)
    s = args.size
    n = s * s
    j = (np.arange(s) + 0.5) / s
    u, v = np.meshgrid(j * 8.0, j[::-1] * 8.0)
    p = np.column_stack([u.ravel(), v.ravel(), np.full(n, 0.37)])
    cases = [(f"texgraph.noise.fbm3 ({n_threads()} threads)",
              lambda: noise.fbm3(p, octaves=OCT), None, ""),
             ("texgraph.noise.fbm3 (1 thread)", lambda: noise.fbm3(p, octaves=OCT), 1, "")]
    for aa in ("off", "auto"):
        g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": "fbm", "params": {
            "octaves": OCT, "scale": 8.0, "antialias": aa}}}, "outputs": {"height": "n"}})
        cases.append((f"texgraph.bake one fbm node (antialias {aa})",
                      lambda g=g: texgraph.bake(g, s, s, engine=Engine()), None,
                      "graph + engine + fresh cache"))

    from pyfastnoiselite.pyfastnoiselite import FastNoiseLite, FractalType, NoiseType
    fnl = FastNoiseLite(0)
    fnl.noise_type = NoiseType.NoiseType_Perlin
    fnl.fractal_type = FractalType.FractalType_FBm
    fnl.fractal_octaves = OCT
    fnl.frequency = 1.0
    coords = np.ascontiguousarray(p.T, np.float32)
    cases.append(("FastNoiseLite Perlin fBm (gen_from_coords)",
                  lambda: fnl.gen_from_coords(coords), None, "float32 coords"))

    import opensimplex
    opensimplex.seed(0)
    xs, ys, zs = j * 8.0, j[::-1] * 8.0, np.array([0.37])

    def osx():
        acc, f, a = 0.0, 1.0, 1.0
        for _ in range(OCT):
            acc = acc + a * opensimplex.noise3array(xs * f, ys * f, zs * f)
            f, a = f * 2.0, a * 0.5
        return acc

    cases.append(("opensimplex noise3array x 6 octaves", osx, None,
                  "OpenSimplex2 (numba parallel), grid API"))
    sub = p[: n // 8]
    cases.append(("NumPy vectorised Perlin fBm (float64)", lambda: np_fbm3(sub), None,
                  "run on 1/8 of the samples, time x8"))
    res = measure(cases, runs)
    ours = res[cases[0][0]][2]
    ref = res["NumPy vectorised Perlin fBm (float64)"][2]
    tf = res["FastNoiseLite Perlin fBm (gen_from_coords)"][0]
    rows = [(name, res[name][0] * (8 if "NumPy" in name else 1), res[name][1], note)
            for name, _, _, note in cases]
    err = float(np.abs(ours[: n // 8].astype(np.float64) - ref).max())
    print(f"{s}x{s} samples, 3-D Perlin fBm, {OCT} octaves, median of {runs} runs, "
          f"{os.cpu_count()} cores\n")
    print(f"| {'implementation':46s} | threads | Msamples/s | vs FastNoiseLite | note")
    print(f"|{'-' * 48}|---------|------------|------------------|-----")
    for name, t, r, note in rows:
        ms = n / t / 1e6
        ratio = tf / t
        print(f"| {name:46s} | {r:7.2f} | {ms:10.2f} | {ratio:15.2f}x | {note}")
    fr = res["FastNoiseLite Perlin fBm (gen_from_coords)"][1]
    print(f"\nthreads = process CPU time / wall time. FastNoiseLite: {fr:.2f}, i.e. "
          f"{'single-threaded' if fr < 1.2 else 'multi-threaded'} (gen_from_coords runs one C++ "
          "loop); texgraph splits the range over parallel.run's pool (cores = "
          f"{n_threads()}); opensimplex parallelises each grid call with numba prange.")
    print(f"sanity: texgraph fbm3 (float32) vs the NumPy float64 fBm: max |diff| {err:.1e}")
    if not args.no_startup:
        print()
        startup_numbers()


if __name__ == "__main__":
    main()
