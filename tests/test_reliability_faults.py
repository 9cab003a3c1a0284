"""Faults: a kernel that raises, numba's cache shared by concurrent compilers, concurrent
edits through the shared result cache, processes killed while writing, graph files.

* A node adapter forced to raise (RuntimeError, MemoryError, ZeroDivisionError: a bug;
  ValueError: bad input) fails only the requests that use it: a JSON 500 that reveals
  nothing (or a 422 naming the node), while concurrent requests all succeed and the work
  pool is left with no job pending.
* Two processes compile the same kernels at the same moment into one fresh NUMBA_CACHE_DIR;
  a third process then loads everything from that cache (no compilation) and all three bake
  bit-identical channels.
* Concurrent evaluations of randomly edited graphs through one shared, small (constantly
  evicting) Engine cache are compared with uncached evaluations: never a stale result.
  The same through the service (npy bakes from 8 threads).
* ``texgraph bake --npy`` and ``texgraph render --frames`` are SIGKILLed at several
  moments (when a temporary file appears, when outputs appear, at fixed delays): every
  file left under a final name is complete (PNGs decode fully at the right size, .npy
  load with the right shape, GIFs have every frame, manifest.json parses and its files
  exist).
* Evaluating a graph (API, CLI, service) never modifies the graph file (hash and mtime).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from server import Settings, create_app
from texgraph import api
from texgraph.core.engine import Engine
from texgraph.core.spec import REGISTRY

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "TEXGRAPH_THREADS": "2"}


def example(name: str) -> dict:
    return json.loads((EXAMPLES / f"{name}.json").read_text())


# -- a kernel that raises -----------------------------------------------------------------
BOMB_SEED = 4242


@pytest.fixture
def exploding_marble(monkeypatch):
    """marble raises ``exc`` when its seed is BOMB_SEED, and works otherwise."""
    original = REGISTRY["marble"]
    box: dict = {}

    def fn(ctx, inputs, params):
        if params["seed"] == BOMB_SEED:
            raise box["exc"]("forced failure inside the marble kernel (secret detail)")
        return original.fn(ctx, inputs, params)

    monkeypatch.setitem(REGISTRY, "marble", replace(original, fn=fn))
    return box


@pytest.mark.parametrize("exc, status", [(RuntimeError, 500), (MemoryError, 500),
                                         (ZeroDivisionError, 500), (ValueError, 422)])
def test_kernel_exception_fails_only_that_request(tmp_path, exploding_marble, exc, status):
    exploding_marble["exc"] = exc
    app = create_app(Settings(warmup=False, examples_dir=tmp_path, max_concurrent=2,
                              max_queue=32))
    good_graphs = []
    for k in range(12):
        g = example("marble")
        g["nodes"]["veins"]["params"]["seed"] = k  # distinct graphs: no cache sharing
        good_graphs.append(g)
    bad = example("marble")
    bad["nodes"]["veins"]["params"]["seed"] = BOMB_SEED
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as client:
        def post(graph, endpoint):
            return client.post(endpoint, json={"graph": graph, "width": 24, "height": 24})

        jobs = [(g, ep, True) for g in good_graphs for ep in ("/api/bake", "/api/render")]
        jobs[3:3] = [(bad, "/api/bake", False), (bad, "/api/render", False)]
        jobs[15:15] = [(bad, "/api/render", False), (bad, "/api/bake", False)]
        with ThreadPoolExecutor(8) as ex:
            results = list(ex.map(lambda j: (j, post(j[0], j[1])), jobs))
        for (_graph, endpoint, ok), r in results:
            if ok:
                assert r.status_code == 200, (endpoint, r.text[:300])
                continue
            assert r.status_code == status, r.text
            body = r.json()
            assert set(body) == {"error", "problems"}
            if status == 500:
                assert body == {"error": "internal error (logged on the server)",
                                "problems": []}
                assert "secret" not in r.text
            else:
                (p,) = body["problems"]
                assert p["node"] == "veins" and "forced failure" in p["message"]
        svc = app.state.service
        assert svc.pool.pending == 0
        # the failure left nothing behind: the same bad graph fails again (no partial cache
        # entry), and good requests still succeed
        assert post(bad, "/api/bake").status_code == status
        assert post(good_graphs[0], "/api/render").status_code == 200
        assert client.get("/api/health").json()["busy"] == 0


# -- numba's cache under concurrent compilation --------------------------------------------
COMPILE_SCRIPT = r"""
import hashlib, importlib, json, os, pkgutil, sys, time
from pathlib import Path
ready, go = Path(sys.argv[1]), Path(sys.argv[2])
import numpy as np
from numba.core.dispatcher import Dispatcher
import texgraph.kernels as K
from texgraph import api
ready.touch()
deadline = time.monotonic() + 60
while not go.exists() and time.monotonic() < deadline:  # start compiling together
    time.sleep(0.001)
