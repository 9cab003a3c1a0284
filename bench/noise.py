"""Noise throughput: 3-D Perlin fBm, 6 octaves, 1024 x 1024 samples, Msamples/s.

Peers, all measured in this run on the same coordinates (a 1024^2 grid on a plane,
8 noise cells across): texgraph.noise.fbm3 (threaded kernel) and texgraph.bake of a one-node
fbm graph (antialias off and auto, seed 0 and seed 1), each on 1 and on 2 threads
(``TEXGRAPH_THREADS``); FastNoiseLite (pyfastnoiselite, Perlin fBm 6 octaves,
gen_from_coords); opensimplex (noise3array per octave); a vectorised NumPy Perlin fBm; and,
when a peer driver is given (below), native FastNoiseLite and FastNoise2 on 1 and 2 threads.
Every case runs once per round, the rounds interleaved; the table shows medians of --runs
rounds (>= 5). "threads" is process CPU time / wall time during the call (1.0 = one thread).
Ratio columns: our rate over the peer's, for native FastNoiseLite and FastNoise2 at the same
thread count. The goal lines check issue 17: bake fBm6 on 2 threads >= 6x pyfastnoiselite,
on 1 thread >= 3.5x, and FastNoise2 per core / ours per core <= 2.
Also: numba compile time with a cold cache and process start to first fbm with a warm one.

Native peers (optional): ``TEXGRAPH_BENCH_FASTNOISE2=/path/to/driver``. The driver is not
shipped with texgraph and no recipe for it is: it would be a build of third-party projects
(FastNoise2, FastNoiseLite). Anyone can build their own; its protocol:

    DRIVER IMPL THREADS REPEATS SIZE [DUMP]

* IMPL ``fn2``: FastNoise2 ``Perlin`` (SetScale(1), i.e. frequency 1) into ``FractalFBm``
  (octaves 6, gain 0.5, lacunarity 2), ``GenPositionArray3D`` over the coordinate arrays,
  seed 0; IMPL ``fnl``: FastNoiseLite.h ``GetNoise(x, y, z)`` per sample, Perlin, FBm, 6
  octaves, lacunarity 2, gain 0.5, frequency 1, seed 0.
* coordinates (float32): sample k = r * SIZE + c has x = (c + 0.5) / SIZE * 8,
  y = (SIZE - 1 - r + 0.5) / SIZE * 8, z = 0.37 (this script's grid).
* THREADS 1 or 2: with 2, the samples split into two halves on two threads.
* REPEATS timed repeats; one JSON object per line on stdout per repeat, at least
  ``{"seconds": wall}`` (the generation only: no process start, no coordinate set-up; thread
  start and join included), optionally ``"cpu_seconds"`` (process CPU time over the same span,
  for the threads column), ``"min"``, ``"max"``, ``"nonfinite"``, ``"simd"`` (shown).
* DUMP (optional): a path; the driver writes the last repeat's SIZE^2 float32 values there
  (row-major), used for the sanity lines (native FNL must equal pyfastnoiselite).
* exit status 0; anything else stops the bench with the driver's stderr.

The bench calls the driver once per round with REPEATS = 3 and takes the fastest of the three
(it pays process start once a round, which the driver does not time). Without the variable
the native rows read "not available" and the rest of the table is complete.

``--asm``: vectorisation evidence instead of the timings. After a warm run (the noise and
pattern kernels called through texgraph), every cached numba kernel in
texgraph.kernels.gradient_noise, .cells and .pattern is recompiled, uncached, for each
signature it holds (numba will not show the assembly of cached code; same flags, same
target), and its x86 assembly counted over the whole function and over its loops (innermost
loops: a span from a label to a later backward branch to it that holds no other such span;
not the measured hottest loop): instructions per register
width (zmm = 16 float32 lanes, ymm = 8, xmm = 4), gathers, byte permutes (``vpermi2b``:
lowlevel.blut's 64-lane table lookups), packed (``ps``/``pd``) and
scalar (``ss``/``sd``) float ops. Also the CPU numba targets and a probe of whether LLVM
uses 512-bit vectors for a plain float32 loop, by default and with ``-prefer-256-bit``.

    python bench/noise.py [--runs 7] [--size 1024] [--precision] [--no-startup] [--asm]
"""

from __future__ import annotations

import argparse
import json
import os
import re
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

OCT = 6


