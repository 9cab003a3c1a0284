"""Memory the geometry passes reuse: a camera edit is a new pass every frame, and fresh
pages from the system cost more here than the cast itself."""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager

import numpy as np

_SPARE: list[tuple] = []  # per-ray scratch (t, prim, inside) of finished pixel passes
_SPARE_LOCK = threading.Lock()


@contextmanager
def scratch(m: int):
    """(t, prim, inside) arrays of m rays, reused across passes: a camera edit is a new pass
    every frame, and fresh pages cost more here than the cast itself."""
    with _SPARE_LOCK:
        k = next((k for k, s in enumerate(_SPARE) if s[0].shape[0] >= m), None)
        held = None if k is None else _SPARE.pop(k)
    if held is None:
        held = (np.empty(m), np.empty(m, np.int32), np.empty(m, np.int8))
    try:
        yield tuple(a[:m] for a in held)
    finally:
        with _SPARE_LOCK:
            _SPARE.append(held)
            if len(_SPARE) > 2:  # keep the two largest
                _SPARE.sort(key=lambda s: s[0].shape[0])
                del _SPARE[0]


class Blocks:
    """Byte blocks for the analytic passes' arrays (``shapesurface.outputs``), each handed
    out again once nothing references it any more: every array of a pass is a view of its
    block, so the block's reference count says whether a pass (or anything else: a context,
    a node result that kept a view of uv) still uses it. Why: a 512^2 plane's pass is ~40 MB,
    above glibc's largest mmap threshold (32 MB), so every new pass of a camera orbit got
    fresh pages from the system and faulted them in: 6 ms of a 17 ms geometry pass. The
    ``keep`` newest blocks are held (the pass cache makes it its versions + 2: an orbit keeps
    that many passes of its geometry alive, one more is being built, and the block the cache
    just freed must still be on offer; with fewer, no block was ever free when asked for);
    a block is made with 1/8 spare bytes, as an orbit's point count varies per frame."""

    def __init__(self, keep: int = 6):
        self.keep = keep
        self._held: list[np.ndarray] = []
        self._lock = threading.Lock()

    def take(self, nbytes: int) -> np.ndarray:
        with self._lock:
            for k in range(len(self._held)):
                size = self._held[k].nbytes
                # free: 2 references, the list's and getrefcount's argument
                if nbytes <= size <= 2 * nbytes + (1 << 20) and \
                        sys.getrefcount(self._held[k]) == 2:
                    block = self._held.pop(k)
                    self._held.append(block)  # the newest last
                    return block[:nbytes]
            block = np.empty(nbytes + nbytes // 8, np.uint8)
            self._held.append(block)
            if len(self._held) > self.keep:
                del self._held[0]  # in use or not: no longer offered (freed with its pass)
            return block[:nbytes]

