"""Tiled bakes: lazily as dask arrays (``bake_tiled``), or into a folder of files on a Dask
cluster (``bake_to_folder``), resumable.

``bake_to_folder`` keeps O(tile) memory in every process: workers bake a tile and write its
chunk into the channel's Zarr array themselves (the folder must be visible to every worker:
local disk for a LocalCluster, a shared file system for a remote cluster) and hand back only
checksums and ranges; the client records each finished tile in ``.tiles/<k>.json``
(atomically), then assembles PNG / EXR files strip by strip (texgraph/scale/output.py) and
writes ``manifest.json`` last. ``resume=True`` re-reads each recorded tile's chunks, keeps
those whose checksums match, and bakes the rest; ``.texgraph-job.json`` makes sure it is the
same bake (graph, size, tile, channels, time, supersampling).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from texgraph.core.fileio import write_text_atomic
from texgraph.scale import output
from texgraph.scale.cluster import ScaleError, connect, dashboard_link, require, warm
from texgraph.scale.tiles import BakeJob, Tile, bake_region, checksum, make_job, plan, run_tile

JOB_FILE = ".texgraph-job.json"
TILE_DIR = ".tiles"


def bake_tiled(graph, width: int, height: int, *, tile: int = 2048, channels=None,
               time: float = 0.0, supersample: int = 1) -> dict:
    """``{channel: dask.array.Array}`` of the W x H bake, one chunk per T x T tile (float32,
    (H, W) or (H, W, 3)), lazy: ``.compute()`` (or ``dask.compute(*arrays.values())``, which
    bakes each tile once for all channels) runs on the current Dask scheduler or client.
    Equal, bit for bit, to ``texgraph.bake``."""
    require()
    import dask
    import dask.array as da

    job = make_job(graph, width, height, channels, time, supersample)
    tiles = plan(job.width, job.height, int(tile))
    baked = {t.index: dask.delayed(bake_region, pure=True)(job, t.region) for t in tiles}
    out = {}
    for ch in job.channels:
        extra = job.shape(ch)[2:]
        rows: list[list] = []
        for t in tiles:
            if t.col == 0:
                rows.append([])
            block = da.from_delayed(baked[t.index][ch], (t.h, t.w) + extra, "float32")
            rows[-1].append([block] if extra else block)  # da.block nests one list per axis
        out[ch] = da.block(rows)
    return out


@dataclass
class Progress:
    """What a progress display gets after each tile (``on_tile``) and once (``note``)."""

    total: int
    done: int = 0
    skipped: int = 0
    started: float = field(default_factory=time.perf_counter)

    def rate(self) -> float:
        """Tiles per second baked in this run (resumed tiles not counted)."""
        dt = time.perf_counter() - self.started
        return (self.done - self.skipped) / dt if dt > 0 else 0.0

    def eta(self) -> float | None:
        r = self.rate()
        return (self.total - self.done) / r if r > 0 else None


def _job_record(job: BakeJob, tile: int, formats) -> dict:
    return {"job": job.describe(), "tile": tile, "formats": list(formats)}


def _check_folder(folder: Path, record: dict, resume: bool) -> None:
    path = folder / JOB_FILE
    if not path.exists():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = None
    if not resume:
        raise ScaleError(f"{folder} already holds a tiled bake ({JOB_FILE}): pass --resume "
                         "(resume=True) to continue it, or choose an empty folder")
    if old is None or old.get("job") != record["job"] or old.get("tile") != record["tile"]:
        raise ScaleError(f"cannot resume in {folder}: it holds a different bake (graph, size, "
                         "tile, channels, time or supersampling differ); choose another folder")


def _verified(folder: Path, job: BakeJob, tiles: list[Tile]) -> dict[int, dict]:
    """The recorded tiles whose chunks still hold what was recorded (module doc)."""
    good = {}
    for t in tiles:
        mark = folder / TILE_DIR / f"{t.index}.json"
        if not mark.exists():
            continue
        try:
            meta = json.loads(mark.read_text())
            ok = all(checksum(output.read_tile(folder, ch, t)) == meta["checksums"][ch]
                     for ch in job.channels)
        except (OSError, ValueError, KeyError):
            ok = False
        if ok:
            good[t.index] = meta
        else:
            mark.unlink(missing_ok=True)
    return good


def bake_to_folder(graph, width: int, height: int, folder, *, tile: int = 2048,
                   channels=None, time: float = 0.0, supersample: int = 1,
                   formats=("zarr", "png"), scheduler: str | None = None,
                   workers: int | None = None, resume: bool = False,
                   on_tile: Callable[[Progress], None] | None = None,
                   note: Callable[[str], None] | None = None) -> dict:
    """Bake into ``folder`` (module doc); returns the manifest (also ``manifest.json``).
    ``scheduler``: texgraph.scale.cluster.connect's. ``formats``: texgraph/scale/output.py's
    (zarr is always written). Raises ScaleError / ValueError / GraphError naming the cause
    before any work when the job cannot run."""
    require()
    formats = output.check_formats(formats)
    job = make_job(graph, width, height, channels, time, supersample)
    tile = int(tile)
    tiles = plan(job.width, job.height, tile)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    record = _job_record(job, tile, formats)
    _check_folder(folder, record, resume)
    fresh = not (folder / JOB_FILE).exists()
    output.create_arrays(folder, job, tile, overwrite=fresh)
    (folder / TILE_DIR).mkdir(exist_ok=True)
    write_text_atomic(folder / JOB_FILE, json.dumps(record, indent=1) + "\n")
    done = {} if fresh else _verified(folder, job, tiles)
    prog = Progress(len(tiles), done=len(done), skipped=len(done))
    t0 = _now()
    rss: dict[str, int] = {}
    todo = [t for t in tiles if t.index not in done]
    with connect(scheduler, workers=workers) as client:
        link = dashboard_link(client)
        if note and link and scheduler not in (None, "threads"):
            note(f"Dask dashboard: {link}")
        if todo:
            n_workers = warm(client, job)
            if note:
                note(f"{len(todo)} of {len(tiles)} tiles to bake on {n_workers} worker(s)")
            rss.update(_bake_tiles(client, job, todo, folder, done, prog, on_tile))
    baked = _now()
    manifest = _assemble(folder, job, tile, tiles, formats, done)
    manifest.update(scheduler=scheduler or "threads", seconds={
        "bake": baked - t0, "assemble": _now() - baked, "total": _now() - t0},
        tiles={"total": len(tiles), "baked": len(todo), "resumed": len(tiles) - len(todo)},
        peak_rss={"client": _client_rss(), "workers": rss})
    write_text_atomic(folder / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    return manifest


def _now() -> float:
    return time.perf_counter()


def _client_rss() -> int:
    from texgraph.scale.tiles import peak_rss

    return peak_rss()


def _bake_tiles(client, job, todo, folder: Path, done: dict, prog: Progress, on_tile) -> dict:
    from distributed import as_completed

    job_ref = client.scatter(job, broadcast=True)
    futures = [client.submit(run_tile, job_ref, t, str(folder), key=f"tile-{job.digest}-"
                             f"{t.index}", retries=3, pure=False) for t in todo]
    rss: dict[str, int] = {}
    try:
        for fut in as_completed(futures):
            meta = fut.result()
            write_text_atomic(folder / TILE_DIR / f"{meta['tile']}.json", json.dumps(meta))
            done[meta["tile"]] = meta
            rss[str(meta["pid"])] = max(rss.get(str(meta["pid"]), 0), meta["rss"])
            prog.done += 1
            if on_tile:
                on_tile(prog)
    except BaseException:
        client.cancel(futures)
        raise
    return rss


def _assemble(folder: Path, job: BakeJob, tile: int, tiles, formats, done: dict) -> dict:
    channels = {}
    for ch in job.channels:
        lo = min(done[t.index]["range"][ch][0] for t in tiles)
        hi = max(done[t.index]["range"][ch][1] for t in tiles)
        entry: dict = {"zarr": f"{ch}.zarr", "range": [lo, hi], "shape": list(job.shape(ch))}
        for fmt in formats[1:]:
            if fmt == "exr":
                entry["exr"] = output.write_exr(folder, ch, job.shape(ch), tile)
            else:
                entry[fmt] = output.write_png(folder, ch, job.shape(ch), tile, fmt, (lo, hi))
        channels[ch] = entry
    return {"texgraph": "tiled-bake/1", "graph": job.graph.get("name", ""), **job.describe(),
            "tile": tile, "formats": list(formats), "channels": channels}