class Timed:
    """A case's own timing (an external driver's): used instead of the wall time around the
    call. ``record``: the driver's JSON object for the repeat taken."""

    def __init__(self, seconds: float, cpu_ratio: float, record: dict):
        self.seconds, self.cpu_ratio, self.record = seconds, cpu_ratio, record


def measure(cases, runs: int):
    """Time every case ``(name, fn, threads_env, note)`` ``runs`` times, interleaved (one run of
    each case per round, so a noisy neighbour slows all of them alike). A case returning a
    ``Timed`` reports its own time. Returns {name: (median seconds, median cpu/wall, last
    result)}."""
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
            if isinstance(last[name], Timed):
                walls[name].append(last[name].seconds)
                ratios[name].append(last[name].cpu_ratio)
            else:
                walls[name].append(t1 - t0)
                ratios[name].append((c1 - c0) / max(t1 - t0, 1e-9))
    return {k: (float(np.median(walls[k])), float(np.median(ratios[k])), last[k]) for k in walls}


# --- native peers through an external driver (protocol in the module docstring) ---------
PEER_ENV = "TEXGRAPH_BENCH_FASTNOISE2"
PEER_REPEATS = 3
PEER_NAMES = {"fnl": "native FastNoiseLite (C++ GetNoise loop)",
              "fn2": "FastNoise2 FractalFBm(Perlin) GenPositionArray3D"}


def _driver(driver: str, impl: str, nthreads: int, repeats: int, size: int,
            dump: str | None = None) -> list[dict]:
    cmd = [driver, impl, str(nthreads), str(repeats), str(size)] + ([dump] if dump else [])
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if r.returncode:
        raise SystemExit(f"{PEER_ENV}: {' '.join(cmd)} exited {r.returncode}: "
                         f"{r.stderr.strip()[-400:]}")
    try:
        recs = [json.loads(line) for line in r.stdout.splitlines() if line.strip()]
    except json.JSONDecodeError as e:
        raise SystemExit(f"{PEER_ENV}: {' '.join(cmd)} printed a line that is not JSON: "
                         f"{e}") from None
    bad = [x for x in recs if not isinstance(x, dict) or not isinstance(x.get("seconds"), float)
           or not 0 < x["seconds"] < 1e6]
    if len(recs) != repeats or bad:
        raise SystemExit(f"{PEER_ENV}: {' '.join(cmd)}: want {repeats} JSON lines each with "
                         f"seconds > 0, got {len(recs)} ({bad[:1]})")
    return recs


def peer_case(driver: str, impl: str, nthreads: int, size: int):
    """A case running the driver once per round, the fastest of its PEER_REPEATS repeats."""
    def run():
        best = min(_driver(driver, impl, nthreads, PEER_REPEATS, size),
                   key=lambda x: x["seconds"])
        cpu = best.get("cpu_seconds")
        ratio = cpu / best["seconds"] if isinstance(cpu, float) else float("nan")
        return Timed(best["seconds"], ratio, best)
    return run


def _autocorr(a: np.ndarray, lag: int) -> float:
    a = a - a.mean()
    return float((a[:, :-lag] * a[:, lag:]).mean() / a.var())


def peer_sanity(driver: str, s: int, ours: np.ndarray, pyfnl: np.ndarray) -> None:
    """Native FNL must equal pyfastnoiselite; FastNoise2's Perlin hashes differently from
    Ken Perlin's, so only its statistics can agree with ours: std per unit of octave
    amplitude (neither normalises fBm) and the autocorrelation at 4, 16 and 64 pixels."""
    with tempfile.TemporaryDirectory() as tmp:
        out = {}
        for impl in ("fnl", "fn2"):
            path = os.path.join(tmp, impl + ".f32")
            rec = _driver(driver, impl, 1, 1, s, path)[0]
            out[impl] = np.fromfile(path, np.float32).astype(np.float64).reshape(s, s)
            if out[impl].size != s * s or not np.isfinite(out[impl]).all():
                raise SystemExit(f"{PEER_ENV}: {impl} dump: want {s * s} finite float32")
            print(f"{impl}: simd {rec.get('simd', '?')}, range [{out[impl].min():+.3f}, "
                  f"{out[impl].max():+.3f}]")
    amp = sum(0.5 ** i for i in range(OCT))
    print(f"native FastNoiseLite vs pyfastnoiselite: max |diff| "
          f"{np.abs(out['fnl'] - pyfnl.reshape(s, s)).max():.1e}")
    ours = ours.astype(np.float64).reshape(s, s)
    for name, a in (("texgraph fbm3", ours), ("FastNoise2", out["fn2"])):
        print(f"{name:14s} std/sum(amp) {a.std() / amp:.3f}, autocorrelation at 4/16/64 px "
              + " ".join(f"{_autocorr(a, lag):+.3f}" for lag in (4, 16, 64)))
    print(f"pointwise correlation FastNoise2 vs texgraph: "
          f"{np.corrcoef(out['fn2'].ravel(), ours.ravel())[0, 1]:+.3f} (different hashes)")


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


