"""Running warm-up jobs: in this process, or over spawned processes whose compilations are
claimed (``kernels.compile_claims``), with the statistics of what each process compiled and
loaded. texgraph.warmup says which jobs (and in what order); this module runs them."""

from __future__ import annotations

import functools
import os
import threading
from dataclasses import dataclass
from typing import Any

SIZE = 8  # the jobs' bakes and renders: SIZE x SIZE


@dataclass(frozen=True)
class Job:
    """One small bake or render. ``label`` says what it covers (shown on failure)."""

    label: str
    graph: dict
    render: bool = False
    scene: dict | None = None
    time: float = 0.0
    output: str = "srgb8"
    supersample: int = 1


def run_job(job: Job, engine) -> None:
    from texgraph import api

    graph = api.load(job.graph)
    if job.render:
        api.render(graph, job.scene, SIZE, SIZE, job.time, job.output,
                   supersample=job.supersample, engine=engine)
    else:
        api.bake(graph, SIZE, SIZE, job.time, engine=engine)


@functools.lru_cache(maxsize=1)
def cached_kernels() -> dict[str, Any]:
    """``module.function`` -> dispatcher for every ``cache=True`` numba kernel of texgraph
    (importing every kernel-holding module first; found once per process)."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import texgraph

    out = {}
    for info in pkgutil.walk_packages(texgraph.__path__, "texgraph."):
        if info.name.split(".")[-1] in ("cli", "__main__"):
            continue
        try:
            module = importlib.import_module(info.name)
        except ImportError:  # an optional extra not installed ([export]): no kernels there
            continue
        for name, obj in vars(module).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == module.__name__ \
                    and type(obj._cache).__name__ != "NullCache":
                out[f"{module.__name__.removeprefix('texgraph.')}.{name}"] = obj
    return out


def on_disk(dispatcher) -> bool:
    """Whether numba's cache folder holds an entry (an index) for this kernel."""
    return os.path.exists(dispatcher._cache._cache_file._index_path)


def _kernel_stats() -> tuple[set[str], set[str], set[str]]:
    """(compiled, loaded, reached) kernel names in this process so far. A kernel is reached
    when it holds a signature here or has a cache index on disk: a helper called only from
    other kernels is compiled into them, and a warm run never loads it by itself."""
    compiled, loaded, reached = set(), set(), set()
    for name, d in cached_kernels().items():
        if sum(d.stats.cache_misses.values()):
            compiled.add(name)
        if sum(d.stats.cache_hits.values()):
            loaded.add(name)
        if d.signatures or on_disk(d):
            reached.add(name)
    return compiled, loaded, reached


def run_share(jobs: list[Job], defer: bool = False) -> dict[str, Any]:
    """Run ``jobs`` here; kernel statistics, failures and (with ``defer``, see
    ``claim_kernels``) the jobs put off because another process was compiling a kernel
    they need, as plain data (picklable)."""
    from texgraph.core.engine import Engine
    from texgraph.kernels import compile_claims

    engine = Engine(cache_bytes=8 << 20)
    failures, deferred = [], []
    for job in jobs:
        compile_claims.busy()
        error = None
        try:
            with compile_claims.deferring(defer):
                run_job(job, engine)
        except Exception as e:  # noqa: BLE001  (reported: a warm-up failure only costs speed)
            error = f"{job.label}: {type(e).__name__}: {e}"
        if compile_claims.busy():  # numba reports Busy as a typing error: run it again later
            deferred.append(job)
        elif error:
            failures.append(error)
    compiled, loaded, reached = _kernel_stats()
    return _share(compiled, loaded, reached, failures, deferred)


def claim_kernels() -> None:
    """Pool initializer: every kernel compilation of this process claimed
    (``kernels.compile_claims``), so two processes never compile one kernel at once."""
    from texgraph.kernels import compile_claims

    try:
        compile_claims.install(cached_kernels())
    except Exception:  # noqa: BLE001  (the claims only save time: compile unclaimed)
        pass


def run_pool(work: list[Job], processes: int,
             stop: threading.Event | None = None) -> list[dict[str, Any]]:
    """The jobs over ``processes`` spawned processes, one job at a time in the order given
    (texgraph.warmup.schedule's). A job that needs a kernel another process is compiling is
    put off (deferred) rather than waiting or compiling it too, and run again, waiting for
    the claims, once every other job has started. A process that dies (a crash in a
    compiler) fails the jobs it and the queue still held, with that reason, instead of the
    warm-up. ``stop`` set: the processes are terminated and the jobs not done are dropped
    (a service shutting down must not wait for a compilation)."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    queue, later, running, shares = list(work), [], {}, []
    ctx = multiprocessing.get_context("spawn")  # no fork of a threaded numba process
    with ProcessPoolExecutor(processes, mp_context=ctx, initializer=claim_kernels) as pool:
        try:
            while queue or later or running:
                while len(running) < processes and (queue or later):
                    job, defer = (queue.pop(0), True) if queue else (later.pop(0), False)
                    running[pool.submit(run_share, [job], defer)] = job
                done, _ = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                if stop is not None and stop.is_set():
                    for proc in list(getattr(pool, "_processes", {}).values()):
                        proc.terminate()  # no public way to end a worker mid-job
                    pool.shutdown(wait=False, cancel_futures=True)
                    shares.append(_share(stopped=[*running.values(), *queue, *later]))
                    break
                for f in done:
                    running.pop(f)
                    shares.append(f.result())
                    later += shares[-1]["deferred"]
        except BrokenProcessPool as e:
            lost = [*running.values(), *queue, *later]
            shares.append(_share(failures=[f"{j.label}: {type(e).__name__}: {e}"
                                           for j in lost]))
    return shares


def _share(compiled=frozenset(), loaded=frozenset(), reached=frozenset(),
           failures: list[str] | None = None, deferred: list[Job] | None = None,
           stopped: list[Job] | None = None) -> dict[str, Any]:
    """What a share of the jobs did, as plain data (picklable): kernel names compiled,
    loaded and reached, failures, the jobs put off and those a stop left unrun."""
    return {"compiled": set(compiled), "loaded": set(loaded), "reached": set(reached),
            "failures": failures or [], "deferred": deferred or [], "stopped": stopped or []}


