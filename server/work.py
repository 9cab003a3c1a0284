"""Bounded, fair execution of bakes and renders, with a time budget.

``WorkPool`` runs at most ``max_concurrent`` jobs at once (its worker threads), at most
``max_per_client`` of them for one client, taking clients in turn, and accepts at most
``max_queue`` more waiting; beyond that a request is refused at once with 503. A plain-def
handler submits its job and waits ``timeout_s``: a job still queued then is cancelled (503),
a running one is answered with 504 while it finishes in the background, still holding its
worker, so overruns cannot pile up past the bound. Kernel compilation does not count against
the budget (server/compile_clock.py): a job's deadline moves by the seconds its thread
spends in numba's compiler (compiling, or waiting for another thread's or process's
compilation), up to ``MAX_COMPILE_GRACE_S``. The texgraph kernels split their own
loops over texgraph.kernels.parallel's shared, core-sized pool.
"""

from __future__ import annotations

import contextvars
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from texgraph.core.errors import Problem

from .errors import ApiError

log = logging.getLogger("texgraph.server")
MAX_COMPILE_GRACE_S = 600.0  # every kernel from cold takes well under this


CLIENT: contextvars.ContextVar[str] = contextvars.ContextVar("texgraph_client", default="")


class _OverBudget(Exception):
    """A job's time budget ran out (told apart from a TimeoutError the job raised)."""


class WorkPool:
    """``workers`` threads taking jobs fairly: round-robin over the clients with jobs queued
    (``CLIENT``, as server/access.py ``client_key`` records it: the remote address, or a
    loopback peer's connection), each client running
    at most ``per_client`` jobs at once (default: all workers but one), so one client's long
    jobs (a 16-tile export, a batch of bakes) leave a worker for everyone else. Admission is
    global: ``workers + max_queue`` jobs running or queued, then 503."""

    def __init__(self, workers: int, max_queue: int, timeout_s: float,
                 per_client: int | None = None,
                 compile_seconds: Callable[[int], float] | None = None):
        self.workers, self.max_queue, self.timeout_s = workers, max_queue, timeout_s
        if compile_seconds is None:
            from . import compile_clock

            compile_clock.install()
            compile_seconds = compile_clock.seconds
        self.compile_seconds = compile_seconds  # per thread: not counted against timeout_s
        self.per_client = per_client or max(1, workers - 1)
        self._slots = threading.BoundedSemaphore(workers + max_queue)
        self._lock = threading.Lock()
        self._cv = threading.Condition(self._lock)
        self._queues: dict[str, deque] = {}  # client -> its queued (future, fn); dict order:
        self._running: dict[str, int] = {}  # the round-robin, served clients move to the end
        self._threads: list[threading.Thread] = []
        self._generation = 0  # bumped by shutdown: its threads exit
        self.pending = 0  # running or queued

    def _release(self, fut: Future) -> None:
        with self._lock:
            self.pending -= 1
        self._slots.release()

    def run(self, fn: Callable[[], Any]) -> tuple[Any, float]:
        """``fn()`` on a worker; returns (result, seconds spent queued). Exceptions from
        ``fn`` propagate unchanged (the app's handlers map them)."""
        timeout = self.timeout_s
        if not self._slots.acquire(blocking=False):
            raise ApiError(503, "server busy", Problem(None, None, (
                f"{self.workers} jobs running and {self.max_queue} queued (limits "
                "max_concurrent, max_queue); retry shortly")), headers={"Retry-After": "1"})
        submitted = time.perf_counter()
        started: list[float] = []
        worker: list[tuple[int, float]] = []  # (thread ident, its compile seconds at start)

        def job():
            started.append(time.perf_counter())
            ident = threading.get_ident()
            worker.append((ident, self.compile_seconds(ident)))
            return fn()

        fut: Future = Future()
        fut.add_done_callback(self._release)
        with self._cv:
            self.pending += 1
            self._start_threads()
            self._queues.setdefault(CLIENT.get(), deque()).append((fut, job))
            self._cv.notify()
        try:
            result = self._wait(fut, submitted, timeout, worker)
        except _OverBudget:
            if fut.cancel():
                raise ApiError(503, "server busy", Problem(None, None, (
                    f"waited {timeout:g} s for a free worker (limit timeout_s); retry "
                    "shortly")), headers={"Retry-After": "2"}) from None
            log.warning("job exceeded its time budget of %g s; it finishes in the background",
                        timeout)
            raise ApiError(504, "time budget exceeded", Problem(None, None, (
                f"the work took longer than the limit timeout_s = {timeout:g} s; use a "
                "smaller size or a simpler graph"))) from None
        return result, (started[0] - submitted) if started else 0.0

    def _wait(self, fut: Future, submitted: float, timeout: float,
              worker: list[tuple[int, float]]) -> Any:
        """``fut``'s result within ``timeout`` seconds of ``submitted`` plus the seconds the
        job's own thread has spent in numba's compiler since it started (at most
        MAX_COMPILE_GRACE_S; ``worker`` gets (thread, compile seconds) at its start)."""
        def grace() -> float:
            if not worker:
                return 0.0  # still queued
            ident, c0 = worker[0]
            return min(self.compile_seconds(ident) - c0, MAX_COMPILE_GRACE_S)

        while True:
            given = grace()
            left = submitted + timeout + given - time.perf_counter()
            try:  # at least a short wait: no spinning while a compilation runs on
                return fut.result(timeout=max(left, 0.05))
            except FutureTimeout:
                if fut.done():  # done meanwhile, or the job raised a TimeoutError itself
                    return fut.result()
                if grace() <= given:
                    raise _OverBudget from None  # no compilation since: the budget is spent

    def _start_threads(self) -> None:
        """Workers, started on first use and again after a shutdown (app restarts); under
        the lock."""
        self._threads = [t for t in self._threads if t.is_alive()]
        while len(self._threads) < self.workers:
            t = threading.Thread(target=self._work, args=(self._generation,), daemon=True,
                                 name=f"texgraph-job-{len(self._threads)}")
            t.start()
            self._threads.append(t)

    def _next(self) -> tuple[str, Future, Callable[[], Any]] | None:
        """The first client in round-robin order with a job queued and a free share; under
        the lock."""
        for client, q in self._queues.items():
            if self._running.get(client, 0) < self.per_client:
                fut, fn = q.popleft()
                del self._queues[client]
                if q:
                    self._queues[client] = q  # to the end: the others go first next time
                self._running[client] = self._running.get(client, 0) + 1
                return client, fut, fn
        return None

    def _work(self, generation: int) -> None:
        while True:
            with self._cv:
                item = None
                while item is None:
                    if generation != self._generation:
                        return
                    item = self._next()
                    if item is None:
                        self._cv.wait()
            client, fut, fn = item
            try:
                if fut.set_running_or_notify_cancel():  # False: cancelled while queued
                    try:
                        fut.set_result(fn())
                    except BaseException as e:  # noqa: BLE001  (the caller re-raises it)
                        fut.set_exception(e)
            finally:
                with self._cv:
                    self._running[client] -= 1
                    if not self._running[client]:
                        del self._running[client]
                    self._cv.notify_all()

    def shutdown(self) -> None:
        """Cancel queued jobs; running ones finish in the background (their threads exit)."""
        with self._cv:
            queued = [fut for q in self._queues.values() for fut, _ in q]
            self._queues.clear()
            self._generation += 1
            self._threads = []
            self._cv.notify_all()
        for fut in queued:
            fut.cancel()