# --- vectorisation evidence (--asm) ------------------------------------------------------
ASM_MODULES = ("gradient_noise", "cells", "pattern")
_FP = re.compile(r"^v?(add|sub|mul|div|min|max|sqrt|fn?m(add|sub)\d*|round|rndscale)(ps|pd|ss|sd)$")
_PROBE = ("import numpy as np, numba\n"
          "@numba.njit(fastmath=True)\n"
          "def f(a, b, c, out):\n"
          "    for i in range(a.shape[0]):\n"
          "        out[i] = a[i] * b[i] + c[i]\n"
          "x = np.ones(64, np.float32); f(x, x, x, x)\n"
          "asm = f.inspect_asm(f.signatures[0])\n"
          "print(sum('zmm' in ln for ln in asm.splitlines()), "
          "sum('ymm' in ln for ln in asm.splitlines()))")


def asm_counts(lines: list[str]) -> dict:
    """Counts over instruction lines: per register width, gathers, packed / scalar float ops."""
    c = dict.fromkeys(("instr", "zmm", "ymm", "xmm", "gather", "gather_zmm", "gather_ymm",
                       "gather_xmm", "bperm", "fp_zmm", "fp_ymm", "fp_xmm", "fp_scalar"), 0)
    for ln in lines:
        op, _, args = ln.strip().partition("\t")
        c["instr"] += 1
        w = next((r for r in ("zmm", "ymm", "xmm") if r in args), None)
        if w:
            c[w] += 1
        if op.startswith(("vgather", "vpgather")):
            c["gather"] += 1
            c[f"gather_{w or 'xmm'}"] += 1
        if op.startswith(("vpermi2b", "vpermt2b", "vpermb")):  # lowlevel.blut's lookups
            c["bperm"] += 1
        m = _FP.match(op)
        if m:
            c["fp_scalar" if m.group(3) in ("ss", "sd") else f"fp_{w or 'xmm'}"] += 1
    return c


def split_asm(asm: str, fname: str) -> tuple[list[str], list[str]]:
    """(instructions of the kernel's own function(s) -- not numba's cpython/cfunc wrappers,
    instructions of its innermost loops: a span from a label to a later branch back to it
    that holds no other such span)."""
    inside, cur = [], None
    for ln in asm.splitlines():
        if ln.startswith(".type") or ln.startswith("\t.type"):
            sym = ln.split()[1].rstrip(",")
            cur = [] if (fname in sym and not sym.startswith(("_ZN7cpython", "cfunc."))) \
                else None
            if cur is not None:
                inside.append(cur)
        elif cur is not None:
            cur.append(ln)
    instr, loops = [], []
    for fn in inside:
        labels, rows = {}, []
        for ln in fn:
            t = ln.strip()
            if t.endswith(":") and not t.startswith("#"):
                labels[t[:-1]] = len(rows)
            elif ln.startswith("\t") and t and not t.startswith((".", "#")):
                rows.append(t)
        spans = []
        for k, t in enumerate(rows):
            op, _, target = t.partition("\t")
            if op.startswith("j") and labels.get(target.strip(), k + 1) <= k:
                spans.append((labels[target.strip()], k))
        mark = [False] * len(rows)
        for lo, hi in spans:  # innermost: no other back-edge span inside it
            if not any(lo <= a and b <= hi and (a, b) != (lo, hi) for a, b in spans):
                for q in range(lo, hi + 1):
                    mark[q] = True
        instr += rows
        loops += [t for t, m in zip(rows, mark, strict=True) if m]
    return instr, loops


def _short(sig) -> str:
    t = re.sub(r"Array\((\w+), (\d), '\w', (True|False), aligned=True\)",
               lambda m: f"{m[1]}[{m[2]}d{',ro' if m[3] == 'True' else ''}]", str(sig))
    return re.sub(r"class\((\w+)\)", r"F=\1", t)


