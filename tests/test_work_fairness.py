"""Per-client fairness of the service's work pool (issue 18 section 2; server/work.py):
clients take turns for the workers and one client runs at most ``per_client`` jobs at once,
so a second client's job starts while the first's long jobs wait; admission, time budget,
cancellation and errors behave as before; the client is the request's address (a loopback
peer's: its connection)."""

from __future__ import annotations

import threading
import time

import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

from server.errors import ApiError
from server.main import create_app
from server.settings import Settings
from server.work import CLIENT, WorkPool


def submit(pool, client, name, seconds, log, results):
    """Run a job named ``name`` for ``client`` on a thread; returns once it is queued (or
    running), so that submissions keep their order on a loaded machine."""
    def job():
        log.append(name)
        time.sleep(seconds)
        return name

    def run():
        CLIENT.set(client)
        try:
            results[name] = pool.run(job)[0]
        except ApiError as e:
            results[name] = e.status
    before = pool.pending
    t = threading.Thread(target=run)
    t.start()
    wait_for(lambda: pool.pending > before or name in results)
    return t


def wait_for(cond, seconds=10.0):
    deadline = time.monotonic() + seconds
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_a_second_client_does_not_wait_for_the_first_clients_queue():
    pool = WorkPool(2, 16, 30.0)  # per_client: 2 - 1 = 1
    log, res = [], {}
    ts = [submit(pool, "A", f"A{i}", 1.0, log, res) for i in range(4)]
    wait_for(lambda: log == ["A0"])
    ts.append(submit(pool, "B", "B0", 0.01, log, res))
    wait_for(lambda: "B0" in res)
    # A holds one worker (its cap), so B got the other while A0 still ran
    assert log == ["A0", "B0"]
    for t in ts:
        t.join()
    assert log == ["A0", "B0", "A1", "A2", "A3"]
    assert res == {n: n for n in log}
    pool.shutdown()


def test_clients_take_turns_on_one_worker():
    pool = WorkPool(1, 16, 30.0)
    log, res = [], {}
    gate = threading.Event()

    def hold():
        gate.wait(10)
    CLIENT.set("H")
    holder = threading.Thread(target=lambda: pool.run(hold))
    holder.start()
    wait_for(lambda: pool.pending == 1)
    ts = [submit(pool, c, f"{c}{i}", 0.0, log, res) for i in range(3) for c in "AB"]
    gate.set()
    for t in [holder, *ts]:
        t.join()
    assert log == ["A0", "B0", "A1", "B1", "A2", "B2"]
    pool.shutdown()


def test_admission_timeout_and_errors():
    pool = WorkPool(1, 1, 1.0)
    log, res = [], {}
    ts = [submit(pool, "A", "long", 2.0, log, res)]
    wait_for(lambda: log == ["long"])
    ts.append(submit(pool, "B", "queued", 0.0, log, res))
    ts.append(submit(pool, "C", "refused", 0.0, log, res))
    for t in ts:
        t.join()
    # over its budget: 504 while it finishes; queued past the budget: cancelled, 503; no room:
    # 503 at once; the cancelled job never ran
    assert res == {"long": 504, "queued": 503, "refused": 503}
    wait_for(lambda: pool.pending == 0)
    assert log == ["long"]

    def boom():
        raise ValueError("bad input")
    with pytest.raises(ValueError, match="bad input"):
        pool.run(boom)
    assert pool.run(lambda: 7)[0] == 7  # the worker survived the exception
    pool.shutdown()
    assert pool.run(lambda: 8)[0] == 8  # restarted after a shutdown


def test_per_client_setting_and_health():
    assert WorkPool(4, 1, 1.0).per_client == 3
    assert WorkPool(1, 1, 1.0).per_client == 1
    assert WorkPool(4, 1, 1.0, per_client=4).per_client == 4
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(
            warmup=False, max_concurrent=3))) as c:
        assert c.get("/api/health").json()["limits"]["max_per_client"] == 2


