"""Tiles of a large bake, and the work one tile is (run on Dask workers).

A W x H bake with tile size T is cut into row-major tiles of T x T pixels (the last column
and row narrower); tile k covers the region (x0, y0, w, h) of ``texgraph.bake(region=...)``,
so every tile is exactly its slice of the whole bake. ``BakeJob`` is what a worker needs,
as plain picklable data: the graph as texgraph/1 data with its folder (image sources resolve
there), the size, channels, time and supersampling. Workers validate a job's graph once
(kept by digest).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import resource
import time
from dataclasses import dataclass

import numpy as np

from texgraph.core.channels import CHANNELS


@dataclass(frozen=True)
class Tile:
    index: int
    row: int
    col: int
    x0: int
    y0: int
    w: int
    h: int

    @property
    def region(self) -> tuple[int, int, int, int]:
        return self.x0, self.y0, self.w, self.h


def plan(width: int, height: int, tile: int) -> list[Tile]:
    """The row-major tiles of a W x H image with T x T tiles."""
    if tile < 1:
        raise ValueError(f"tile size must be at least 1 pixel, got {tile}")
    out = []
    for r, y0 in enumerate(range(0, height, tile)):
        for c, x0 in enumerate(range(0, width, tile)):
            out.append(Tile(len(out), r, c, x0, y0, min(tile, width - x0),
                            min(tile, height - y0)))
    return out


@dataclass(frozen=True)
class BakeJob:
    """A bake as workers receive it (see the module doc). ``channels``: resolved names."""

    graph: dict
    base_dir: str | None
    width: int
    height: int
    channels: tuple[str, ...]
    time: float = 0.0
    supersample: int = 1

    @functools.cached_property
    def digest(self) -> str:
        text = json.dumps([self.graph, self.width, self.height, list(self.channels), self.time,
                           self.supersample], sort_keys=True)
        return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()

    def shape(self, channel: str) -> tuple[int, ...]:
        """The full image's array shape of ``channel``."""
        if CHANNELS[channel].socket == "float":
            return (self.height, self.width)
        return (self.height, self.width, 3)

    def describe(self) -> dict:
        return {"width": self.width, "height": self.height, "channels": list(self.channels),
                "time": self.time, "supersample": self.supersample, "digest": self.digest}


def make_job(graph, width: int, height: int, channels=None, time: float = 0.0,
             supersample: int = 1) -> BakeJob:
    """A BakeJob from a Graph (or anything texgraph.load takes); checks that the graph can be
    baked by regions (``texgraph.api.check_pointwise``) and resolves the channels."""
    from texgraph import api

    g = api.load(graph)
    wanted = tuple(channels) if channels is not None else tuple(g.outputs)
    for ch in wanted:
        if ch not in CHANNELS:
            raise ValueError(f"unknown channel {ch!r}; channels are {', '.join(CHANNELS)}")
    api.check_pointwise(g, wanted)
    if not wanted:
        raise ValueError("the graph sets no channel: nothing to bake")
    return BakeJob(g.to_dict(), str(g.base_dir) if g.base_dir else None, int(width),
                   int(height), wanted, float(time), int(supersample))


@functools.lru_cache(maxsize=8)
def _graph(text: str, base_dir: str | None):
    from texgraph import api

    return api.load(json.loads(text), base_dir=base_dir)


STRIP_SAMPLES = 1 << 18  # samples evaluated at once: the working set of one engine call


@functools.lru_cache(maxsize=1)
def _engine():
    from texgraph.core.engine import Engine

    return Engine(cache_bytes=0)  # tiles never repeat a key: a cache would only hold memory


def bake_region(job: BakeJob, region) -> dict[str, np.ndarray]:
    """``texgraph.bake`` of one region of the job's image (float32 arrays by channel),
    evaluated in row strips of at most STRIP_SAMPLES samples (x supersample^2) written into
    the result: the engine's working set (~500 bytes per sample for a rich graph) stays that
    of one strip, and every strip is exactly its slice (region bakes are)."""
    from texgraph import api

    graph = _graph(json.dumps(job.graph, sort_keys=True), job.base_dir)
    x0, y0, w, h = region
    rows = max(1, STRIP_SAMPLES // (w * job.supersample ** 2))
    out: dict[str, np.ndarray] = {}
    for y in range(y0, y0 + h, rows):
        part = api.bake(graph, job.width, job.height, job.time, list(job.channels),
                        supersample=job.supersample, region=(x0, y, w, min(rows, y0 + h - y)),
                        engine=_engine())
        for ch, arr in part.items():
            if ch not in out:
                out[ch] = np.empty((h, w) + arr.shape[2:], np.float32)
            out[ch][y - y0:y - y0 + arr.shape[0]] = arr
    return out


def checksum(arr: np.ndarray) -> str:
    """blake2b-128 of a tile's float32 C-order bytes (what resume verifies)."""
    return hashlib.blake2b(np.ascontiguousarray(arr, np.float32).tobytes(),
                           digest_size=16).hexdigest()


def peak_rss() -> int:
    """This process's peak resident set size, bytes (Linux ru_maxrss is KiB)."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def run_tile(job: BakeJob, tile: Tile, store: str) -> dict:
    """Bake ``tile`` and write each channel's chunk into the Zarr arrays under ``store``
    (one array per channel, one chunk per tile; chunk writes are atomic). Returns what the
    client records: checksums, per-channel (min, max) of finite values, seconds, peak RSS
    and the worker's pid."""
    import zarr

    t0 = time.perf_counter()
    arrays = bake_region(job, tile.region)
    out = {"tile": tile.index, "checksums": {}, "range": {}}
    for ch, arr in arrays.items():
        z = zarr.open_array(os.path.join(store, f"{ch}.zarr"), mode="r+")
        z[tile.y0:tile.y0 + tile.h, tile.x0:tile.x0 + tile.w] = arr
        out["checksums"][ch] = checksum(arr)
        out["range"][ch] = [float(arr.min()), float(arr.max())]
    out.update(seconds=time.perf_counter() - t0, rss=peak_rss(), pid=os.getpid())
    return out
