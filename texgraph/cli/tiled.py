"""``texgraph bake --tile N``: a tiled bake on Dask (texgraph.scale.bake_to_folder), with a
progress bar on stderr and the Dask dashboard link when a cluster serves one."""

from __future__ import annotations

import argparse
import sys
import time

DEFAULT_TILE = 2048


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("tiled bakes (docs/scale.md; any of these makes the bake tiled)")
    g.add_argument("--tile", type=int, metavar="N",
                   help=f"bake in N x N tiles on Dask (default {DEFAULT_TILE} when another "
                   "option of this group is given); sizes up to 1048576 a side")
    g.add_argument("--scheduler", metavar="S",
                   help="threads (default), processes, or tcp://HOST:PORT of a running "
                   "Dask scheduler")
    g.add_argument("--workers", type=int, metavar="N",
                   help="local workers: processes (processes) or threads (threads)")
    g.add_argument("--format", dest="formats", metavar="F,F",
                   help="zarr (always), png (as texgraph bake encodes each channel), png16, "
                   "exr; default zarr,png")
    g.add_argument("--resume", action="store_true",
                   help="continue a killed bake in --out: verified tiles are kept")
    g.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def wanted(args) -> bool:
    return any(getattr(args, k, None) for k in ("tile", "scheduler", "workers", "formats",
                                                 "resume"))


class Bar:
    """``unit`` done / total, rate and ETA on one stderr line (a line per tenth when stderr
    is not a terminal, e.g. a log file)."""

    def __init__(self, enabled: bool, unit: str = "tiles"):
        self.enabled, self.unit = enabled, unit
        self.tty = sys.stderr.isatty()
        self.last_tenth = -1
        self.last_draw = 0.0

    def __call__(self, prog) -> None:
        if not self.enabled:
            return
        frac = prog.done / prog.total
        tenth = int(frac * 10)
        now = time.monotonic()
        if self.tty and (now - self.last_draw < 0.1 and prog.done < prog.total):
            return
        if not self.tty and tenth == self.last_tenth and prog.done < prog.total:
            return
        self.last_tenth, self.last_draw = tenth, now
        eta = prog.eta()
        bar = "#" * int(frac * 30)
        text = (f"{self.unit} {prog.done}/{prog.total} [{bar:<30}] {prog.rate():.2f} "
                f"{self.unit}/s"
                f"  ETA {'?' if eta is None else f'{eta:.0f} s'}")
        end = "\n" if (not self.tty or prog.done == prog.total) else ""
        print(("\r" if self.tty else "") + text, end=end, file=sys.stderr, flush=True)


def cmd_bake_tiled(args, out, graph) -> int:
    from texgraph.scale import bake_to_folder

    width, height = args.size
    tile = args.tile or DEFAULT_TILE
    if tile < 16:
        raise ValueError(f"--tile must be at least 16 pixels, got {tile}")
    if args.workers is not None and args.workers < 1:
        raise ValueError("--workers must be at least 1")
    if args.npy:
        raise ValueError("--npy is not available for tiled bakes: the float32 data is in "
                         "the Zarr arrays (<channel>.zarr)")
    formats = args.formats.split(",") if args.formats else ("zarr", "png")
    channels = args.channels.split(",") if args.channels else None
    manifest = bake_to_folder(graph, width, height, args.out, tile=tile, channels=channels,
                              time=args.time, supersample=args.supersample, formats=formats,
                              scheduler=args.scheduler, workers=args.workers,
                              resume=args.resume, on_tile=Bar(not args.no_progress),
                              note=lambda text: print(text, file=sys.stderr))
    t = manifest["tiles"]
    out.say(f"{t['total']} tiles ({t['baked']} baked, {t['resumed']} resumed) of {tile} px "
            f"into {args.out}: {', '.join(manifest['formats'])}")
    out.say(f"bake {manifest['seconds']['bake']:.1f} s, files "
            f"{manifest['seconds']['assemble']:.1f} s")
    out.summary.update(out_dir=str(args.out), manifest=str(manifest["channels"] and
                                                          f"{args.out}/manifest.json"),
                       width=width, height=height, tile=tile, tiles=t,
                       channels=manifest["channels"], seconds=manifest["seconds"],
                       peak_rss=manifest["peak_rss"])
    return 0
