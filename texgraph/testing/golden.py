"""Golden-file assertions for graph tests: ``assert_bake_matches`` and
``assert_render_matches``.

A golden is a folder, named relative to the folder of the test file that calls the
assertion (``"golden/marble"`` next to ``tests/test_materials.py`` is
``tests/golden/marble/``). It holds, per compared image, ``<name>.npy`` (the float32 values
exactly as baked: what is compared) and ``<name>.png`` (8-bit sRGB, to look at and review in a
diff). A bake's images are named by channel (``diffuse.npy``, ``height.npy``...), a render's
``render.npy`` (linear RGB plus coverage alpha, ``texgraph.render(output="linear")``).

A golden that is missing is a failure that says how to write it: ``pytest --texgraph-update``
(re)writes the goldens of the tests that run, atomically (safe under pytest-xdist). On a
mismatch the assertion fails with the numbers of every image that differs (compare.py: max
abs, RMSE, ΔE*ab, the worst pixel) and writes ``expected.png``, ``actual.png``, ``diff.png``
and ``actual.npy`` per image into ``<artifacts>/<test id>/`` (``--texgraph-artifacts``,
default ``texgraph-failures/`` in pytest's root folder), named in the message and listed at
the end of the pytest run.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import re
import threading
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

import texgraph
from texgraph.core.channels import CHANNELS

from .compare import Comparison, Tolerance, compare, diff_picture, display

MARKER = ".texgraph-failure"  # in every artifacts folder this module writes


@dataclasses.dataclass
class Settings:
    """Set by the pytest plugin from its options (plugin.py); usable without pytest too."""

    update: bool = False
    artifacts: Path = dataclasses.field(default_factory=lambda: Path("texgraph-failures"))
    written: list[str] = dataclasses.field(default_factory=list)  # goldens (re)written


SETTINGS = Settings()
_LOCK = threading.Lock()


class GoldenMismatch(AssertionError):
    """A result differs from its golden beyond the tolerance (or the golden is missing).
    ``comparisons``: every image compared; ``artifacts``: the folder of the pictures."""

    def __init__(self, message: str, comparisons: list[Comparison], artifacts: Path | None):
        super().__init__(message)
        self.comparisons = comparisons
        self.artifacts = artifacts


def caller_folder() -> Path:
    """The folder of the first caller outside this package (the test file)."""
    here = Path(__file__).resolve().parent
    frame = inspect.currentframe()
    while frame is not None:  # (inspect.stack() would read every frame's source lines)
        path = Path(frame.f_code.co_filename).resolve()
        if path.parent != here:
            return path.parent
        frame = frame.f_back
    return Path.cwd()


def golden_folder(golden: str | os.PathLike[str]) -> Path:
    path = Path(golden)
    return path if path.is_absolute() else caller_folder() / path


def _load_graph(graph: Any) -> Any:
    if isinstance(graph, (str, os.PathLike)) and not str(graph).lstrip().startswith("{"):
        near = caller_folder() / graph
        if not Path(graph).is_absolute() and near.is_file():
            return texgraph.load(near)
    return texgraph.load(graph)


def _test_id() -> str:
    current = os.environ.get("PYTEST_CURRENT_TEST", "outside-pytest")
    name = current.rsplit(" (", 1)[0]
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")[:150] or "test"


def _save_png(path: Path, pixels: np.ndarray) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    Image.fromarray(pixels).save(tmp, format="PNG")
    os.replace(tmp, path)


def _save_npy(path: Path, values: np.ndarray) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "wb") as f:
        np.save(f, np.ascontiguousarray(values, np.float32))
    os.replace(tmp, path)


def write_golden(folder: Path, images: Mapping[str, tuple[np.ndarray, str]]) -> list[Path]:
    """Write ``<name>.npy`` and ``<name>.png`` for each (values, kind) of ``images``."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, (values, kind) in images.items():
        _save_npy(folder / f"{name}.npy", values)
        _save_png(folder / f"{name}.png", display(values, kind))
        out.append(folder / f"{name}.npy")
    with _LOCK:
        SETTINGS.written.extend(str(p) for p in out)
    return out


def _channel_files(folder: Path) -> set[str]:
    """The bake channels a golden folder holds (``render`` is a render's)."""
    return {p.stem for p in folder.glob("*.npy")} - {"render"} if folder.is_dir() else set()