class Warmup:
    """Compiles (or loads from numba's cache) the kernels in a daemon thread at start-up by
    baking and rendering the examples at 8 x 8, so the first user request does not pay for
    it. On a cold cache (under ``COLD`` of the kernels cached: an install without ``texgraph
    warmup``) a spawned helper process first compiles them beside this one, which serves the
    page's first requests meanwhile: each compilation in either process is claimed
    (texgraph.kernels.compile_claims), so a kernel one of them is compiling, the other waits
    for and loads, and the two cores compile different kernels. ``helper`` holds the
    helper's report (texgraph.warmup.Report.to_dict) when it ran."""

    COLD = 0.5

    def __init__(self, helper: bool = True):
        self.done = threading.Event()
        self.seconds: float | None = None
        self.error: str | None = None
        self.use_helper = helper
        self.helper: dict | None = None
        self._stop = threading.Event()

    def stop(self) -> None:
        """At shutdown: end the helper process, if one runs, instead of waiting for it."""
        self._stop.set()

    def start(self, graphs: dict[str, dict]) -> threading.Thread | None:
        """Warm up on ``graphs`` (name -> data: the examples, first the one the editor opens
        first), each baked and rendered as ``texgraph warmup`` does (texgraph.warmup)."""
        if not graphs:
            self.done.set()
            return None
        t = threading.Thread(target=self._run, args=(graphs,), name="texgraph-warmup",
                             daemon=True)
        t.start()
        return t

    def _run(self, graphs: dict[str, dict]) -> None:
        from texgraph.core.engine import Engine
        from texgraph.warmup import graph_jobs, run_job

        t0 = time.perf_counter()
        engine = Engine(cache_bytes=8 << 20)  # private: keeps the shared cache clean
        jobs = graph_jobs(graphs)
        try:
            try:
                self._helper(jobs)
            except BaseException as e:  # noqa: BLE001  (SIGINT in the helper included)
                log.warning("warm-up helper failed: %s: %s", type(e).__name__, e)
            for job in jobs:
                if self._stop.is_set():
                    return
                try:
                    run_job(job, engine)
                except Exception as e:  # noqa: BLE001  (a failed warm-up only costs speed)
                    self.error = f"{type(e).__name__}: {e}"
                    log.warning("warm-up %s failed: %s", job.label, self.error)
            self.seconds = time.perf_counter() - t0
            log.info("warm-up of %d graphs finished in %.1f s", len(graphs), self.seconds)
        finally:
            self.done.set()

    def _helper(self, jobs: list) -> None:
        """On a cold cache, the jobs compiled by a spawned helper, this process's own
        compilations claimed from now on (a claim only costs a lock file per compilation)."""
        from texgraph import warmup
        from texgraph.kernels import compile_claims

        if not self.use_helper or warmup.cache_coverage() >= self.COLD:
            return
        if not compile_claims.install(warmup.cached_kernels()):
            return  # unclaimed, both processes would compile the same kernels
        report = warmup.warm_up(1, job_list=jobs, spawn=True, stop=self._stop)
        self.helper = report.to_dict()
        log.info("warm-up helper compiled %d kernels in %.1f s", len(report.compiled),
                 report.seconds)
