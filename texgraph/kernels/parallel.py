"""Split a ``kernel(lo, hi, *args)`` call over a thread pool sized to the cores.

The pool is shared by the whole process and bounded (``TEXGRAPH_THREADS``, default: the
number of cores), so concurrent requests queue chunks instead of oversubscribing the CPU.
Kernels must be numba ``nogil=True`` functions that touch only indices in ``[lo, hi)``.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

_MIN_CHUNK = 8192
_pool: ThreadPoolExecutor | None = None
_lock = threading.Lock()
_local = threading.local()


def threads() -> int:
    env = os.environ.get("TEXGRAPH_THREADS")
    if env and env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))


def _get_pool() -> ThreadPoolExecutor:
    global _pool
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=threads(), thread_name_prefix="texgraph-k")
        return _pool


def run(kernel, n: int, *args, min_chunk: int = _MIN_CHUNK) -> None:
    """Run ``kernel(lo, hi, *args)`` over ``range(n)`` in chunks, in parallel when worth it:
    when there are more than ``min_chunk`` items (the default suits per-sample kernels; a
    kernel whose item is a whole image row passes a smaller one)."""
    workers = threads()
    if n <= min_chunk or workers == 1 or getattr(_local, "inside", False):
        kernel(0, n, *args)
        return
    chunks = min(workers * 4, max(1, n // min_chunk))
    step = -(-n // chunks)
    bounds = [(lo, min(n, lo + step)) for lo in range(0, n, step)]
    pool = _get_pool()

    def task(lo: int, hi: int) -> None:
        _local.inside = True
        try:
            kernel(lo, hi, *args)
        finally:
            _local.inside = False

    futures = [pool.submit(task, lo, hi) for lo, hi in bounds[1:]]
    lo, hi = bounds[0]
    kernel(lo, hi, *args)  # the calling thread takes the first chunk itself
    for f in futures:
        f.result()
