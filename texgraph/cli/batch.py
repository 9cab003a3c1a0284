"""``texgraph batch``: bake variants of one graph on Dask (texgraph.scale.run_batch): one
texture set per variant, contact sheets and an index; a progress bar on stderr."""

from __future__ import annotations

import argparse
import sys

from texgraph.cli.common import graph_args, load_graph, whole_size
from texgraph.cli.tiled import Bar

VARY_HELP = ("NODE.PARAM=VALUES, repeatable: a..b (integers, both ends), a..b:step "
             "(numbers), a,b,c (numbers, enum names, true/false, colours r/g/b) or a JSON "
             "list [...]; e.g. veins.seed=0..99, veins.scale=2,4,8")


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--workers must be a whole number >= 1, got {text!r}")
    return n


def add_parser(sub, common: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Register ``texgraph batch`` on the ``sub`` subparsers (``common``: --json)."""
    p = sub.add_parser("batch", parents=[common], help="bake variants of a graph "
                       "(--vary NODE.PARAM=VALUES) on Dask: texture sets, contact sheets and "
                       "an index (docs/scale.md)")
    graph_args(p)
    p.add_argument("--vary", action="append", required=True, metavar="NODE.PARAM=VALUES",
                   help=VARY_HELP)
    p.add_argument("--combine", choices=("product", "zip"), default="product",
                   help="product (default): every combination, the last --vary changing "
                   "fastest; zip: the k-th values of every --vary together (equal lengths)")
    p.add_argument("--size", type=whole_size, default=(512, 512), help="N or WxH (default 512)")
    p.add_argument("--channels", help="comma-separated channels (default: those the graph sets)")
    p.add_argument("--time", type=float, default=0.0, help="seconds (animated graphs)")
    p.add_argument("--supersample", type=int, default=1, metavar="N",
                   help="N x N samples per pixel (default 1)")
    p.add_argument("--scheduler", metavar="S", help="threads (default), processes, or "
                   "tcp://HOST:PORT of a running Dask scheduler")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="local workers: processes (processes) or threads (threads)")
    p.add_argument("--out", default="batch", help="output folder (default batch)")
    p.add_argument("--resume", action="store_true",
                   help="continue a batch in --out: variants already written are kept")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(fn=cmd_batch)
    return p


def cmd_batch(args, out) -> int:
    from texgraph.scale import run_batch

    graph = load_graph(args, out)
    for w in graph.warnings:
        out.warn(str(w))
    width, height = args.size
    index = run_batch(graph, args.vary, combine=args.combine, width=width, height=height,
                      channels=args.channels.split(",") if args.channels else None,
                      time=args.time, supersample=args.supersample, scheduler=args.scheduler,
                      workers=args.workers, out_dir=args.out, resume=args.resume,
                      on_variant=Bar(not args.no_progress, unit="variants"),
                      note=lambda text: print(text, file=sys.stderr))
    folder = index["out_dir"]
    out.say(f"{index['count']} variants ({index['baked']} baked, {index['resumed']} resumed) "
            f"of {width}x{height} into {args.out}: {', '.join(index['sheets'])}, index.csv, "
            "index.json")
    out.say(f"bake {index['seconds']['bake']:.1f} s, total {index['seconds']['total']:.1f} s")
    out.summary.update(
        out_dir=str(args.out), index={"json": f"{folder}/index.json",
                                      "csv": f"{folder}/index.csv"},
        sheets=[f"{folder}/{s}" for s in index["sheets"]], variants=index["count"],
        baked=index["baked"], resumed=index["resumed"], combine=index["combine"],
        vary=index["vary"], width=width, height=height, channels=index["channels"],
        scheduler=index["scheduler"], seconds=index["seconds"], peak_rss=index["peak_rss"])
    return 0
