"""The ``texgraph`` command: bake, batch, render, export, validate, examples, nodes, schema,
warmup, serve.

Exit codes (docs/cli.md): 0 success; 1 invalid input or failed work (a graph or scene that
does not validate, an unreadable file, a node that fails to evaluate); 2 usage (unknown
command or option, bad option value). ``--json`` (before or after the command) prints one
JSON object on stdout instead of the human lines: ``{"ok": true, "command": ..., ...}`` on
success, ``{"ok": false, "exit_code": N, "errors": [{node, field, message, text}]}`` on
failure; human-readable errors still go to stderr.
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from texgraph.cli import batch, tiled
from texgraph.cli.common import MAX_SIDE, Output, graph_args, load_graph, parse_size, whole_size
from texgraph.core.errors import EvaluationError, GraphError
from texgraph.images.maps import encode_channel


def cmd_bake(args, out: Output) -> int:
    from texgraph import api
    from texgraph.core.fileio import write_atomic, write_text_atomic
    from texgraph.images import imageio

    graph = load_graph(args, out)
    if tiled.wanted(args):
        return tiled.cmd_bake_tiled(args, out, graph)
    width, height = args.size
    if max(width, height) > MAX_SIDE:
        raise ValueError(f"--size above {MAX_SIDE} needs a tiled bake: add --tile 2048 "
                         "(docs/scale.md)")
    channels = args.channels.split(",") if args.channels else None
    images, stats = api.bake(graph, width, height, args.time, channels,
                             supersample=args.supersample, return_stats=True)
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    manifest = {"graph": graph.name, "width": width, "height": height, "time": args.time,
                "channels": {}}
    for name, arr in images.items():
        pixels, bits, srgb, entry = encode_channel(name, arr)
        path = folder / f"{name}.png"
        imageio.save_png(path, pixels, bits=bits, srgb=srgb)
        entry["file"] = path.name
        if args.npy:  # atomic like the PNGs: a killed bake leaves no truncated .npy
            buf = io.BytesIO()
            np.save(buf, arr)
            write_atomic(folder / f"{name}.npy", buf.getvalue())
            entry["npy"] = f"{name}.npy"
        manifest["channels"][name] = entry
        out.say(f"wrote {path}")
    write_text_atomic(folder / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    out.say(f"{stats.nodes_evaluated} nodes evaluated, {stats.nodes_cached} cached, "
            f"{stats.seconds * 1000:.1f} ms")
    for w in stats.warnings:
        out.warn(w)
    out.summary.update(out_dir=str(folder), manifest=str(folder / "manifest.json"),
                       files=[str(folder / e["file"]) for e in manifest["channels"].values()],
                       channels=manifest["channels"], width=width, height=height,
                       stats=stats.to_dict())
    return 0


def _scene(args):
    from texgraph.renderer import load_scene

    scene = load_scene(Path(args.scene) if args.scene else None)
    if args.model:
        scene = scene.model_copy(update={"model": args.model})
    if getattr(args, "mesh", None):  # the scene's camera and lights on the user's mesh
        from texgraph.renderer.scene import validate_scene

        mesh = Path(args.mesh).resolve()
        data = scene.model_dump(mode="json", exclude_none=True)
        data["geometry"] = {"type": "mesh", "source": mesh.name}
        scene = validate_scene(data, scene.base_dir)
        scene.geometry._base_dir = str(mesh.parent)  # the mesh file's folder is its root
    return scene


def cmd_render(args, out: Output) -> int:
    from texgraph import api
    from texgraph.images import imageio

    graph = load_graph(args, out)
    scene = _scene(args)
    width, height = args.size
    path = Path(args.output)
    times = [args.time + k / args.fps for k in range(args.frames)]
    frames, t0, shaded = [], time.perf_counter(), 0
    for k, t in enumerate(times):
        image, stats = api.render(graph, scene, width, height, t, "srgb8",
                                  supersample=args.supersample, return_stats=True)
        frames.append(image)
        shaded += stats.points_shaded
        for w in stats.warnings:
            out.warn(w)
        if args.frames > 1 and not args.json:
            bar = "#" * (30 * (k + 1) // args.frames)
            rate = (k + 1) / max(time.perf_counter() - t0, 1e-9)
            print(f"\r[{bar:<30}] {k + 1}/{args.frames} frames, {rate:.1f} fps", end="",
                  file=sys.stderr, flush=True)
    if args.frames == 1:
        imageio.save_png(path, frames[0].astype(np.float32) / 255.0, bits=8, srgb=False)
        out.say(f"wrote {path} ({shaded} points shaded)")
    else:
        if not args.json:
            print(file=sys.stderr)
        imageio.save_animation(path, frames, fps=args.fps)
        out.say(f"wrote {path} ({args.frames} frames at {args.fps:g} fps)")
    out.summary.update(file=str(path), width=width, height=height, frames=args.frames,
                       points_shaded=shaded, seconds=round(time.perf_counter() - t0, 6))
    return 0


def cmd_export(args, out: Output) -> int:
    from texgraph.export import SUFFIX, export
    from texgraph.export.textures import file_stem

    graph = load_graph(args, out)
    width, height = args.size
    if width != height:
        raise ValueError(f"export textures are square: give --size N, got {width}x{height}")
    target = args.output or f"{file_stem(graph.name or 'material')}{SUFFIX[args.format]}"
    tileable = {"auto": None, "yes": True, "no": False}[args.tileable]
    report = export(graph, args.format, target, size=width, time=args.time,
                    geometry=args.geometry, normal=args.normal, flavour=args.flavour,
                    supersample=args.supersample, tileable=tileable,
                    progress=None if out.as_json else lambda t: print(t, file=sys.stderr))
    for f in report.get("files", []):
        out.say(f"wrote {f}")
    out.say(f"{args.format} export in {report['seconds']:.2f} s"
            + (" (tileable)" if report["tileable"] else ""))
    out.summary.update(export=report)
    return 0


def cmd_validate(args, out: Output) -> int:
    graph = load_graph(args, out)
    for w in graph.warnings:
        out.warn(str(w))
    source = out.summary["graph"]["source"]
    out.say(f"{source}: ok ({len(graph.nodes)} nodes, channels: "
            f"{', '.join(graph.outputs) or 'none'})")
    return 0


def cmd_examples(args, out: Output) -> int:
    from texgraph.resources import data_dir, example_graphs

    graphs = example_graphs()
    rows = [{"name": name, "title": data.get("name", name),
             "description": data.get("description", ""),
             "file": str(data_dir("examples") / f"{name}.json")} for name, data in graphs.items()]
    for r in rows:
        out.say(f"{r['name']}: {r['title']}" + (f" -- {r['description']}"
                                                if r["description"] else ""))
    out.summary["examples"] = rows
    return 0


def cmd_nodes(args, out: Output) -> int:
    from texgraph import nodes as _nodes  # noqa: F401
    from texgraph import plugins
    from texgraph.core.spec import REGISTRY

    out.summary["nodes"] = [s.describe() for s in REGISTRY.values()]
    out.summary["plugins"] = plugins.report()
    for spec in sorted(REGISTRY.values(), key=lambda s: (s.category, s.type)):
        owner = plugins.origin(spec.type)
        out.say(f"{spec.type} [{spec.category}{f', plugin {owner}' if owner else ''}]: "
                f"{spec.doc}")
        for i in spec.inputs:
            out.say(f"    input  {i.name} ({i.socket}): {i.doc}")
        for o in spec.outputs:
            out.say(f"    output {o.name} ({o.socket}): {o.doc}")
        for p in spec.params:
            rng = "" if p.min is None else f" [{p.min:g}, {p.max:g}]"
            ch = f" {{{', '.join(p.choices)}}}" if p.choices else ""
            unit = f" {p.unit}" if p.unit else ""
            out.say(f"    param  {p.name} ({p.kind}{ch}{rng}{unit}) = {p.default!r}: {p.doc}")
    for line in plugins.lines():
        out.say(line)
    return 0


def cmd_schema(args, out: Output) -> int:
    from texgraph.core.schema import graph_json_schema

    schema = graph_json_schema()
    out.summary["schema"] = schema
    out.say(json.dumps(schema, indent=2))
    return 0


def cmd_warmup(args, out: Output) -> int:
    from texgraph.kernels.compile_cache import cache_dir
    from texgraph.warmup import default_jobs, warm_up

    jobs = args.jobs or default_jobs()
    report = warm_up(jobs, everything=args.all)
    out.summary.update(report.to_dict(), processes=jobs, cache_dir=cache_dir(),
                       everything=args.all)
    out.say(f"warm-up: {report.jobs} jobs in {report.seconds:.1f} s on {jobs} process(es): "
            f"{len(report.compiled)} kernels compiled, {len(report.loaded)} loaded from "
            f"{cache_dir()}"
            + (f"; {len(report.deferred)} job(s) put off while the other process compiled a "
               "kernel they need, then run" if report.deferred else ""))
    for f in report.failures:
        out.warn(f"warm-up job {f}")
    if report.unreached:
        out.warn("kernels no warm-up job reached (they compile on first use): "
                 + ", ".join(sorted(report.unreached)))
    return 0


def cmd_serve(args, out: Output) -> int:
    from server.main import serve

    extra = {}
    if args.allow_host:
        extra["allow_hosts"] = tuple(args.allow_host)
    if args.allow_origin:
        extra["allow_origins"] = tuple(args.allow_origin)
    return serve(host=args.host, port=args.port, textures=args.textures, token=args.token,
                 no_auth=args.no_auth, workspace=args.workspace, **extra)


def _version() -> str:
    import platform

    import numba

    from texgraph import __version__, plugins
    from texgraph.kernels.compile_cache import cache_dir

    return "\n".join([f"texgraph {__version__} (Python {platform.python_version()}, numba "
                      f"{numba.__version__}; kernel cache: {cache_dir()})", *plugins.lines()])


class _Version(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        print(_version())
        parser.exit(0)


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="print one JSON summary on stdout instead of text")
    ap = argparse.ArgumentParser(prog="texgraph", description=__doc__.split("\n")[0],
                                 parents=[common],
                                 epilog="exit codes: 0 ok, 1 invalid input or failed work, "
                                        "2 usage (docs/cli.md)")
    ap.add_argument("--version", action=_Version, nargs=0,
                    help="print the version, the kernel cache folder and the plugins")
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bake", parents=[common], help="bake a graph's channels to PNG files")
    graph_args(b)
    b.add_argument("--size", type=parse_size, default=(1024, 1024),
                   help="N or WxH (default 1024; above 16384 with --tile)")
    b.add_argument("--time", type=float, default=0.0, help="seconds (animated graphs)")
    b.add_argument("--channels", help="comma-separated channels (default: those the graph sets)")
    b.add_argument("--supersample", type=int, default=1, metavar="N",
                   help="N x N samples per pixel (default 1: the nodes' band limiting)")
    b.add_argument("--out", default="out", help="output folder")
    b.add_argument("--npy", action="store_true", help="also write float32 .npy per channel")
    tiled.add_arguments(b)
    b.set_defaults(fn=cmd_bake)
    batch.add_parser(sub, common)
    r = sub.add_parser("render", parents=[common],
                       help="render a Phong preview (PNG, or GIF/APNG with --frames)")
    graph_args(r)
    r.add_argument("--scene", help="a scene JSON file (default: a lit sphere)")
    r.add_argument("--mesh", help="preview on this OBJ / glTF / PLY mesh (docs/scene.md)")
    r.add_argument("--size", type=whole_size, default=(512, 512))
    r.add_argument("--time", type=float, default=0.0)
    r.add_argument("--model", choices=("phong", "blinn-phong"))
    r.add_argument("--supersample", type=int, default=1, metavar="N")
    r.add_argument("--frames", type=int, default=1)
    r.add_argument("--fps", type=float, default=12.0)
    r.add_argument("-o", "--output", default="preview.png")
    r.set_defaults(fn=cmd_render)
    x = sub.add_parser("export", parents=[common],
                       help="export as glTF 2.0, MaterialX or a texture set (docs/export.md)")
    graph_args(x)
    x.add_argument("--format", choices=("glb", "gltf", "mtlx", "textures"), default="glb")
    x.add_argument("--size", type=whole_size, default=(1024, 1024),
                   help="texture size N (1024)")
    x.add_argument("--time", type=float, default=0.0, help="seconds (animated graphs)")
    x.add_argument("--geometry", choices=("sphere", "plane", "cube", "torus"), default="sphere",
                   help="the glTF mesh (the preview scene's shapes)")
    x.add_argument("--normal", choices=("opengl", "directx"), default="opengl",
                   help="texture sets: the normal map's green axis")
    x.add_argument("--flavour", choices=("baked", "procedural"), default="baked",
                   help="MaterialX: baked textures, or a nodegraph where nodes map")
    x.add_argument("--tileable", choices=("auto", "yes", "no"), default="auto",
                   help="wrap the normal map's differences (auto: the graph repeats in u, v)")
    x.add_argument("--supersample", type=int, default=1, metavar="N")
    x.add_argument("-o", "--output", help="output file (folder for textures); default from "
                   "the graph's name")
    x.set_defaults(fn=cmd_export)
    v = sub.add_parser("validate", parents=[common], help="check a graph file")
    graph_args(v)
    v.set_defaults(fn=cmd_validate)
    e = sub.add_parser("examples", parents=[common], help="list the shipped example graphs")
    e.set_defaults(fn=cmd_examples)
    n = sub.add_parser("nodes", parents=[common], help="list the node types")
    n.set_defaults(fn=cmd_nodes)
    s = sub.add_parser("schema", parents=[common], help="print the texgraph/1 JSON Schema")
    s.set_defaults(fn=cmd_schema)
    w = sub.add_parser("warmup", parents=[common],
                       help="compile every kernel into the cache (set-up runs it)")
    w.add_argument("--jobs", type=int, default=0, metavar="N",
                   help="processes (default: 2 with 2 or more cores, else 1)")
    w.add_argument("--all", action="store_true",
                   help="also the lazy kernels (mesh renders), which otherwise compile on "
                        "first use")
    w.set_defaults(fn=cmd_warmup)
    sv = sub.add_parser("serve", help="start the editor service")
    sv.add_argument("--host", default="127.0.0.1")
    sv.add_argument("--port", type=int, default=8000)
    sv.add_argument("--textures", help="folder of textures graphs may name")
    sv.add_argument("--workspace", metavar="DIR",
                    help="folder of the editor's graph files (default: $TEXGRAPH_WORKSPACE, "
                         "else ./texgraph-workspace, created)")
    sv.add_argument("--token", help="the token every request must carry (default: "
                    "$TEXGRAPH_TOKEN; generated and printed when bound beyond loopback)")
    sv.add_argument("--no-auth", action="store_true",
                    help="no token even beyond loopback (prints a warning)")
    sv.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                    help="also accept this Host name (repeatable)")
    sv.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                    help="also accept POST/PUT/DELETE from, and send CORS headers to, this "
                         "origin, e.g. http://localhost:5173 (repeatable)")
    sv.set_defaults(fn=cmd_serve)
    return ap


def _usage_problems(args) -> str | None:
    if getattr(args, "frames", 1) < 1 or getattr(args, "fps", 1.0) <= 0:
        return "--frames must be >= 1 and --fps > 0"
    if getattr(args, "supersample", 1) < 1 or getattr(args, "supersample", 1) > 16:
        return "--supersample must be between 1 and 16"
    if getattr(args, "jobs", 0) < 0:
        return "--jobs must be >= 0"
    if hasattr(args, "example") and (args.graph is None) == (args.example is None):
        return "give either a GRAPH file or --example NAME"
    return None


def _fail(out: Output, code: int, problems: list[dict]) -> int:
    for p in problems:
        print(f"error: {p['text']}", file=sys.stderr)
    if out.as_json:
        print(json.dumps({"ok": False, "command": out.summary["command"], "exit_code": code,
                          "errors": problems, "warnings": out.warnings}))
    return code


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv``; returns the exit code (see the module doc)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: 2 for usage errors, 0 for --help / --version
        return int(e.code or 0)
    args.json = getattr(args, "json", False)
    out = Output(args.command, args.json)
    usage = _usage_problems(args)
    if usage:
        parser.print_usage(sys.stderr)
        return _fail(out, 2, [{"node": None, "field": None, "message": usage,
                               "text": usage}])
    try:
        code = args.fn(args, out)
    except GraphError as e:
        return _fail(out, 1, [p.to_dict() for p in e.problems])
    except (EvaluationError, ValueError, OSError) as e:
        problem = {"node": getattr(e, "node", None), "field": getattr(e, "field", None),
                   "message": str(e), "text": str(e)}
        return _fail(out, 1, [problem])
    if out.as_json:
        out.summary["warnings"] = out.warnings
        print(json.dumps(out.summary, default=str))
    return code

