"""What the ``texgraph`` commands share: the size option, the output (human lines, warnings,
the JSON summary) and the GRAPH / --example arguments."""

from __future__ import annotations

import argparse
import sys

MAX_SIDE = 16384  # one bake in one process; --tile goes up to TILED_MAX_SIDE
TILED_MAX_SIDE = 1 << 20


def parse_size(text: str, limit: int = TILED_MAX_SIDE) -> tuple[int, int]:
    """``N`` or ``WxH``, each side within 1..limit (an argparse type)."""
    w, _, h = text.lower().partition("x")
    try:
        width, height = int(w), int(h or w)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be N or WxH, got {text!r}") from None
    if not (1 <= width <= limit and 1 <= height <= limit):
        raise argparse.ArgumentTypeError(f"size must be between 1 and {limit}")
    return width, height


def whole_size(text: str) -> tuple[int, int]:
    """``parse_size`` for what is made in one piece (a render, an export, a variant)."""
    return parse_size(text, MAX_SIDE)


class Output:
    """What a command reports: human lines on stdout (not in ``--json`` mode), warnings on
    stderr, and the fields of the JSON summary."""

    def __init__(self, command: str, as_json: bool):
        self.as_json = as_json
        self.summary: dict = {"ok": True, "command": command}
        self.warnings: list[str] = []

    def say(self, text: str) -> None:
        if not self.as_json:
            print(text)

    def warn(self, text: str) -> None:
        if text not in self.warnings:
            self.warnings.append(text)
            print(f"warning: {text}", file=sys.stderr)


def load_graph(args, out: Output):
    """The graph named by the GRAPH argument or ``--example NAME`` (its warnings reach the
    output through the stats of a bake or render, or ``validate``)."""
    from texgraph import api
    from texgraph.resources import example_path

    source = example_path(args.example) if args.example else args.graph
    graph = api.load(source)
    out.summary["graph"] = {"name": graph.name, "source": str(source),
                            "nodes": len(graph.nodes), "channels": list(graph.outputs)}
    return graph


def graph_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("graph", nargs="?", help="a texgraph/1 JSON file")
    p.add_argument("--example", metavar="NAME", help="a shipped example instead of GRAPH "
                   "(see `texgraph examples`)")
