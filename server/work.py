"""Bounded execution of bakes and renders, with a time budget.

``WorkPool`` runs at most ``max_concurrent`` jobs at once (its worker threads are the
semaphore) and accepts at most ``max_queue`` more waiting; beyond that a request is refused
at once with 503. A plain-def handler submits its job and waits ``timeout_s``: a job still
queued then is cancelled (503), a running one is answered with 504 while it finishes in the
background, still holding its worker, so overruns cannot pile up past the bound. The texgraph
kernels split their own loops over texgraph.kernels.parallel's shared, core-sized pool.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from texgraph.core.errors import Problem

from .errors import ApiError

log = logging.getLogger("texgraph.server")


class WorkPool:
    def __init__(self, workers: int, max_queue: int, timeout_s: float):
        self.workers, self.max_queue, self.timeout_s = workers, max_queue, timeout_s
        self._pool: ThreadPoolExecutor | None = None
        self._slots = threading.BoundedSemaphore(workers + max_queue)
        self._lock = threading.Lock()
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
        with self._lock:
            self.pending += 1
        submitted = time.perf_counter()
        started: list[float] = []

        def job():
            started.append(time.perf_counter())
            return fn()

        try:
            fut = self._executor().submit(job)
        except BaseException:
            self._release(None)  # type: ignore[arg-type]
            raise
        fut.add_done_callback(self._release)
        try:
            result = fut.result(timeout=timeout)
        except FutureTimeout:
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

    def _executor(self) -> ThreadPoolExecutor:
        with self._lock:  # created on first use, again after a shutdown (app restarts)
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=self.workers,
                                                thread_name_prefix="texgraph-job")
            return self._pool

    def shutdown(self) -> None:
        """Cancel queued jobs; running ones finish in the background (their threads exit)."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


class Warmup:
    """Compiles (or loads from numba's cache) the kernels in a daemon thread at start-up by
    baking and rendering a tiny example, so the first user request does not pay for it."""

    def __init__(self):
        self.done = threading.Event()
        self.seconds: float | None = None
        self.error: str | None = None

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
        try:
            for job in graph_jobs(graphs):
                try:
                    run_job(job, engine)
                except Exception as e:  # noqa: BLE001  (a failed warm-up only costs speed)
                    self.error = f"{type(e).__name__}: {e}"
                    log.warning("warm-up %s failed: %s", job.label, self.error)
            self.seconds = time.perf_counter() - t0
            log.info("warm-up of %d graphs finished in %.1f s", len(graphs), self.seconds)
        finally:
            self.done.set()
