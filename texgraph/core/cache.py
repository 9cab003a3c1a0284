"""A thread-safe LRU of node results, bounded in bytes.

Values are dicts of numpy arrays, stored read-only so no consumer can change a cached result.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np


def nbytes(value: dict[str, np.ndarray]) -> int:
    return sum(int(a.nbytes) for a in value.values())


class ResultCache:
    def __init__(self, max_bytes: int = 512 << 20):
        self.max_bytes = int(max_bytes)
        self._items: OrderedDict[tuple, tuple[dict, int]] = OrderedDict()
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

    def put(self, key: tuple, value: dict[str, np.ndarray]) -> None:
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
            while self._bytes > self.max_bytes and self._items:
                _, (_, s) = self._items.popitem(last=False)
                self._bytes -= s

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._bytes = 0

    @property
    def bytes(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._items)
