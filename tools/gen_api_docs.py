"""Write docs/api.md, the Python API reference, from the docstrings of the public names
(``texgraph.__all__``), read with pdoc's doc model (``pdoc.doc``: members, attribute and
inherited docstrings); run by `make docs`, and tests/test_docs.py checks that the committed
file is current.

Markdown rather than pdoc's HTML: one deterministic text file, diffable in review and checked
for staleness like docs/nodes.md. Signatures are printed as the source writes them (the
annotations' text, not their evaluated types, which would spell out numpy's aliases and
change with its version); defaults are reprs with no memory addresses. ``--check`` exits 1
when the file is stale; ``pdoc texgraph`` serves the same docstrings as HTML.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import re
import sys
import textwrap
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pdoc.doc  # noqa: E402

import texgraph  # noqa: E402
import texgraph.testing  # noqa: E402
from texgraph import _moved  # noqa: E402

OUT = ROOT / "docs" / "api.md"
# Type aliases the signatures name, documented after the public names.
ALIASES = (("texgraph.core.spec", "Params"), ("texgraph.core.spec", "Adapter"),
           ("texgraph.core.spec", "Condition"), ("texgraph.core.context", "Region"),
           ("texgraph.noise", "Precision"), ("texgraph.noise", "Noise"))
WIDTH = 96


def _default(value: Any) -> str:
    text = repr(value)
    text = re.sub(r"<(?:function|built-in function|class) ([\w.]+)(?: at 0x[0-9a-f]+)?>",
                  r"\1", text)
    return re.sub(r" at 0x[0-9a-f]+", "", text)


def _annotation(ann: Any) -> str:
    return ann if isinstance(ann, str) else inspect.formatannotation(ann)


def signature(fn: Any, prefix: str, skip_first: bool = False) -> str:
    """``prefix(params) -> return`` as written in the source, on one line if it fits."""
    sig = inspect.signature(fn)
    params = list(sig.parameters.values())[1 if skip_first else 0:]
    parts: list[str] = []
    star = any(p.kind is p.VAR_POSITIONAL for p in params)
    for i, p in enumerate(params):
        if p.kind is p.KEYWORD_ONLY and not star:
            parts.append("*")
            star = True
        text = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name
        if p.annotation is not p.empty:
            text += ": " + _annotation(p.annotation)
        if p.default is not p.empty:
            text += (" = " if p.annotation is not p.empty else "=") + _default(p.default)
        parts.append(text)
        if p.kind is p.POSITIONAL_ONLY and (i + 1 == len(params)
                                            or params[i + 1].kind is not p.POSITIONAL_ONLY):
            parts.append("/")
    ret = "" if sig.return_annotation is sig.empty else " -> " + \
        _annotation(sig.return_annotation)
    line = f"{prefix}({', '.join(parts)}){ret}"
    if len(line) <= WIDTH:
        return line
    return f"{prefix}(\n" + "".join(f"    {p},\n" for p in parts) + f"){ret}"


def markdown(doc: str) -> str:
    """A docstring as Markdown: code spans kept, ``*`` (except list bullets), ``_`` and ``<``
    escaped outside them, doctest lines fenced as Python, RST section underlines made
    headings."""
    out: list[str] = []
    lines = doc.strip("\n").splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith(">>>"):
            block = []
            while i < len(lines) and lines[i].strip():
                block.append(lines[i].strip())
                i += 1
            out += ["```python", *block, "```"]
            continue
        if re.fullmatch(r"(-{3,}|={3,})", line.strip()) and out and out[-1].strip():
            out[-1] = "#### " + out[-1]
        else:
            out.append(re.sub(r"::$", ":", line))
        i += 1
    pieces = re.split(r"(``[\s\S]+?``|`[^`\n]+`|```python\n[\s\S]+?\n```)", "\n".join(out))
    for k in range(0, len(pieces), 2):  # the text between code spans
        pieces[k] = re.sub(r"([*_])", r"\\\1", pieces[k]).replace("<", "&lt;")
        pieces[k] = re.sub(r"(?m)^(\s*)\\\* ", r"\1* ", pieces[k])
        pieces[k] = re.sub(r"(?m)^(####) ", r"\1 ", pieces[k])
    return "".join(pieces)


def _anchor(name: str) -> str:
    return re.sub(r"[^a-z0-9_-]", "", name.lower().replace(" ", "-"))


def _block(code: str) -> list[str]:
    return ["```python", code, "```", ""]


def _doc(d: pdoc.doc.Doc[Any]) -> list[str]:
    return [markdown(d.docstring), ""] if d.docstring else []


def _variable(cls: type, v: pdoc.doc.Variable) -> str:
    raw = cls.__dict__.get(v.name)
    if isinstance(raw, property) and raw.fget is not None:
        ret = inspect.signature(raw.fget).return_annotation
        return f"{v.name}: {_annotation(ret)}  # read-only property"
    ann = cls.__dict__.get("__annotations__", {}).get(v.name) or _init_annotations(cls).get(
        v.name)
    text = v.name + (f": {_annotation(ann)}" if ann is not None else "")
    f = getattr(cls, "__dataclass_fields__", {}).get(v.name)
    if f is not None and f.default is not dataclasses.MISSING:
        text += f" = {_default(f.default)}"
    elif f is not None and f.default_factory is not dataclasses.MISSING:
        text += f" = {f.default_factory.__qualname__}()"
    return text


def _init_annotations(cls: type) -> dict[str, str]:
    """``self.name: annotation = ...`` in the class's own ``__init__``, as written."""
    init = cls.__dict__.get("__init__")
    if init is None or not hasattr(init, "__code__"):
        return {}
    src = textwrap.dedent(inspect.getsource(init))
    return {n.target.attr: ast.get_source_segment(src, n.annotation) or ""
            for n in ast.walk(ast.parse(src)) if isinstance(n, ast.AnnAssign)
            and isinstance(n.target, ast.Attribute) and isinstance(n.target.value, ast.Name)
            and n.target.value.id == "self"}