h = hashlib.sha256()
for path in sys.argv[3:]:
    images = api.bake(api.load(path), 24, 24)
    for name in sorted(images):
        h.update(name.encode())
        h.update(np.ascontiguousarray(images[name]).tobytes())
hits = misses = 0
for m in pkgutil.iter_modules(K.__path__):
    for v in vars(importlib.import_module("texgraph.kernels." + m.name)).values():
        if isinstance(v, Dispatcher):
            hits += sum(v.stats.cache_hits.values())
            misses += sum(v.stats.cache_misses.values())
print(json.dumps({"hash": h.hexdigest(), "hits": hits, "misses": misses}))
"""


def test_numba_cache_shared_by_concurrent_compilers(tmp_path):
    cache = tmp_path / "numba-cache"
    script = tmp_path / "compile.py"
    script.write_text(COMPILE_SCRIPT)
    graphs = [str(p) for p in sorted(EXAMPLES.glob("*.json"))]
    env = {**ENV, "NUMBA_CACHE_DIR": str(cache)}
    go = tmp_path / "go"

    def start(tag: str) -> tuple[subprocess.Popen, Path]:
        ready = tmp_path / f"ready-{tag}"
        proc = subprocess.Popen([sys.executable, str(script), str(ready), str(go), *graphs],
                                env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        return proc, ready

    pair = [start("a"), start("b")]
    deadline = time.monotonic() + 60
    while not all(r.exists() for _, r in pair) and time.monotonic() < deadline:
        time.sleep(0.01)
    go.touch()
    results = []
    for proc, _ in pair:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]
        results.append(json.loads(out.strip().splitlines()[-1]))
    assert all(r["misses"] > 0 for r in results), results  # both really compiled
    assert list(cache.rglob("*.nbi")) and list(cache.rglob("*.nbc"))
    third, _ = start("c")
    out, err = third.communicate(timeout=300)
    assert third.returncode == 0, err[-3000:]
    loaded = json.loads(out.strip().splitlines()[-1])
    assert loaded["misses"] == 0 and loaded["hits"] > 0, loaded  # everything from the cache
    assert results[0]["hash"] == results[1]["hash"] == loaded["hash"]


# -- concurrent edits through the shared cache ---------------------------------------------
EDITABLE = {  # example -> [(node, param, lo, hi)] float params a slider would move
    "marble": [("veins", "frequency", 1.0, 8.0), ("veins", "amplitude", 0.0, 8.0),
               ("sharp", "gamma", 0.5, 4.0)],
    "layered": [("cobbles", "jitter", 0.0, 1.0), ("moss_noise", "scale", 1.0, 6.0)],
}
SIDE = 16


@st.composite
def edits(draw):
    name = draw(st.sampled_from(sorted(EDITABLE)))
    out = []
    for _ in range(draw(st.integers(4, 12))):
        node, param, lo, hi = draw(st.sampled_from(EDITABLE[name]))
        # few distinct values, so threads collide on the same keys as well as differ
        value = lo + (hi - lo) * draw(st.integers(0, 4)) / 4
        out.append((node, param, value))
    return name, out


def edited(name: str, node: str, param: str, value: float) -> dict:
    g = example(name)
    g["nodes"][node].setdefault("params", {})[param] = value
    return g


def bake_bytes(graph: dict, engine: Engine) -> dict[str, bytes]:
    return {k: v.tobytes() for k, v in api.bake(graph, SIDE, SIDE, engine=engine).items()}


@settings(max_examples=30, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(edits())
def test_concurrent_edits_never_return_stale_results(case):
    name, changes = case
    shared = Engine(cache_bytes=96 << 10)  # a few node results: constant eviction
    graphs = [edited(name, *c) for c in changes]
    truth = [bake_bytes(g, Engine(cache_bytes=0)) for g in graphs]
    order = list(range(len(graphs))) * 3
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(lambda i: (i, bake_bytes(graphs[i], shared)), order))
    for i, result in got:
        assert result == truth[i], changes[i]


def test_concurrent_edits_through_the_service(tmp_path):
    app = create_app(Settings(warmup=False, examples_dir=tmp_path, cache_bytes=256 << 10,
                              max_concurrent=2, max_queue=32))
    values = [1.0 + 0.5 * k for k in range(8)]
    graphs = [edited("marble", "veins", "frequency", v) for v in values]
    truth = [api.bake(g, SIDE, SIDE, channels=["diffuse"], engine=Engine(cache_bytes=0))
             ["diffuse"] for g in graphs]
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as client:
        def one(i):
            r = client.post("/api/bake", json={"graph": graphs[i], "width": SIDE,
                                               "height": SIDE, "channels": ["diffuse"],
                                               "format": "npy"})
            assert r.status_code == 200, r.text
            return i, np.load(io.BytesIO(r.content))

        with ThreadPoolExecutor(8) as ex:
            for i, arr in ex.map(one, list(range(len(graphs))) * 4):
                assert arr.tobytes() == truth[i].reshape(arr.shape).tobytes(), values[i]


# -- killed while writing -------------------------------------------------------------------
def _snapshot(folder: Path) -> set[str]:
    try:
        return set(os.listdir(folder))
    except FileNotFoundError:
        return set()


def run_and_kill(cmd: list[str], folder: Path, when) -> bool:
    """Start ``cmd``; SIGKILL it as soon as ``when(entries, seconds)`` is true (polling the
    output folder every millisecond). Returns whether it was killed before exiting."""
    proc = subprocess.Popen(cmd, env=ENV, cwd=folder.parent, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    try:
        while proc.poll() is None:
            if when(_snapshot(folder), time.monotonic() - t0):
                proc.send_signal(signal.SIGKILL)
                proc.wait(timeout=30)
                return True
            time.sleep(0.001)
            if time.monotonic() - t0 > 120:
                raise AssertionError("the command did not finish")
        return False
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def temporary(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp")


def check_bake_folder(folder: Path, side: int) -> set[str]:
    """Every file under a final name is complete. Returns the final names."""
    names = _snapshot(folder)
    final = {n for n in names if not temporary(n)}
    for n in final:
        path = folder / n
        if n.endswith(".png"):
            with Image.open(path) as im:
                im.load()  # decodes every row: raises on a truncated file
                assert im.size == (side, side), n
        elif n.endswith(".npy"):
            arr = np.load(path)
            assert arr.shape[:2] == (side, side), n
        elif n == "manifest.json":
            manifest = json.loads(path.read_text())
            for entry in manifest["channels"].values():
                assert entry["file"] in final and entry.get("npy", entry["file"]) in final
        else:
            raise AssertionError(f"unexpected file {n}")
    return final


BAKE_SIDE = 1024


def kill_moments():
    """(label, when) pairs: when(entries, seconds) -> kill now."""
    return [
        ("first temporary file", lambda names, s: any(temporary(n) for n in names)),
        ("first .npy under its name", lambda names, s: any(n.endswith(".npy")
                                                           for n in names)),
        ("second PNG", lambda names, s: sum(n.endswith(".png") for n in names) >= 2),
        ("temporary file after a PNG", lambda names, s: any(n.endswith(".png") for n in names)
         and any(temporary(n) for n in names)),
        ("manifest temporary", lambda names, s: any(temporary(n) and "manifest" in n
                                                    for n in names)),
    ]


def test_bake_killed_mid_write_leaves_only_complete_files(tmp_path):
    graph = tmp_path / "marble.json"
    shutil.copy(EXAMPLES / "marble.json", graph)
    killed = 0
    for k, (label, when) in enumerate(kill_moments()):
        out = tmp_path / f"out{k}"
        cmd = [sys.executable, "-m", "texgraph.cli", "bake", str(graph), "--size",
               str(BAKE_SIDE), "--npy", "--out", str(out)]
        killed += run_and_kill(cmd, out, when)
        try:
            check_bake_folder(out, BAKE_SIDE)
        except Exception as e:
            raise AssertionError(f"killed at {label}: {e}") from e
    assert killed >= 2  # the moments were caught before the process finished
    # a run that is not killed leaves a complete set, and no temporary file
    out = tmp_path / "complete"
    assert not run_and_kill([sys.executable, "-m", "texgraph.cli", "bake", str(graph),
                             "--size", "64", "--npy", "--out", str(out)], out,
                            lambda names, s: False)
    final = check_bake_folder(out, 64)
    assert "manifest.json" in final and final == _snapshot(out)


def test_render_killed_mid_write_leaves_no_truncated_image(tmp_path):
    graph = tmp_path / "marble.json"
    moving = example("marble")
    moving["nodes"]["veins"]["params"]["speed"] = 3.0  # every frame differs: none merged
    graph.write_text(json.dumps(moving))
    for k, (frames, when) in enumerate([
            (8, lambda names, s: any(temporary(n) for n in names)),
            (1, lambda names, s: any(temporary(n) for n in names)),
            (8, lambda names, s: s > 2.5)]):
        folder = tmp_path / f"r{k}"
        folder.mkdir()
        target = folder / ("anim.gif" if frames > 1 else "still.png")
        cmd = [sys.executable, "-m", "texgraph.cli", "render", str(graph), "--size", "160",
               "--frames", str(frames), "-o", str(target)]
        run_and_kill(cmd, folder, when)
        for n in _snapshot(folder):
            if temporary(n):
                continue
            assert n == target.name
            with Image.open(folder / n) as im:
                assert im.size == (160, 160)
                assert getattr(im, "n_frames", 1) == frames
                for i in range(frames):
                    im.seek(i)
                    im.load()


# -- graph files are read-only to evaluation ------------------------------------------------
def _fingerprint(path: Path) -> tuple[str, int, int]:
    st_ = path.stat()
    return hashlib.sha256(path.read_bytes()).hexdigest(), st_.st_mtime_ns, st_.st_size


def test_evaluation_never_modifies_the_graph_file(tmp_path):
    examples = tmp_path / "examples"
    examples.mkdir()
    for p in EXAMPLES.glob("*.json"):
        shutil.copy(p, examples / p.name)
    os.utime(examples / "marble.json", ns=(1_000_000_000, 1_000_000_000))
    before = {p.name: _fingerprint(p) for p in examples.glob("*.json")}
    path = examples / "marble.json"
    graph = api.load(path)
    api.bake(graph, 16, 16)
    api.render(graph, None, 16, 16)
    api.bake(str(path), 8, 8)
    for cmd in (["validate", str(path)],
                ["bake", str(path), "--size", "16", "--out", str(tmp_path / "b")],
                ["render", str(path), "--size", "16", "-o", str(tmp_path / "r.png")]):
        subprocess.run([sys.executable, "-m", "texgraph.cli", *cmd], env=ENV, check=True,
                       capture_output=True, timeout=120)
    app = create_app(Settings(warmup=True, examples_dir=examples))
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as client:
        app.state.service.warmup.done.wait(60)
        for name in ("marble", "bricks"):
            g = client.get(f"/api/examples/{name}").json()
            assert client.post("/api/render", json={"graph": g, "width": 16,
                                                    "height": 16}).status_code == 200
    after = {p.name: _fingerprint(p) for p in examples.glob("*.json")}
    assert after == before