def test_the_client_is_the_requests_address():
    app = create_app(Settings(warmup=False))
    seen = []
    pool = app.state.service.pool
    real = pool.run

    def spy(fn):
        seen.append(CLIENT.get())
        return real(fn)
    pool.run = spy
    graph = {"texgraph": 1, "nodes": {"c": {"type": "constant", "params": {"value": 0.5}}},
             "outputs": {"diffuse": "c"}}
    with TestClient(base_url=LOOPBACK, app=app, client=("10.1.2.3", 5000)) as c:
        r = c.post("/api/bake", json={"graph": graph, "width": 4, "height": 4,
                                      "format": "json"})
    assert r.status_code == 200 and seen == ["10.1.2.3"]
    # loopback peers (one machine: tabs, tools) take turns per connection
    with TestClient(base_url=LOOPBACK, app=app, client=("127.0.0.1", 5001)) as c:
        c.post("/api/bake", json={"graph": graph, "width": 4, "height": 4, "format": "json"})
    assert seen[-1] == "127.0.0.1:5001"


def test_kernel_compilation_does_not_count_against_the_time_budget():
    """A job that compiles a fresh numba function takes longer than its 20 ms budget, and
    is answered (its thread's compile seconds move the deadline); the same overrun without
    any compilation is a 504. The clock is server/compile_clock.py's, on numba's events."""
    from numba import njit

    from server import compile_clock

    pool = WorkPool(1, 1, 0.02)

    def series(n):
        s = 0.0
        for i in range(n):
            s += (i % 7) * 0.5 if i % 3 else i ** 0.5
        return s

    seen = {}

    def compiles():
        seen["thread"] = threading.get_ident()
        seen["c0"] = compile_clock.seconds()  # this (the worker's) thread's clock
        return njit(series)(10)  # a new dispatcher each call: numba compiles it (no cache)

    t0 = time.perf_counter()
    value, _ = pool.run(compiles)
    took = time.perf_counter() - t0
    assert value == pytest.approx(series(10), rel=1e-12)
    compiled = compile_clock.seconds(seen["thread"]) - seen["c0"]
    assert compiled > 0.02 and took > 0.02, (compiled, took)  # really over the budget
    with pytest.raises(ApiError) as e:
        pool.run(lambda: time.sleep(0.3))
    assert e.value.status == 504
    pool.shutdown()


def test_the_compile_grace_is_bounded_and_only_the_jobs_own_thread(monkeypatch):
    """A fake per-thread compile clock: seconds the job's thread compiles extend its
    deadline; seconds compiled before the job, or by other threads meanwhile, do not; the
    grace stops at MAX_COMPILE_GRACE_S; a TimeoutError the job raises is its own, not a 504."""
    import server.work as work

    clock: dict[int, float] = {}
    other = -1  # another thread's clock: never granted
    pool = WorkPool(1, 1, 0.2, compile_seconds=lambda ident: clock.get(ident, 0.0))

    def compiling_for(wall, here=True):
        def job():
            me = threading.get_ident() if here else other
            clock[me] = clock.get(me, 0.0) + 100.0  # compiled before this stretch: no grace
            t_end = time.perf_counter() + wall
            while time.perf_counter() < t_end:
                time.sleep(0.01)
                clock[me] += 0.011  # compiling the whole time (a little faster than wall)
            return "done"
        return job

    assert pool.run(compiling_for(0.8))[0] == "done"  # 0.8 s compiling: answered
    with pytest.raises(ApiError) as e:
        pool.run(compiling_for(0.8, here=False))  # another thread compiling: 504
    assert e.value.status == 504
    time.sleep(0.8)  # the overrun finishes
    monkeypatch.setattr(work, "MAX_COMPILE_GRACE_S", 0.1)
    with pytest.raises(ApiError) as e:
        pool.run(compiling_for(0.8))  # compiling, but past the grace's bound
    assert e.value.status == 504
    time.sleep(0.8)

    def times_out():
        raise TimeoutError("an upstream read timed out")

    with pytest.raises(TimeoutError, match="upstream"):
        pool.run(times_out)
    pool.shutdown()
