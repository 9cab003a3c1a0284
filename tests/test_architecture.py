"""Dependencies run one way: the import graph of texgraph/ and server/, read with ``ast``
(every import, those inside functions included), has no cycle; the library never imports the
CLI or the server; the server never imports the CLI; the renderer never imports the graph code
(it sees channel arrays only). Old module names fail with a pointer to the new ones."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import texgraph
from texgraph._moved import MOVED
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


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_names_point_to_the_new_ones(old):
    with pytest.raises(ImportError, match=f"{old} moved to {MOVED[old]}"):
        importlib.import_module(old)
    importlib.import_module(MOVED[old])
    if old.count(".") == 1:
        with pytest.raises(AttributeError, match=MOVED[old]):
            getattr(texgraph, old.split(".")[1])


def test_renamed_stats_type_points_to_the_new_name():
    with pytest.raises(AttributeError, match="texgraph.Stats"):
        texgraph.EvalStats  # noqa: B018
    _, bake_stats = texgraph.bake({"texgraph": 1, "nodes": {}, "outputs": {}}, 2, 2,
                                  return_stats=True)
    assert type(bake_stats) is texgraph.Stats
    with pytest.raises(TypeError, match="stats.nodes_cached"):
        bake_stats["nodes_cached"]  # the dict access of 0.1 renders
