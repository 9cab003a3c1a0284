"""Write docs/nodes.md, the node reference, from the registry (run by `make docs`;
tests/test_docs.py checks that the committed file is current).

docs/nodes.md documents the built-in node types only, whatever plugins are installed, so
that it does not depend on the machine. ``--plugins`` documents the installed plugins' node
types too (``--plugins NAME ...``: only those plugins' nodes, by entry point name), on
stdout or into ``--out FILE``: a plugin's own reference.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Collection
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph import nodes as _nodes  # noqa: E402,F401
from texgraph import plugins  # noqa: E402
from texgraph.core.channels import CHANNELS  # noqa: E402
from texgraph.core.conditions import texts  # noqa: E402
from texgraph.core.spec import REGISTRY  # noqa: E402


def _fmt(v) -> str:
    if isinstance(v, tuple):
        v = list(v)
    return f"`{v!r}`".replace("|", "\\|")


def _doc(x) -> str:
    """The doc of a param or input, plus when it has an effect (its ``active_if``) and what
    its declaration says besides (animates, service limit, advanced)."""
    notes = [f"Only when {texts(x.active_if)}."] if getattr(x, "active_if", ()) else []
    if getattr(x, "animates", False):
        notes.append("Animates: non-zero makes the node time-dependent.")
    if getattr(x, "limit", ""):
        notes.append(f"The service caps it at `{x.limit}`.")
    if getattr(x, "advanced", False):
        notes.append("Advanced.")
    return x.doc + "".join(f" *{n}*" for n in notes)


def _param_rows(params) -> list[str]:
    rows = []
    for p in params:
        rng = ", ".join(p.choices) if p.choices else (
            f"{p.min:g} .. {p.max:g}" if p.min is not None else "")
        rows.append(f"| `{p.name}` | {p.kind} | {_fmt(p.default)} | {rng} | {p.unit} | "
                    f"{_doc(p)} |")
    return rows


def _provenance(spec) -> list[str]:
    """Which plugin (and distribution) declares a plugin node; nothing for a built-in."""
    owner = plugins.origin(spec.type)
    if owner is None:
        return []
    dist = next((p.distribution for p in plugins.loaded() if p.name == owner), "")
    return [f"*From the plugin `{owner}`" + (f" ({dist})" if dist else "") + ".*", ""]


def _node_notes(spec) -> list[str]:
    """Time dependence, differential inputs and cost, as the declaration states them."""
    d = spec.describe()
    animating = [p.name for p in spec.params if p.animates]
    notes = []
    if d["time_dependent"] == "custom":
        notes.append("Time-dependent by a rule of its own.")
    elif animating:
        notes.append("Time-dependent when " + " or ".join(f"`{n}`" for n in animating)
                     + " is non-zero (and has an effect).")
    if spec.differential_inputs:
        step = (f"a uv step of `{spec.differential_step}`" if spec.differential_step
                else "the sample footprint")
        notes.append("Differential inputs (evaluated at the sample and shifted by "
                     f"{step} in u and v): "
                     + ", ".join(f"`{n}`" for n in spec.differential_inputs) + ".")
    if d["cost"] != 1.0:
        notes.append(f"Work per sample (the service's estimate): {d['cost']:g} at the "
                     "defaults.")
    return [" ".join(notes), ""] if notes else []


def _selected(spec, include: bool | Collection[str]) -> bool:
    """Whether the reference documents ``spec``: a built-in unless plugins are named (then
    only theirs); a plugin's node when ``include`` is True or names its plugin."""
    owner = plugins.origin(spec.type)
    if isinstance(include, bool):
        return owner is None or include
    return owner in include


def node_reference(include_plugins: bool | Collection[str] = False) -> str:
    """The reference in Markdown: built-in node types (``include_plugins=False``), plus every
    plugin's (True), or only the named plugins' (entry point names)."""
    lines = ["# Node reference", "",
             "Generated from the node registry by `tools/gen_docs.py`; do not edit by hand.",
             "Sockets: `float` (N,), `color` (linear RGB), `vector` (3-D, float64). An input",
             "is a link (`\"id\"` or `\"id.output\"`) or a literal of its type. \"Only when\"",
             "names the conditions on the node's other params without which a param or input",
             "has no effect (a graph that sets it anyway loads with a warning). Param kinds:",
             "`file` is a data: URI or a path relative to the graph's folder (the service",
             "takes texture-folder names only); `stack` is a list of entries whose fields",
             "follow the param table. *Advanced* params are folded away in the web editor.", ""]
    by_cat: dict[str, list] = {}
    for spec in REGISTRY.values():
        if not spec.type.startswith("_") and _selected(spec, include_plugins):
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
            lines += [f"## {spec.type}", "", spec.doc, ""] + _provenance(spec)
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
                lines += _param_rows(spec.params)
                lines.append("")
            for p in spec.params:
                if p.entry:
                    lines += [f"Each `{p.name}` entry:", "",
                              "| field | type | default | range | unit | doc |",
                              "|---|---|---|---|---|---|"]
                    lines += [f"| `{f.name}` | {f.socket} (link or literal) | "
                              f"{'required' if f.default is None else _fmt(f.default)} | | | "
                              f"{f.doc} |" for f in p.entry if not hasattr(f, "kind")]
                    lines += _param_rows([f for f in p.entry if hasattr(f, "kind")])
                    lines.append("")
            lines += _node_notes(spec)
    lines += ["## Material channels", "", "| channel | type | default | range | doc |",
              "|---|---|---|---|---|"]
    for c in CHANNELS.values():
        rng = "" if c.lo is None else f"{c.lo:g} .. {'inf' if c.hi is None else f'{c.hi:g}'}"
        lines.append(f"| `{c.name}` | {c.socket} | {_fmt(c.default)} | {rng} | {c.doc} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plugins", nargs="*", metavar="NAME",
                    help="document the installed plugins' node types too (NAME ...: only "
                         "those plugins' nodes); written to stdout unless --out is given")
    ap.add_argument("--out", help="output file (default: docs/nodes.md without --plugins)")
    args = ap.parse_args(argv)
    include = False if args.plugins is None else (set(args.plugins) or True)
    text = node_reference(include)
    out = args.out or (ROOT / "docs" / "nodes.md" if include is False else None)
    if out is None:
        sys.stdout.write(text)
        return 0
    Path(out).write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
