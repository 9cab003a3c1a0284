"""The ``texgraph`` command: bake, render, validate, nodes, schema, serve."""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from .channels import CHANNELS
from .errors import EvaluationError, GraphError

# Data channels are written linear; the colour channels are written as 8-bit sRGB.
LINEAR_CHANNELS = {name for name, ch in CHANNELS.items() if ch.socket != "color"}


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    try:
        width, height = int(w), int(h or w)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be N or WxH, got {text!r}") from None
    if not (1 <= width <= 16384 and 1 <= height <= 16384):
        raise argparse.ArgumentTypeError("size must be between 1 and 16384")
    return width, height


def encode_channel(name: str, arr: np.ndarray) -> tuple[np.ndarray, int, bool, dict]:
    """(pixels in [0, 1], bits, srgb, manifest entry) for one baked channel.

    Colour channels: 8-bit sRGB (emission above 1 is clipped: use --npy for HDR).
    normal: 8-bit (N + 1) / 2. height and shininess: 16-bit linear over the stated range
    (value = offset + pixel * scale). opacity, reflectivity: 8-bit linear.
    """
    if name == "normal":
        return (arr + 1.0) * 0.5, 8, False, {"encoding": "(N+1)/2", "bits": 8}
    if name in ("height", "shininess"):
        lo = float(arr.min()) if name == "height" else 0.0
        hi = float(arr.max())
        span = hi - lo if hi > lo else 1.0
        return ((arr - lo) / span, 16, False,
                {"encoding": "linear", "bits": 16, "offset": lo, "scale": span})
    if name in LINEAR_CHANNELS:
        return arr, 8, False, {"encoding": "linear", "bits": 8}
    return arr, 8, True, {"encoding": "srgb", "bits": 8}