def _asm_kernels():
    """(module.function, dispatcher) for every cache=True kernel defined in ASM_MODULES."""
    import importlib

    from numba.core.registry import CPUDispatcher

    for mod in ASM_MODULES:
        m = importlib.import_module(f"texgraph.kernels.{mod}")
        for name, obj in vars(m).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == m.__name__ \
                    and type(obj._cache).__name__ != "NullCache":
                yield f"{mod}.{name}", obj


def asm_numbers() -> None:
    import llvmlite
    import llvmlite.binding as ll
    import numba
    from numba.core import config

    from texgraph import warmup

    feats = ll.get_host_cpu_features()
    print(f"numba {numba.__version__}, llvmlite {llvmlite.__version__} (LLVM "
          f"{'.'.join(map(str, ll.llvm_version_info))}); host CPU {ll.get_host_cpu_name()}; "
          f"avx512 features: "
          f"{' '.join(k for k, v in sorted(feats.items()) if v and 'avx512' in k)}")
    print(f"numba config: CPU_NAME={config.CPU_NAME} CPU_FEATURES={config.CPU_FEATURES} "
          f"OPT={config.OPT} LOOP_VECTORIZE={config.LOOP_VECTORIZE} "
          f"SLP_VECTORIZE={config.SLP_VECTORIZE} ENABLE_AVX={config.ENABLE_AVX}")
    engine, jobs, failed = Engine(cache_bytes=8 << 20), warmup.node_jobs(), 0
    for job in jobs:  # every node type's kernels, as bakes reach them
        try:
            warmup.run_job(job, engine)
        except Exception:  # noqa: BLE001  (a node being edited elsewhere: counted, not fatal)
            failed += 1
    q = np.random.default_rng(1).random((4096, 4))
    for prec in ("single", "double"):
        noise.fbm3(q[:, :3], precision=prec)
        noise.fbm4(q, precision=prec)
    noise.cells3(q[:, :3])
    print(f"warm run: {len(jobs)} warm-up node jobs ({failed} failed), "
          "then noise.fbm3/fbm4 single + double, noise.cells3\n")
    probe = {}
    for label, extra in (("default", ""), ("-prefer-256-bit", ",-prefer-256-bit")):
        env = dict(os.environ, NUMBA_CPU_FEATURES=feats.flatten() + extra) if extra \
            else dict(os.environ)
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                             text=True, check=True).stdout.split()
        probe[label] = out
    rows, attrs = [], set()
    for name, d in _asm_kernels():
        opts = {k: v for k, v in d.targetoptions.items() if k not in ("cache", "nopython")}
        for k, sig in enumerate(d.signatures):
            fresh = numba.njit(**opts)(d.py_func)  # cached code cannot be inspected
            fresh.compile(sig)
            ir = fresh.inspect_llvm(sig)
            attrs |= set(re.findall(r'"(target-cpu|prefer-vector-width|min-legal-vector-width)"'
                                    r'="([^"]*)"', ir))
            vec = {w: len(re.findall(rf"<{w} x (?:float|i32)>", ir)) for w in (16, 8, 4)}
            instr, loops = split_asm(fresh.inspect_asm(sig), d.py_func.__name__)
            rows.append((f"{name} #{k}", _short(sig), vec,
                         asm_counts(instr), asm_counts(loops)))
    print("x86 assembly of each kernel (its own function; wrappers excluded), whole function / "
          "its innermost loops (back-edge spans holding no other).\nzmm/ymm/xmm: instructions "
          "touching a register of that width "
          "(xmm includes scalar ss/sd ops); fp: float add/sub/mul/div/fma/min/max/sqrt/round, "
          "packed by width or scalar;\nIR: count of <16|8|4 x float|i32> vector types in the "
          "optimised LLVM IR.\n")
    print(f"| {'kernel':28s} | part  | instr |  zmm |  ymm |  xmm | gathers z/y/x | "
          "byte perms | fp zmm | fp ymm | fp xmm | fp scalar | IR <16>/<8>/<4>")
    print(f"|{'-' * 30}|-------|-------|------|------|------|---------------|------------|"
          "--------|--------|--------|-----------|----------------")
    for name, _, vec, whole, loop in rows:
        for part, c in (("whole", whole), ("inner", loop)):
            g = f"{c['gather_zmm']}/{c['gather_ymm']}/{c['gather_xmm']}"
            iv = f"{vec[16]}/{vec[8]}/{vec[4]}" if part == "whole" else ""
            print(f"| {name if part == 'whole' else '':28s} | {part} | {c['instr']:5d} | "
                  f"{c['zmm']:4d} | {c['ymm']:4d} | {c['xmm']:4d} | {g:>13s} | "
                  f"{c['bperm']:10d} | {c['fp_zmm']:6d} | {c['fp_ymm']:6d} | {c['fp_xmm']:6d} | "
                  f"{c['fp_scalar']:9d} | {iv}")
    print("\nsignatures:")
    for name, sig, *_ in rows:
        print(f"  {name}: {sig}")
    print(f"\nfunction attributes in the kernels' IR: "
          f"{', '.join(f'{k}={v}' for k, v in sorted(attrs)) or 'none'}")
    print(f"probe a[i]*b[i]+c[i] float32 loop, lines with zmm / ymm: default "
          f"{'/'.join(probe['default'])}; NUMBA_CPU_FEATURES=host + -prefer-256-bit "
          f"{'/'.join(probe['-prefer-256-bit'])}")


