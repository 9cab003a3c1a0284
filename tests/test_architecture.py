"""Dependencies run one way: the import graph of texgraph/ and server/, read with ``ast``
(every import, those inside functions included), has no cycle; the library never imports the
CLI or the server; the server never imports the CLI; the renderer never imports the graph code
(it sees channel arrays only). The names that changed in 0.2 still work for one release, each
with one DeprecationWarning naming the new one (texgraph/_moved.py)."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import texgraph
from texgraph._moved import MOVED, RENAMED
from texgraph.core.graph import find_cycle  # the graph validator's own cycle finder

ROOT = Path(__file__).resolve().parent.parent
LIBRARY_TOP = ("texgraph.cli", "server")  # what sits on top of the library
GRAPH_CODE = ("texgraph.core.graph", "texgraph.core.engine", "texgraph.nodes", "texgraph.api")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in ("texgraph", "server"):
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _resolve(name: str, modules) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (a package's ``__init__`` only when the
    package itself, not one of its modules, is imported)."""
    modules = _modules()
    edges: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                           for a in node.names]
            for t in targets:
                r = _resolve(t, modules)
                if r and r != mod:
                    edges[mod].add(r)
    return edges


def _under(mod: str, prefixes) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


def test_the_graph_is_read_and_the_checks_can_fail():
    edges = import_graph()
    assert "texgraph.core.engine" in edges["texgraph.api"]  # the walk really sees imports
    assert find_cycle({"a": ["b"], "b": ["c"], "c": ["a"]}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": ["b"], "b": []}) is None


def test_no_import_cycle():
    cycle = find_cycle({m: sorted(deps) for m, deps in import_graph().items()})
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_layers_import_downward_only():
    bad = []
    for mod, deps in import_graph().items():
        for dep in deps:
            if mod.startswith("texgraph") and not _under(mod, ("texgraph.cli",)) \
                    and _under(dep, LIBRARY_TOP):
                bad.append(f"library {mod} imports {dep}")
            if _under(mod, ("server",)) and _under(dep, ("texgraph.cli",)):
                bad.append(f"server {mod} imports the CLI")
            if _under(mod, ("texgraph.renderer",)) and _under(dep, GRAPH_CODE):
                bad.append(f"renderer {mod} imports graph code {dep}")
            if _under(mod, ("texgraph.core",)) and _under(dep, ("texgraph.renderer",
                                                                "texgraph.api")):
                bad.append(f"core {mod} imports {dep}")
    assert bad == []


def test_modules_stay_small():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines())
             for p in _modules().values()}
    assert {k: n for k, n in sizes.items() if n > 420} == {}


def _forget(old: str) -> None:
    """Undo an earlier import of the old name (this process may have made it), so the next
    access is a first one: the alias leaves sys.modules and the parent's attribute."""
    sys.modules.pop(old, None)
    parent, _, child = old.rpartition(".")
    vars(sys.modules[parent]).pop(child, None)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_names_are_the_new_modules_with_one_warning(old):
    new = importlib.import_module(MOVED[old])
    _forget(old)
    with pytest.warns(DeprecationWarning, match=re.escape(f"{old} moved to {MOVED[old]}")) as w:
        module = importlib.import_module(old)
        again = importlib.import_module(old)  # cached, as any module: no second warning
    assert module is new and again is new and sys.modules[old] is new
    assert len(w) == 1 and w[0].filename == __file__  # located at the importing line
    assert new.__spec__.name == MOVED[old] and new.__name__ == MOVED[old]  # not renamed
    if old.count(".") == 1:  # texgraph.graph: the attribute too, warned at the first use
        name = old.split(".")[1]
        for access in (f"m = texgraph.{name}", f"from texgraph import {name} as m"):
            _forget(old)
            scope = {"texgraph": texgraph}
            with pytest.warns(DeprecationWarning, match=re.escape(MOVED[old])) as w:
                exec(compile(access, "old_code.py", "exec"), scope)
                assert scope["m"] is new and getattr(texgraph, name) is new
            assert len(w) == 1 and w[0].filename == "old_code.py", access


def test_renamed_stats_type_is_the_new_one_with_a_warning_per_access():
    for old, new in RENAMED.items():
        name = old.rpartition(".")[2]
        with pytest.warns(DeprecationWarning, match=re.escape(f"{old} is {new}")) as w:
            assert getattr(texgraph, name) is texgraph.Stats
        assert len(w) == 1 and w[0].filename == __file__ and f"use {new}" in str(w[0].message)
        with pytest.warns(DeprecationWarning) as w:
            texgraph.EvalStats  # noqa: B018
            texgraph.EvalStats  # noqa: B018
            exec("from texgraph import EvalStats", {})  # one access: hasattr's probe is silent
        assert len(w) == 3
    _, bake_stats = texgraph.bake({"texgraph": 1, "nodes": {}, "outputs": {}}, 2, 2,
                                  return_stats=True)
    assert type(bake_stats) is texgraph.Stats
    with pytest.raises(TypeError, match="stats.nodes_cached"):
        bake_stats["nodes_cached"]  # the dict access of 0.1 renders


def test_names_that_never_existed_still_fail():
    with pytest.raises(AttributeError, match="has no attribute 'NoSuchName'"):
        texgraph.NoSuchName  # noqa: B018
    with pytest.raises(ModuleNotFoundError, match="texgraph.no_such_module"):
        importlib.import_module("texgraph.no_such_module")


def test_a_fresh_process_shows_the_warning_at_the_old_import(tmp_path):
    script = tmp_path / "old_code.py"
    script.write_text("import texgraph.graph\nimport texgraph.core.graph\n"
                      "assert texgraph.graph is texgraph.core.graph\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    # Python's default filters show a DeprecationWarning raised in __main__: it is there.
    assert r.stderr.count("DeprecationWarning") == 1, r.stderr
    assert f"{script}:1: DeprecationWarning: texgraph.graph moved to texgraph.core.graph" \
        in r.stderr