def _class(qualname: str, c: pdoc.doc.Class) -> list[str]:
    cls = c.obj
    lines = [f"## `{qualname}`", ""]
    init = cls.__dict__.get("__init__")
    head = signature(init, f"class {c.name}", skip_first=True).removesuffix(" -> None") \
        if init else f"class {c.name}"
    bases = [b.__name__ for b in cls.__bases__ if b is not object]
    lines += _block(head) + ([f"*Subclass of `{'`, `'.join(bases)}`.*", ""] if bases else [])
    lines += _doc(c)
    public = [m for m in c.own_members if not m.name.startswith("_")]
    variables = [m for m in public if isinstance(m, pdoc.doc.Variable)]
    if variables:
        lines += [f"### `{c.name}` attributes", ""]
        lines += _block("\n".join(_variable(cls, v) for v in variables))
        lines += [f"* `{v.name}`: {markdown(v.docstring)}" for v in variables if v.docstring]
        lines += [""] if any(v.docstring for v in variables) else []
    for m in public:
        if isinstance(m, pdoc.doc.Function):
            kind = "@classmethod\n" if m.is_classmethod else \
                "@staticmethod\n" if m.is_staticmethod else ""
            sig = signature(m.obj, f"{kind}def {m.name}",
                            skip_first=not m.is_staticmethod and not m.is_classmethod)
            lines += [f"### `{c.name}.{m.name}()`", ""] + _block(sig) + _doc(m)
    return lines


def _function(qualname: str, f: pdoc.doc.Function, level: str = "##") -> list[str]:
    return [f"{level} `{qualname}()`", ""] + _block(signature(f.obj, f"def {f.name}")) + _doc(f)


def _summary(doc: str) -> str:
    """The first sentence of the docstring, cut after about 90 characters (not inside a
    code span)."""
    first = re.split(r"(?<=\.)\s", doc.strip().split("\n\n")[0].replace("\n", " "))[0]
    words, kept = first.split(" "), []
    for w in words:
        kept.append(w)
        if len(" ".join(kept)) > 90 and " ".join(kept).count("``") % 2 == 0:
            break
    text = " ".join(kept) + (" ..." if len(kept) < len(words) else "")
    return markdown(text).replace("|", "\\|")


