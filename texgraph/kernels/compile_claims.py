"""Claims on kernel compilations, so that processes sharing numba's cache compile each kernel
once: the first to need a kernel compiles it, the others load it from the cache.

Why: numba writes its cache atomically, so processes sharing the folder are safe, but each
one that needs a kernel not yet on disk compiles it, and two processes starting on similar
work need the same kernels at the same time. Measured in the two-process warm-up on 2 cores
(before these claims): 50 of the 53 kernels compiled in the first 30 s were compiled by both
processes, the fractal kernels (10-12 s each) among them, so the second core bought nothing.

``install(dispatchers)`` wraps the ``compile`` method of each numba dispatcher (name ->
dispatcher). Before compiling a signature it does not hold in memory, a process takes an
exclusive ``flock`` on ``<cache folder>/claims/<name>.lock`` and keeps it while numba loads
the signature from the cache or compiles and saves it. When another process holds it, the
process either waits for it (then loads what the other saved), or, in ``deferring()``, gives
up at once: the compile raises ``Busy`` (numba reports it as a typing error of the kernel
being compiled) and ``busy()`` names the kernel, so the caller can do other work first and
come back. The claim is taken inside numba's compiler lock, so threads of one process never
wait on each other through it; a kernel already claimed by this process (a nested compile)
is not claimed again.

No deadlock: a process holding a kernel's claim only claims that kernel's callees (typing a
call compiles the callee), and the call graph has no cycles. A claim dies with its process
(the lock is its open file), so a crashed compiler blocks nobody; a stopped or hung one
blocks a waiter for at most ``WAIT_S``, after which the waiter compiles unclaimed. A claim
that cannot be taken at all (no ``fcntl``, a vanished or read-only folder, a file system
without locks) never fails a compilation: it goes ahead unclaimed.

A claim is per kernel, not per signature, and is held while loading too: it also keeps two
processes from rewriting one kernel's cache index at once, at the price of an occasional
put-off job where the other process was only loading the kernel or compiling another
signature of it. The state here (claims held, kernels found busy, the deferring flag) is
the process's, not a thread's: the wrapper takes numba's compiler lock first, so one
thread at a time uses it.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: no claims
    fcntl = None  # type: ignore[assignment]


WAIT_S = 120.0  # longest wait for another process's claim (a cold fractal kernel: ~15 s)
_POLL_S = 0.02


class Busy(RuntimeError):
    """Another process is compiling this kernel (raised only while deferring)."""


_held: set[str] = set()
_busy: list[str] = []
_defer = [False]


def folder() -> Path:
    """Where the lock files live: ``claims`` in numba's cache folder."""
    from numba.core import config

    return Path(config.CACHE_DIR) / "claims"


@contextlib.contextmanager
def _claim(name: str) -> Iterator[None]:
    fd = -1 if name in _held else _lock_file(name)
    if fd < 0:
        yield
        return
    try:
        if _lock(fd, name):
            _held.add(name)
            try:
                yield
            finally:
                _held.discard(name)
        else:
            yield
    finally:
        os.close(fd)  # releases the lock


def _lock_file(name: str) -> int:
    try:
        return os.open(folder() / f"{name}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
    except OSError:  # a read-only or vanished folder: compile unclaimed, never fail
        return -1


def _lock(fd: int, name: str) -> bool:
    """Take the claim (True), or go on unclaimed (False): no locks on this file system, or
    another process held it for ``WAIT_S``. Raises Busy at once, while deferring, if another
    process holds it."""
    deadline = time.monotonic() + WAIT_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if _defer[0]:
                _busy.append(name)
                raise Busy(f"{name} is being compiled by another process") from None
            if time.monotonic() >= deadline:
                return False
            time.sleep(_POLL_S)
        except OSError:  # ENOLCK and the like
            return False


def _claimed(name: str, dispatcher):
    from numba.core import sigutils
    from numba.core.compiler_lock import global_compiler_lock

    compile_unclaimed = dispatcher.compile

    def compile(sig):
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in dispatcher.overloads:
            return compile_unclaimed(sig)
        with global_compiler_lock, _claim(name):
            return compile_unclaimed(sig)

    return compile


def install(dispatchers: dict) -> bool:
    """Claim every compilation of these dispatchers (name -> dispatcher) in this process;
    False (nothing installed) without ``fcntl`` or a writable claims folder."""
    if fcntl is None:
        return False
    try:
        folder().mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    for name, d in dispatchers.items():
        if not getattr(d, "_texgraph_claimed", False):
            d.compile = _claimed(name, d)
            d._texgraph_claimed = True
    return True


@contextlib.contextmanager
def deferring(defer: bool = True) -> Iterator[None]:
    """While inside, a claim held elsewhere raises ``Busy`` instead of waiting."""
    before, _defer[0] = _defer[0], defer
    try:
        yield
    finally:
        _defer[0] = before


def busy() -> list[str]:
    """The kernels found claimed elsewhere since the last call (and forget them)."""
    out = list(_busy)
    _busy.clear()
    return out
