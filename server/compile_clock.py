"""Seconds this process has spent compiling numba kernels, so a time budget can leave them out.

Why: a request's time budget (``timeout_s``) bounds the work a graph asks for, but the first
use of a kernel after an install without ``texgraph warmup`` compiles it first, which takes
seconds to half a minute and is nobody's graph's fault. Measured before this clock: the web
page's first preview on a cold cache (bench/first_preview.py ``--cold``) was answered 504
"time budget exceeded ... use a smaller size", the compilation still going on behind it.

``seconds()`` is the total wall time of the outermost ``numba:compile`` events (numba's
event API brackets each dispatcher's compilation of one signature; a kernel's callees
compile inside its bracket) so far, the compilation in progress included. numba compiles
under one process-wide lock, so the brackets never overlap: whichever thread compiles, a job
waiting for the lock is held up just as long. ``install()`` registers the listener (once).
"""

from __future__ import annotations

import threading
import time

_state = {"depth": 0, "since": 0.0, "total": 0.0}
_lock = threading.Lock()
_installed: list[bool] = []


def install() -> None:
    """Start counting (idempotent)."""
    from numba.core import event

    with _lock:
        if _installed:
            return

        class _Listener(event.Listener):
            def on_start(self, ev) -> None:
                with _lock:
                    if _state["depth"] == 0:
                        _state["since"] = time.perf_counter()
                    _state["depth"] += 1

            def on_end(self, ev) -> None:
                with _lock:
                    _state["depth"] -= 1
                    if _state["depth"] == 0:
                        _state["total"] += time.perf_counter() - _state["since"]

        event.register("numba:compile", _Listener())
        _installed.append(True)


def seconds() -> float:
    """Compile seconds so far (0 before ``install``), the one in progress included."""
    with _lock:
        running = time.perf_counter() - _state["since"] if _state["depth"] else 0.0
        return _state["total"] + running
