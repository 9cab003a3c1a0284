"""texgraph's pytest plugin (entry point ``pytest11``: loaded wherever texgraph is installed).

Options:

* ``--texgraph-update``: the golden assertions (golden.py) write their goldens from this
  run's results instead of comparing; the files written are listed at the end.
* ``--texgraph-artifacts DIR``: where mismatches put their expected / actual / diff images
  (default ``texgraph-failures/`` in pytest's root folder); listed at the end.
* ``--texgraph-validate PATH ...``: validate every ``*.json`` graph file under these files
  or folders, one test item per file; with no test paths given, only these run. Files named
  ``*.texgraph.json`` are collected as such items wherever pytest collects.

Fixture: ``texgraph_engine``, a fresh ``RecordingEngine`` per test (its own cache; the Stats
of every evaluation in ``.stats``, the last in ``.last``). Works under pytest-xdist: each
worker compares and writes on its own, and the controller reports what all of them wrote.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import texgraph
from texgraph.core.context import EvalContext
from texgraph.core.engine import Engine
from texgraph.core.graph import Graph
from texgraph.core.stats import Stats

from .golden import MARKER, SETTINGS

_STASH = pytest.StashKey[float]()  # when this session started (artifacts newer are its own)


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("texgraph", "texgraph graph tests")
    group.addoption("--texgraph-update", action="store_true", default=False,
                    help="(re)write the golden files of the golden assertions that run")
    group.addoption("--texgraph-artifacts", metavar="DIR", default=None,
                    help="folder for the expected / actual / diff images of mismatches "
                         "(default: texgraph-failures/ in the root folder)")
    group.addoption("--texgraph-validate", metavar="PATH", nargs="+", default=[],
                    help="validate every *.json graph file under these files or folders")


def _validate_roots(config: pytest.Config) -> list[Path]:
    return [Path(p).resolve() for p in config.getoption("texgraph_validate")]


def pytest_configure(config: pytest.Config) -> None:
    SETTINGS.update = bool(config.getoption("texgraph_update"))
    folder = config.getoption("texgraph_artifacts")
    SETTINGS.artifacts = Path(folder) if folder else config.rootpath / "texgraph-failures"
    SETTINGS.written.clear()
    config.stash[_STASH] = time.time()
    roots = config.getoption("texgraph_validate")
    if roots:
        for r in roots:
            if not Path(r).exists():
                raise pytest.UsageError(f"--texgraph-validate: {r} does not exist")
        explicit = config.args_source == pytest.Config.ArgsSource.ARGS
        args = list(config.args) if explicit else []
        config.args[:] = args + [r for r in roots if r not in args]


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.suffix != ".json":
        return None
    roots = _validate_roots(parent.config)
    path = file_path.resolve()
    wanted = file_path.name.endswith(".texgraph.json") or any(
        path == r or r in path.parents for r in roots)
    return GraphFile.from_parent(parent, path=file_path) if wanted else None


class GraphFile(pytest.File):
    def collect(self) -> Iterator[pytest.Item]:
        yield GraphItem.from_parent(self, name="validate")


class GraphInvalid(Exception):
    def __init__(self, lines: list[str]):
        super().__init__("\n".join(lines))
        self.lines = lines


class GraphItem(pytest.Item):
    """One graph file: it loads and validates (texgraph.load), or fails with every problem,
    each naming its node and field."""

    def runtest(self) -> None:
        try:
            texgraph.load(self.path)
        except texgraph.GraphError as e:
            raise GraphInvalid([str(p) for p in e.problems]) from None

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> Any:
        if isinstance(excinfo.value, GraphInvalid):
            lines = excinfo.value.lines
            return (f"{self.path}: {len(lines)} problem{'s' if len(lines) > 1 else ''}\n"
                    + "\n".join(f"  {line}" for line in lines))
        return super().repr_failure(excinfo)

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, 0, f"texgraph graph {self.path.name}"


class RecordingEngine(Engine):
    """A texgraph Engine (its own cache) that records the Stats of every evaluation:
    ``.stats`` (oldest first) and ``.last``."""

    def __init__(self, cache_bytes: int = 256 << 20):
        super().__init__(cache_bytes=cache_bytes)
        self.stats: list[Stats] = []

    def evaluate(self, graph: Graph, ctx: EvalContext, channels: Iterable[str] | None = None
                 ) -> tuple[dict[str, np.ndarray], Stats]:
        out, stats = super().evaluate(graph, ctx, channels)
        self.stats.append(stats)
        return out, stats

    @property
    def last(self) -> Stats | None:
        return self.stats[-1] if self.stats else None


@pytest.fixture
def texgraph_engine() -> RecordingEngine:
    """A fresh texgraph engine for this test (own cache); pass it as ``engine=`` to
    texgraph.bake / render / evaluate or the golden assertions; ``.stats`` / ``.last`` hold
    the Stats of its evaluations."""
    return RecordingEngine()


def pytest_sessionstart(session: pytest.Session) -> None:
    if not hasattr(session.config, "workerinput"):  # the controller, or no xdist
        session.config.stash[_STASH] = time.time()


def pytest_sessionfinish(session: pytest.Session) -> None:
    out = getattr(session.config, "workeroutput", None)
    if out is not None:  # an xdist worker: hand the controller what it wrote
        out["texgraph_written"] = list(SETTINGS.written)


@pytest.hookimpl(optionalhook=True)  # an xdist hook: unknown without xdist
def pytest_testnodedown(node: Any, error: Any) -> None:
    SETTINGS.written.extend(node.workeroutput.get("texgraph_written", []))


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int,
                            config: pytest.Config) -> None:
    if SETTINGS.written:
        terminalreporter.section("texgraph goldens written")
        for p in sorted(set(SETTINGS.written)):
            terminalreporter.write_line(p)
    root = Path(SETTINGS.artifacts)
    start = config.stash.get(_STASH, 0.0)
    if root.is_dir():
        fresh = sorted(m.parent for m in root.glob(f"*/{MARKER}") if m.stat().st_mtime >= start)
        if fresh:
            terminalreporter.section("texgraph mismatches: expected / actual / diff images")
            for folder in fresh:
                terminalreporter.write_line(str(folder))