def api_reference() -> str:
    """docs/api.md's text."""
    top = pdoc.doc.Module(texgraph)
    noise = pdoc.doc.Module(texgraph.noise)
    entries: list[tuple[str, str, pdoc.doc.Doc[Any]]] = []  # (qualified name, kind, doc)
    for name in texgraph.__all__:
        d = noise if name == "noise" else top.get(name)
        assert d is not None, name
        kind = {pdoc.doc.Class: "class", pdoc.doc.Function: "function",
                pdoc.doc.Module: "module"}[type(d)]
        entries.append((f"texgraph.{name}", kind, d))
    lines = ["# Python API reference", "",
             "Generated from the docstrings by `tools/gen_api_docs.py` (pdoc's doc model); do",
             "not edit by hand: `make docs` regenerates it. The public API is what",
             "`texgraph.__all__` names (below, in that order); every signature is type-checked",
             "by `mypy --strict` (tests/test_typing.py) and the package ships `py.typed`. Units",
             "and conventions: arrays are (N,) or (N, 3) per sample, colours linear RGB, times",
             "in seconds, sizes in pixels, uv with v up (docs/format.md, "
             "[texgraph.EvalContext](#texgraphevalcontext)).", "",
             "| name | kind | summary |", "|---|---|---|"]
    for qual, kind, d in entries:
        lines.append(f"| [`{qual}`](#{_anchor(qual)}) | {kind} | {_summary(d.docstring)} |")
    lines.append("")
    for qual, _, d in entries:
        if isinstance(d, pdoc.doc.Class):
            lines += _class(qual, d)
        elif isinstance(d, pdoc.doc.Function):
            lines += _function(qual, d)
        else:
            lines += [f"## `{qual}`", ""] + _doc(d)
            for m in d.members.values():
                if isinstance(m, pdoc.doc.Function):
                    lines += _function(f"{qual}.{m.name}", m, "###")
                elif isinstance(m, pdoc.doc.Variable) and m.name in texgraph.noise.__all__ \
                        and (texgraph.noise.__name__, m.name) not in ALIASES:
                    lines += [f"### `{qual}.{m.name}`", ""] + \
                        _block(f"{m.name} = {_default(m.default_value)}") + _doc(m)
    lines += testing_reference()
    lines += ["## Type aliases", "", "Named in the signatures above.", ""]
    for module, name in ALIASES:
        d = pdoc.doc.Module(sys.modules[module]).get(name)
        assert isinstance(d, pdoc.doc.Variable), (module, name)
        value = re.search(rf"(?m)^{name}(?:: \w+)? = ([\s\S]+?)\n(?=\S)",
                          inspect.getsource(sys.modules[module]))
        assert value, (module, name)
        lines += [f"### `{module}.{name}`", ""] + _block(f"{name} = {value.group(1)}") + _doc(d)
    lines += ["## Deprecated names", "",
              "Names of texgraph 0.1 that still work in 0.2 with a `DeprecationWarning` naming",
              "the new one, for one release (`texgraph/_moved.py`):", "",
              "| old | new |", "|---|---|"]
    lines += [f"| `{old}` | `{new}` |" for old, new in {**_moved.MOVED,
                                                        **_moved.RENAMED}.items()]
    return "\n".join(lines).rstrip("\n") + "\n"


def testing_reference() -> list[str]:
    """The section on ``texgraph.testing`` (the pytest plugin's assertions and types:
    docs/testing.md), its ``__all__`` in order."""
    mod = pdoc.doc.Module(texgraph.testing)
    lines = ["## `texgraph.testing`", ""] + _doc(mod)
    for name in texgraph.testing.__all__:
        d = mod.get(name)
        assert d is not None, name
        qual = f"texgraph.testing.{name}"
        if isinstance(d, pdoc.doc.Class):
            lines += _class(qual, d)
        elif isinstance(d, pdoc.doc.Function):
            lines += _function(qual, d)
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(OUT), help="output file (default: docs/api.md)")
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    args = ap.parse_args(argv)
    text, out = api_reference(), Path(args.out)
    if args.check:
        current = out.read_text() if out.exists() else ""
        print(f"{out} is {'current' if current == text else 'stale: run make docs'}")
        return 0 if current == text else 1
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