def cmd_bake(args) -> int:
    from . import api, imageio

    graph = api.load(args.graph)
    width, height = args.size
    channels = args.channels.split(",") if args.channels else None
    images, stats = api.bake(graph, width, height, args.time, channels, return_stats=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {"graph": graph.name, "width": width, "height": height, "time": args.time,
                "channels": {}}
    for name, arr in images.items():
        pixels, bits, srgb, entry = encode_channel(name, arr)
        path = out / f"{name}.png"
        imageio.save_png(path, pixels, bits=bits, srgb=srgb)
        entry["file"] = path.name
        if args.npy:  # atomic like the PNGs: a killed bake leaves no truncated .npy
            buf = io.BytesIO()
            np.save(buf, arr)
            imageio.write_atomic(out / f"{name}.npy", buf.getvalue())
            entry["npy"] = f"{name}.npy"
        manifest["channels"][name] = entry
        print(f"wrote {path}")
    from .graph import write_text_atomic

    write_text_atomic(out / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    print(f"{stats.nodes_evaluated} nodes evaluated, {stats.nodes_cached} cached, "
          f"{stats.seconds * 1000:.1f} ms")
    for w in stats.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def _scene(args):
    from .renderer import load_scene

    scene = load_scene(Path(args.scene) if args.scene else None)
    if args.model:
        scene = scene.model_copy(update={"model": args.model})
    return scene


def cmd_render(args) -> int:
    from . import api, imageio

    graph = api.load(args.graph)
    scene = _scene(args)
    width, height = args.size
    out = Path(args.output)
    if args.frames <= 1:
        image, stats = api.render(graph, scene, width, height, args.time, "srgb8",
                                  return_stats=True)
        imageio.save_png(out, image.astype(np.float32) / 255.0, bits=8, srgb=False)
        print(f"wrote {out} ({stats.get('points_shaded', 0)} points shaded)")
        return 0
    frames = []
    t0 = time.perf_counter()
    for k in range(args.frames):
        t = args.time + k / args.fps
        frames.append(api.render(graph, scene, width, height, t, "srgb8"))
        done = k + 1
        bar = "#" * (30 * done // args.frames)
        rate = done / max(time.perf_counter() - t0, 1e-9)
        print(f"\r[{bar:<30}] {done}/{args.frames} frames, {rate:.1f} fps", end="",
              file=sys.stderr, flush=True)
    print(file=sys.stderr)
    imageio.save_animation(out, frames, fps=args.fps)
    print(f"wrote {out} ({args.frames} frames at {args.fps} fps)")
    return 0


def cmd_validate(args) -> int:
    from . import api

    graph = api.load(args.graph)
    print(f"{args.graph}: ok ({len(graph.nodes)} nodes, channels: "
          f"{', '.join(graph.outputs) or 'none'})")
    return 0


def cmd_nodes(args) -> int:
    from . import nodes as _nodes  # noqa: F401
    from .spec import REGISTRY

    if args.json:
        print(json.dumps([s.describe() for s in REGISTRY.values()], indent=2))
        return 0
    for spec in sorted(REGISTRY.values(), key=lambda s: (s.category, s.type)):
        print(f"{spec.type} [{spec.category}]: {spec.doc}")
        for i in spec.inputs:
            print(f"    input  {i.name} ({i.socket}): {i.doc}")
        for o in spec.outputs:
            print(f"    output {o.name} ({o.socket}): {o.doc}")
        for p in spec.params:
            rng = "" if p.min is None else f" [{p.min:g}, {p.max:g}]"
            ch = f" {{{', '.join(p.choices)}}}" if p.choices else ""
            unit = f" {p.unit}" if p.unit else ""
            print(f"    param  {p.name} ({p.kind}{ch}{rng}{unit}) = {p.default!r}: {p.doc}")
    return 0


def cmd_schema(args) -> int:
    from .schema import graph_json_schema

    print(json.dumps(graph_json_schema(), indent=2))
    return 0


def cmd_serve(args) -> int:
    from server.main import serve

    return serve(host=args.host, port=args.port, textures=args.textures)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="texgraph", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bake", help="bake a graph's channels to PNG files")
    b.add_argument("graph")
    b.add_argument("--size", type=_size, default=(1024, 1024), help="N or WxH (default 1024)")
    b.add_argument("--time", type=float, default=0.0)
    b.add_argument("--channels", help="comma-separated channels (default: those the graph sets)")
    b.add_argument("--out", default="out", help="output folder")
    b.add_argument("--npy", action="store_true", help="also write float32 .npy per channel")
    b.set_defaults(fn=cmd_bake)
    r = sub.add_parser("render", help="render a Phong preview (PNG, or GIF/APNG with --frames)")
    r.add_argument("graph")
    r.add_argument("--scene")
    r.add_argument("--size", type=_size, default=(512, 512))
    r.add_argument("--time", type=float, default=0.0)
    r.add_argument("--model", choices=("phong", "blinn-phong"))
    r.add_argument("--frames", type=int, default=1)
    r.add_argument("--fps", type=float, default=12.0)
    r.add_argument("-o", "--output", default="preview.png")
    r.set_defaults(fn=cmd_render)
    v = sub.add_parser("validate", help="check a graph file")
    v.add_argument("graph")
    v.set_defaults(fn=cmd_validate)
    n = sub.add_parser("nodes", help="list the node types")
    n.add_argument("--json", action="store_true")
    n.set_defaults(fn=cmd_nodes)
    s = sub.add_parser("schema", help="print the texgraph/1 JSON Schema")
    s.set_defaults(fn=cmd_schema)
    sv = sub.add_parser("serve", help="start the editor service")
    sv.add_argument("--host", default="127.0.0.1")
    sv.add_argument("--port", type=int, default=8000)
    sv.add_argument("--textures", help="folder of textures graphs may name")
    sv.set_defaults(fn=cmd_serve)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "frames", 1) < 1 or getattr(args, "fps", 1.0) <= 0:
        print("error: --frames must be >= 1 and --fps > 0", file=sys.stderr)
        return 2
    try:
        return args.fn(args)
    except GraphError as e:
        for p in e.problems:
            print(f"error: {p}", file=sys.stderr)
        return 1
    except (EvaluationError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