def check_images(folder: Path, images: Mapping[str, tuple[np.ndarray, str]],
                 tolerance: Tolerance | float | Mapping[str, float] | None, what: str,
                 update: bool | None = None, complete: bool = False) -> list[Comparison]:
    """Compare ``images`` ({name: (values, kind)}) with the golden ``folder`` (written from
    them first when updating); returns the comparisons, raises GoldenMismatch (an
    AssertionError) when any fails or is missing. ``complete``: the images are every
    channel the golden should hold, so a channel file there that the result lacks (the
    graph no longer sets it) fails too, and an update removes it."""
    tol = Tolerance.of(tolerance)
    if SETTINGS.update if update is None else update:
        write_golden(folder, images)  # then compared like any golden (and equal)
        if complete:
            for stale in _channel_files(folder) - set(images):
                for suffix in (".npy", ".png"):
                    (folder / f"{stale}{suffix}").unlink(missing_ok=True)
    extra = sorted(_channel_files(folder) - set(images)) if complete else []
    if extra:
        raise GoldenMismatch(
            f"{what}: the golden {folder} holds {', '.join(extra)}, which the graph no longer "
            "sets. If that is intended, `pytest --texgraph-update` removes them.", [], None)
    missing = [n for n in images if not (folder / f"{n}.npy").is_file()]
    if missing:
        files = ", ".join(str(folder / f"{n}.npy") for n in missing)
        raise GoldenMismatch(
            f"{what}: no golden for {', '.join(missing)} ({files}). Run `pytest "
            "--texgraph-update` to write it from this result, look at the PNG beside it, "
            "and commit both.", [], None)
    goldens = {n: np.load(folder / f"{n}.npy", allow_pickle=False) for n in images}
    comparisons = [compare(name, goldens[name], values, tol, colour=kind == "colour")
                   for name, (values, kind) in images.items()]
    failed = [c for c in comparisons if not c.ok]
    if not failed:
        return comparisons
    where = Path(SETTINGS.artifacts).resolve() / _test_id()
    where.mkdir(parents=True, exist_ok=True)
    (where / MARKER).write_text(what + "\n")
    for c in failed:
        values, kind = images[c.name]
        expected = goldens[c.name]
        sub = where / c.name
        sub.mkdir(exist_ok=True)
        _save_npy(sub / "actual.npy", values)
        _save_png(sub / "actual.png", display(values, kind))
        if expected.shape == np.shape(values):
            _save_png(sub / "expected.png", display(expected, kind))
            _save_png(sub / "diff.png", diff_picture(expected, values))
    lines = [f"{what} differs from the golden {folder}:"]
    lines += ["  " + c.describe() for c in failed]
    lines.append(f"  expected / actual / diff images: {where}")
    lines.append("  (if the change is intended: pytest --texgraph-update, then review and "
                 "commit the goldens)")
    raise GoldenMismatch("\n".join(lines), comparisons, where)


def _kind(channel: str) -> str:
    socket = CHANNELS[channel].socket if channel in CHANNELS else "float"
    return {"color": "colour", "vector": "vector"}.get(socket, "float")


def assert_bake_matches(graph: Any, golden: str | os.PathLike[str], *,
                        size: tuple[int, int] = (256, 256),
                        channels: Iterable[str] | None = None,
                        tolerance: Tolerance | float | Mapping[str, float] | None = None,
                        time: float = 0.0, supersample: int = 1, engine: Any = None,
                        update: bool | None = None) -> list[Comparison]:
    """Bake ``graph`` (a Graph, a path -- relative to the calling test's folder if a file is
    there --, JSON text or a dict) at ``size`` = (width, height) and compare each channel
    (default: every channel the graph sets) with the golden folder ``golden``.

    ``tolerance``: a ``Tolerance``, a number (max abs only) or a mapping of max_abs / rmse /
    delta_e (default: max abs 2e-3 and RMSE 2e-4 in linear values; ΔE unchecked). Returns the
    comparisons; raises GoldenMismatch (an AssertionError) when one fails. With
    ``channels=None`` a channel the golden holds but the graph no longer sets fails too."""
    g = _load_graph(graph)
    w, h = size
    maps = texgraph.bake(g, w, h, time, channels, supersample=supersample, engine=engine)
    images = {ch: (arr, _kind(ch)) for ch, arr in sorted(maps.items())}
    return check_images(golden_folder(golden), images, tolerance,
                        f"bake of {_name(g)} ({w}x{h})", update, complete=channels is None)


def assert_render_matches(graph: Any, golden: str | os.PathLike[str], *, scene: Any = None,
                          size: tuple[int, int] = (256, 256),
                          tolerance: Tolerance | float | Mapping[str, float] | None = None,
                          time: float = 0.0, supersample: int = 1, engine: Any = None,
                          update: bool | None = None) -> Comparison:
    """Render ``graph`` on ``scene`` (default: the lit sphere; a Scene, dict or path) at
    ``size`` and compare the linear RGB + alpha image with ``golden``'s ``render.npy``.
    ΔE*ab is computed on the RGB; ``tolerance`` as for assert_bake_matches."""
    g = _load_graph(graph)
    w, h = size
    image = texgraph.render(g, scene, w, h, time, output="linear", supersample=supersample,
                            engine=engine)
    return check_images(golden_folder(golden), {"render": (image, "colour")}, tolerance,
                        f"render of {_name(g)} ({w}x{h})", update)[0]


def _name(graph: Any) -> str:
    name = graph.raw.get("name") if hasattr(graph, "raw") else None
    return repr(name) if isinstance(name, str) and name else "the graph"
