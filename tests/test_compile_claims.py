"""Compile claims (texgraph.kernels.compile_claims): processes sharing numba's cache compile
each kernel once. A process that needs a kernel another one is compiling waits and loads it
from the cache, or, deferring, gives up at once and names the kernel; the warm-up puts such
a job off instead of reporting it failed. Real processes and a fresh cache, tiny kernels."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

KERNELS = """
from numba import njit

@njit(cache=True)
def f(x):
    return x + 1

@njit(cache=True)
def g(x):
    return f(x) * 2
"""

CHILD = """
import json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[3])
import texgraph  # noqa: F401  (configures the cache)
from texgraph.kernels import compile_claims
import tinyk

role, sync = sys.argv[1], Path(sys.argv[2])
ks = {"f": tinyk.f, "g": tinyk.g}
assert compile_claims.install(ks)

def until(name):
    deadline = time.monotonic() + 120
    while not (sync / name).exists():
        assert time.monotonic() < deadline, f"the other process never wrote {name}"
        time.sleep(0.01)

out = {}
if role == "holder":
    with compile_claims._claim("f"):
        (sync / "held").touch()
        until("go")
        time.sleep(0.3)  # the other process is waiting on the claim by now
        out["f"] = tinyk.f(1)  # compiled and saved while still claimed
        out["released_at"] = time.time()
else:
    until("held")
    with compile_claims.deferring():
        try:
            tinyk.g(1)
            out["deferred_error"] = None
        except Exception as e:
            out["deferred_error"] = type(e).__name__
    out["busy"] = sorted(set(compile_claims.busy()))  # numba may retry a failing call
    out["g_after_busy"] = len(tinyk.g.signatures)
    (sync / "go").touch()
    out["g"] = tinyk.g(1)  # waits for the holder, then loads f from the cache
    out["returned_at"] = time.time()
for name, d in ks.items():
    out[name + "_misses"] = sum(d.stats.cache_misses.values())
    out[name + "_hits"] = sum(d.stats.cache_hits.values())
print(json.dumps(out))
"""


def _env(tmp_path):
    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
            "PYTHONPATH": str(ROOT)}


def _run_script(tmp_path, text: str) -> dict:
    """``text`` run as a script (spawned pools need a main module) on a fresh cache; the
    JSON of its last line."""
    script = tmp_path / "script.py"
    script.write_text(text)
    p = subprocess.run([sys.executable, str(script)], env=_env(tmp_path), cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_a_claimed_kernel_is_deferred_then_waited_for_and_loaded_not_compiled(tmp_path):
    (tmp_path / "mods").mkdir()
    (tmp_path / "mods" / "tinyk.py").write_text(KERNELS)
    sync = tmp_path / "sync"
    sync.mkdir()
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    procs = {role: subprocess.Popen(
        [sys.executable, str(script), role, str(sync), str(tmp_path / "mods")],
        env=_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for role in ("holder", "waiter")}
    res = {}
    try:
        for role, p in procs.items():
            out, err = p.communicate(timeout=300)
            assert p.returncode == 0, err[-3000:]
            res[role] = json.loads(out.strip().splitlines()[-1])
    finally:
        for p in procs.values():
            p.kill()
    holder, waiter = res["holder"], res["waiter"]
    # deferring: g's compile gave up at f's claim (numba reports it as a typing error of g)
    assert waiter["deferred_error"] is not None and waiter["busy"] == ["f"], waiter
    assert waiter["g_after_busy"] == 0
    # the holder compiled f; the waiter waited for the claim and loaded f from the cache
    assert holder["f"] == 2 and holder["f_misses"] == 1
    assert waiter["g"] == 4 and waiter["f_misses"] == 0 and waiter["f_hits"] == 1, waiter
    assert waiter["returned_at"] >= holder["released_at"] - 0.05


HOLD = """
import fcntl, os
from texgraph.kernels import compile_claims


def hold_every_claim(kernels):
    \"\"\"As another process compiling everything: a second open file holds each claim.\"\"\"
    compile_claims.folder().mkdir(parents=True, exist_ok=True)
    fds = []
    for name in kernels:
        fd = os.open(compile_claims.folder() / f"{name}.lock", os.O_RDONLY | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX)
        fds.append(fd)
    return fds
"""

SHARE = HOLD + """
import json
from texgraph import warmup
from texgraph.kernels import compile_claims

kernels = warmup.cached_kernels()
assert compile_claims.install(kernels)
job = next(j for j in warmup.all_jobs() if j.label == "constant defaults")
fds = hold_every_claim(kernels)
first = warmup.run_share([job], defer=True)
for fd in fds:
    os.close(fd)
again = warmup.run_share([job], defer=True)
print(json.dumps({"first": [len(first["deferred"]), first["failures"]],
                  "again": [len(again["deferred"]), again["failures"]]}))
