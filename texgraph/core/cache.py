"""A thread-safe LRU of node results, bounded in bytes.

Values are dicts of numpy arrays, stored read-only so no consumer can change a cached result.

Lineages: an entry may name its lineage (the engine uses graph name, node id, node type and
sample context), and a lineage keeps at most ``versions`` entries, the oldest evicted first.
Why: a slider drag makes a new version of the edited node and everything downstream at every
step; without the bound the cache keeps all of them until its byte budget is full (512 MB,
about 13 steps of a bumped 512^2 preview), so each step's arrays are fresh memory that the
OS must fault in (measured: 2-6 k page faults, tens of ms per step on this machine kind).
With it the arrays of a superseded version are freed at once and the allocator reuses them,
while the last few versions (undo, A/B of two values) stay cached.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np


def nbytes(value: dict[str, np.ndarray]) -> int:
    return sum(int(a.nbytes) for a in value.values())


class ResultCache:
    def __init__(self, max_bytes: int = 512 << 20, versions: int = 4):
        self.max_bytes = int(max_bytes)
        self.versions = max(1, int(versions))
        self._items: OrderedDict[tuple, tuple[dict, int]] = OrderedDict()
        self._lineages: dict[tuple, OrderedDict[tuple, None]] = {}
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: tuple) -> dict[str, np.ndarray] | None:
        with self._lock:
            item = self._items.get(key)
            if item is None:
                self.misses += 1
                return None
            self._items.move_to_end(key)
            self.hits += 1
            return item[0]

    def put(self, key: tuple, value: dict[str, np.ndarray], lineage: tuple | None = None
            ) -> None:
        size = nbytes(value)
        for a in value.values():
            a.setflags(write=False)
        if size > self.max_bytes:
            return
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= old[1]
            self._items[key] = (value, size)
            self._bytes += size
            if lineage is not None:
                line = self._lineages.setdefault(lineage, OrderedDict())
                line[key] = None
                line.move_to_end(key)
                while len(line) > self.versions:
                    self._drop(line.popitem(last=False)[0])
            while self._bytes > self.max_bytes and self._items:
                _, (_, s) = self._items.popitem(last=False)
                self._bytes -= s
            if len(self._lineages) > 4 * len(self._items) + 64:  # forget emptied lineages
                self._lineages = {k: v for k, v in self._lineages.items()
                                  if any(e in self._items for e in v)}

    def _drop(self, key: tuple) -> None:
        old = self._items.pop(key, None)
        if old is not None:
            self._bytes -= old[1]

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._lineages.clear()
            self._bytes = 0

    @property
    def bytes(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._items)
