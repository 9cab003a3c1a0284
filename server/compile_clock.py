"""Seconds each thread has spent in numba's compiler, so a time budget can leave them out.

Why: a request's time budget (``timeout_s``) bounds the work a graph asks for, but the first
use of a kernel after an install without ``texgraph warmup`` compiles it first, which takes
seconds to half a minute and is nobody's graph's fault. Measured before this clock: the web
page's first preview on a cold cache (bench/first_preview.py ``--cold``) was answered 504
"time budget exceeded ... use a smaller size", the compilation still going on behind it.

``seconds(thread)`` is the total wall time of that thread's outermost ``numba:compiler_lock``
events so far, the one in progress included. numba emits that event around every hold of
its process-wide compiler lock, the wait for the lock included: compiling, loading a kernel
from the cache, typing a call, and waiting for another thread's compilation or (the lock is
held meanwhile, texgraph/kernels/compile_claims.py) for another process's claim. Per thread,
so a job is granted only the time its own thread spent there, not the time other requests
or the background warm-up spent compiling. ``install()`` registers the listener (once).
"""

from __future__ import annotations

import threading
import time

_threads: dict[int, list[float]] = {}  # thread ident -> [depth, since, total]
_lock = threading.Lock()
_installed: list[bool] = []


def _state() -> list[float]:
    ident = threading.get_ident()
    st = _threads.get(ident)
    if st is None:
        with _lock:
            st = _threads.setdefault(ident, [0, 0.0, 0.0])
    return st


def install() -> None:
    """Start counting (idempotent)."""
    from numba.core import event

    with _lock:
        if _installed:
            return

        class _Listener(event.Listener):
            # events fire in the thread that takes the lock: each thread edits its own entry
            def on_start(self, ev) -> None:
                st = _state()
                if st[0] == 0:
                    st[1] = time.perf_counter()
                st[0] += 1

            def on_end(self, ev) -> None:
                st = _state()
                if st[0] > 0:  # an end without its start (installed in between): ignored
                    st[0] -= 1
                    if st[0] == 0:
                        st[2] += time.perf_counter() - st[1]

        event.register("numba:compiler_lock", _Listener())
        _installed.append(True)


def seconds(thread: int | None = None) -> float:
    """Seconds ``thread`` (an ident; default: this thread) has spent in numba's compiler
    since ``install``, the stretch in progress included."""
    st = _threads.get(threading.get_ident() if thread is None else thread)
    if st is None:
        return 0.0
    depth, since, total = st
    return total + (time.perf_counter() - since if depth > 0 else 0.0)