"""


def test_the_warm_up_puts_off_a_job_whose_kernel_is_claimed_and_does_not_fail_it(tmp_path):
    res = _run_script(tmp_path, SHARE)
    assert res["first"] == [1, []], res  # put off, not failed
    assert res["again"] == [0, []], res  # claims free: it ran


def test_a_claim_that_cannot_be_taken_compiles_unclaimed_instead_of_failing(monkeypatch,
                                                                             tmp_path):
    """A vanished or read-only claims folder, or a file system without locks (ENOLCK):
    the compilation goes ahead unclaimed; a claim held elsewhere while deferring is Busy."""
    import errno
    import fcntl

    from texgraph.kernels import compile_claims as cc

    ran = []
    monkeypatch.setattr(cc, "folder", lambda: tmp_path / "missing" / "claims")
    with cc._claim("k"):
        ran.append("no folder")
    monkeypatch.setattr(cc, "folder", lambda: tmp_path)

    def no_locks(fd, op):
        raise OSError(errno.ENOLCK, "no locks available")

    with monkeypatch.context() as m:
        m.setattr(cc.fcntl, "flock", no_locks)
        with cc._claim("k"):
            ran.append("no locks")
    assert ran == ["no folder", "no locks"] and cc._held == set()
    # held by another open file (as by another process): deferring gives up, naming it
    fd = os.open(tmp_path / "k.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    cc.busy()
    try:
        with cc.deferring():
            try:
                with cc._claim("k"):
                    ran.append("claimed")
            except cc.Busy:
                ran.append("busy")
        assert ran[-1] == "busy" and cc.busy() == ["k"]
        # waiting: a holder that never lets go (stopped, hung) is waited for WAIT_S, then
        # the compilation goes ahead unclaimed
        monkeypatch.setattr(cc, "WAIT_S", 0.2)
        with cc._claim("k"):
            ran.append("unclaimed after the wait")
            assert cc._held == set()
    finally:
        os.close(fd)
    assert ran[-1] == "unclaimed after the wait" and cc.busy() == []
    with cc._claim("k"):  # released: taken, and held while inside
        assert cc._held == {"k"}
    assert cc._held == set()


POOL = HOLD + """
import json
import concurrent.futures as cf
from texgraph import warmup
from texgraph.kernels import compile_claims

if __name__ == "__main__":
    kernels = warmup.cached_kernels()
    jobs = [j for j in warmup.all_jobs() if j.label in ("checker defaults", "bricks defaults")]
    fds = hold_every_claim(kernels)
    real_wait = cf.wait

    def wait(fs, **kw):  # the claims end once a job came back put off
        done, rest = real_wait(fs, **kw)
        if fds and any(f.result()["deferred"] for f in done):
            while fds:
                os.close(fds.pop())
        return done, rest

    cf.wait = wait
    r = warmup.warm_up(2, job_list=jobs)
    print(json.dumps({"failures": r.failures, "deferred": r.deferred,
                      "compiled": sorted(r.compiled), "released": not fds}))
"""


def test_the_warm_up_pool_reruns_put_off_jobs_after_the_claims_end(tmp_path):
    """Two processes, every claim held elsewhere at the start: the jobs come back put off
    (not failed), run again once the claims end, and compile what each needs."""
    res = _run_script(tmp_path, POOL)
    assert res["failures"] == [] and res["released"], res
    assert res["deferred"] and set(res["deferred"]) <= {"checker defaults", "bricks defaults"}
    # each job really ran (a dropped one would leave its own kernel uncompiled)
    assert {"kernels.pattern.checker3", "kernels.pattern.bricks"} <= set(res["compiled"]), res


HELPER = """
import json
from texgraph import warmup
from server.work import Warmup

graph = {"texgraph": 1, "outputs": {"diffuse": "c.color"},
         "nodes": {"c": {"type": "constant", "params": {"color": [0.5, 0.2, 0.1]}}}}
if __name__ == "__main__":
    before = warmup.cache_coverage()
    w = Warmup()
    w.start({"c": graph}).join()
    ks = warmup.cached_kernels()
    here = {n: (sum(d.stats.cache_misses.values()), sum(d.stats.cache_hits.values()))
            for n, d in ks.items() if d.signatures}
    claimed = all(getattr(d, "_texgraph_claimed", False) for d in ks.values())
    print(json.dumps({"before": before, "after": warmup.cache_coverage(), "helper": w.helper,
                      "error": w.error, "here": here, "claimed": claimed}))
"""


def test_a_cold_service_warm_up_compiles_in_a_helper_and_loads_here(tmp_path):
    """The service's warm-up on a cold cache: a spawned helper compiles the graphs' kernels
    and this process loads every one of them from the cache (compiling none itself)."""
    res = _run_script(tmp_path, HELPER)
    assert res["before"] == 0.0 and res["after"] > 0.0 and res["error"] is None, res
    helper = res["helper"]
    assert helper is not None and helper["failures"] == [] and helper["compiled"], res
    assert res["claimed"]  # this process's compilations are claimed too (beside the helper)
    # every kernel this process called, the helper had compiled: loaded here, not compiled
    # (the helpers only inlined into them are never loaded on their own)
    assert "renderer.tonemap.finish_srgb8_kernel" in res["here"]
    assert set(res["here"]) <= set(helper["compiled"]), res
    for name, (misses, hits) in res["here"].items():
        assert misses == 0 and hits > 0, (name, misses, hits)


STOP = """
import json, multiprocessing, threading
from texgraph import warmup

if __name__ == "__main__":
    jobs = warmup.example_jobs()  # cold: far more than a few seconds of compiling
    stop = threading.Event()
    threading.Timer(4.0, stop.set).start()
    r = warmup.warm_up(1, job_list=jobs, spawn=True, stop=stop)
    print(json.dumps({"jobs": len(jobs), "unrun": r.stopped, "failures": r.failures,
                      "alive": len(multiprocessing.active_children())}))
"""


def test_a_stopped_helper_pool_ends_its_process_instead_of_waiting(tmp_path):
    """A service shutting down sets the warm-up's stop event: the helper process is ended
    and warm_up returns without running the rest (no failures reported for them)."""
    res = _run_script(tmp_path, STOP)
    assert res["alive"] == 0 and res["failures"] == [], res
    assert 0 < len(res["unrun"]) <= res["jobs"], res  # left unrun, not waited for
