"""Write docs/nodes.md, the node reference, from the registry (run by `make docs`;
tests/test_docs.py checks that the committed file is current)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph import nodes as _nodes  # noqa: E402,F401
from texgraph.channels import CHANNELS  # noqa: E402
from texgraph.conditions import texts  # noqa: E402
from texgraph.spec import REGISTRY  # noqa: E402


def _fmt(v) -> str:
    if isinstance(v, tuple):
        v = list(v)
    return f"`{v!r}`".replace("|", "\\|")


def _doc(x) -> str:
    """The doc of a param or input, plus when it has an effect (its ``active_if``)."""
    return x.doc + (f" *Only when {texts(x.active_if)}.*" if x.active_if else "")


def node_reference() -> str:
    lines = ["# Node reference", "",
             "Generated from the node registry by `tools/gen_docs.py`; do not edit by hand.",
             "Sockets: `float` (N,), `color` (linear RGB), `vector` (3-D, float64). An input",
             "is a link (`\"id\"` or `\"id.output\"`) or a literal of its type. \"Only when\"",
             "names the conditions on the node's other params without which a param or input",
             "has no effect (a graph that sets it anyway loads with a warning).", ""]
    by_cat: dict[str, list] = {}
    for spec in REGISTRY.values():
        if not spec.type.startswith("_"):
            by_cat.setdefault(spec.category, []).append(spec)
    lines.append("| category | nodes |")
    lines.append("|---|---|")
    for cat in sorted(by_cat):
        names = ", ".join(f"[`{s.type}`](#{s.type})" for s in sorted(by_cat[cat],
                                                                     key=lambda s: s.type))
        lines.append(f"| {cat} | {names} |")
    lines.append("")
    for cat in sorted(by_cat):
        for spec in sorted(by_cat[cat], key=lambda s: s.type):
            lines += [f"## {spec.type}", "", spec.doc, ""]
            if spec.inputs:
                lines += ["| input | type | default | doc |", "|---|---|---|---|"]
                lines += [f"| `{i.name}` | {i.socket} | "
                          f"{'context' if i.default is None else _fmt(i.default)} | {_doc(i)} |"
                          for i in spec.inputs]
                lines.append("")
            lines += ["| output | type | doc |", "|---|---|---|"]
            lines += [f"| `{o.name}` | {o.socket} | {o.doc} |" for o in spec.outputs]
            lines.append("")
            if spec.params:
                lines += ["| param | kind | default | range | unit | doc |",
                          "|---|---|---|---|---|---|"]
                for p in spec.params:
                    rng = ", ".join(p.choices) if p.choices else (
                        f"{p.min:g} .. {p.max:g}" if p.min is not None else "")
                    lines.append(f"| `{p.name}` | {p.kind} | {_fmt(p.default)} | {rng} | "
                                 f"{p.unit} | {_doc(p)} |")
                lines.append("")
    lines += ["## Material channels", "", "| channel | type | default | range | doc |",
              "|---|---|---|---|---|"]
    for c in CHANNELS.values():
        rng = "" if c.lo is None else f"{c.lo:g} .. {'inf' if c.hi is None else f'{c.hi:g}'}"
        lines.append(f"| `{c.name}` | {c.socket} | {_fmt(c.default)} | {rng} | {c.doc} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    out = ROOT / "docs" / "nodes.md"
    out.write_text(node_reference())
    print(f"wrote {out}")