def _fmt(x: float | None, width: int) -> str:
    return f"{x:{width - 1}.2f}x" if x is not None and np.isfinite(x) else f"{'-':>{width}s}"


def goal_lines(rate: dict) -> None:
    """Issue 17's goals from the rates (Msamples/s) of this run."""
    py = rate.get(PY_FNL)
    fn2 = {t: rate.get(f"{PEER_NAMES['fn2']} ({t} thread{'s' if t > 1 else ''})")
           for t in (1, 2)}
    print("\ngoals (issue 17), seed 0:")
    for aa in ("off", "auto"):
        for t, goal in ((2, 6.0), (1, 3.5)):
            ours = rate[_bake_name(aa, 0, t)]
            r = ours / py
            print(f"  bake fBm6 antialias {aa:4s} {t} thread{'s' if t > 1 else ' '} / "
                  f"pyfastnoiselite = {r:5.2f} (goal >= {goal}): "
                  f"{'PASS' if r >= goal else 'MISS'}")
        for t in (1, 2):
            ours = rate[_bake_name(aa, 0, t)]
            if fn2[t] is None:
                print(f"  FastNoise2 / bake antialias {aa} per core, {t} thread(s): "
                      f"not available ({PEER_ENV} unset)")
                continue
            r = (fn2[t] / t) / (ours / t)
            print(f"  FastNoise2 / bake antialias {aa:4s} per core, "
                  f"{t} thread{'s' if t > 1 else ' '} = {r:5.2f} (goal <= 2): "
                  f"{'PASS' if r <= 2 else 'MISS'}")


PY_FNL = "pyfastnoiselite Perlin fBm (gen_from_coords)"


def _bake_name(aa: str, seed: int, t: int) -> str:
    return f"texgraph.bake fbm antialias {aa}, seed {seed} ({t} thread{'s' if t > 1 else ''})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--precision", action="store_true", help="print the precision table only")
    ap.add_argument("--asm", action="store_true", help="print the vectorisation tables only")
    ap.add_argument("--no-startup", action="store_true")
    args = ap.parse_args()
    if args.precision:
        precision_numbers()
        return
    if args.asm:
        asm_numbers()
        return
    runs = max(5, args.runs)
    s = args.size
    n = s * s
    j = (np.arange(s) + 0.5) / s
    u, v = np.meshgrid(j * 8.0, j[::-1] * 8.0)
    p = np.column_stack([u.ravel(), v.ravel(), np.full(n, 0.37)])
    cases, nthreads = [], {}  # nthreads: name -> thread count (None: the library's own)

    def add(name, fn, env, note, t):
        cases.append((name, fn, env, note))
        nthreads[name] = t

    for t in (2, 1):
        add(f"texgraph.noise.fbm3 ({t} thread{'s' if t > 1 else ''})",
            lambda: noise.fbm3(p, octaves=OCT), t, "", t)
    for seed in (0, 1):
        for aa in ("off", "auto"):
            g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": "fbm", "params": {
                "octaves": OCT, "scale": 8.0, "antialias": aa, "seed": seed}}},
                "outputs": {"height": "n"}})
            for t in (2, 1):
                add(_bake_name(aa, seed, t), lambda g=g: texgraph.bake(g, s, s, engine=Engine()),
                    t, "graph + engine + fresh cache", t)

    from pyfastnoiselite.pyfastnoiselite import FastNoiseLite, FractalType, NoiseType
    fnl = FastNoiseLite(0)
    fnl.noise_type = NoiseType.NoiseType_Perlin
    fnl.fractal_type = FractalType.FractalType_FBm
    fnl.fractal_octaves = OCT
    fnl.frequency = 1.0
    coords = np.ascontiguousarray(p.T, np.float32)
    add(PY_FNL, lambda: fnl.gen_from_coords(coords), None, "float32 coords", 1)

    driver = os.environ.get(PEER_ENV)
    if driver and not os.access(driver, os.X_OK):
        raise SystemExit(f"{PEER_ENV}={driver}: not an executable file")
    missing = []
    for impl in ("fnl", "fn2"):
        for t in (1, 2):
            name = f"{PEER_NAMES[impl]} ({t} thread{'s' if t > 1 else ''})"
            if driver:
                add(name, peer_case(driver, impl, t, s), None,
                    f"driver, fastest of {PEER_REPEATS} per round", t)
            else:
                missing.append(name)

    import opensimplex
    opensimplex.seed(0)
    xs, ys, zs = j * 8.0, j[::-1] * 8.0, np.array([0.37])

    def osx():
        acc, f, a = 0.0, 1.0, 1.0
        for _ in range(OCT):
            acc = acc + a * opensimplex.noise3array(xs * f, ys * f, zs * f)
            f, a = f * 2.0, a * 0.5
        return acc

    add("opensimplex noise3array x 6 octaves", osx, None,
        "OpenSimplex2 (numba parallel), grid API", None)
    sub = p[: n // 8]
    add("NumPy vectorised Perlin fBm (float64)", lambda: np_fbm3(sub), None,
        "run on 1/8 of the samples, time x8", 1)
    res = measure(cases, runs)
    ours = res[cases[0][0]][2]
    ref = res["NumPy vectorised Perlin fBm (float64)"][2]
    rate = {name: n / (res[name][0] * (8 if "NumPy" in name else 1)) / 1e6
            for name, *_ in cases}

    def peer(impl, t):
        return rate.get(f"{PEER_NAMES[impl]} ({t} thread{'s' if t > 1 else ''})") \
            if t else None

    err = float(np.abs(ours[: n // 8].astype(np.float64) - ref).max())
    print(f"{s}x{s} samples, 3-D Perlin fBm, {OCT} octaves, median of {runs} runs, "
          f"{os.cpu_count()} cores\n")
    print(f"| {'implementation':60s} | threads | Msamples/s | vs pyFNL | vs native FNL | "
          "vs FastNoise2 | note")
    print(f"|{'-' * 62}|---------|------------|----------|---------------|---------------|-----")
    for name, _, _, note in cases:
        t, ms = nthreads[name], rate[name]
        fnl_t, fn2_t = peer("fnl", t), peer("fn2", t)
        print(f"| {name:60s} | {res[name][1]:7.2f} | {ms:10.2f} | {_fmt(ms / rate[PY_FNL], 8)} | "
              f"{_fmt(ms / fnl_t if fnl_t else None, 13)} | "
              f"{_fmt(ms / fn2_t if fn2_t else None, 13)} | {note}")
    for name in missing:
        print(f"| {name:60s} | {'-':>7s} | {'-':>10s} | {'-':>8s} | {'-':>13s} | {'-':>13s} | "
              f"not available ({PEER_ENV} unset)")
    fr = res[PY_FNL][1]
    print(f"\nthreads = process CPU time / wall time (driver rows: the driver's own). "
          f"pyfastnoiselite: {fr:.2f}, i.e. "
          f"{'single-threaded' if fr < 1.2 else 'multi-threaded'} (gen_from_coords runs one C++ "
          "loop); texgraph splits the range over parallel.run's pool, TEXGRAPH_THREADS = the "
          "row's threads; opensimplex parallelises each grid call with numba prange. Ratio "
          "columns: this row's rate / the peer's at the same thread count.")
    goal_lines(rate)
    print(f"\nsanity: texgraph fbm3 (float32) vs the NumPy float64 fBm: max |diff| {err:.1e}")
    if driver:
        peer_sanity(driver, s, ours, res[PY_FNL][2])
    if not args.no_startup:
        print()
        startup_numbers()


if __name__ == "__main__":
    main()
