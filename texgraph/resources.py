"""Files that ship with texgraph: the example graphs and the web editor's static files.

In a source checkout they are the top-level ``examples/`` and ``web/`` folders; an installed
wheel carries them as package data, ``texgraph/examples/`` and ``texgraph/web/`` (mapped by
``[tool.setuptools.package-dir]`` in pyproject.toml). ``data_dir`` finds either, so the CLI
(``texgraph render --example marble``) and the service work without a checkout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

_PACKAGE = Path(__file__).resolve().parent
NAMES = ("examples", "web")


def data_dir(name: str) -> Path:
    """The folder of shipped files ``name`` (one of NAMES): the package's copy when
    installed, else the checkout's top-level folder."""
    if name not in NAMES:
        raise ValueError(f"unknown data folder {name!r}; one of {', '.join(NAMES)}")
    installed = _PACKAGE / name
    return installed if installed.is_dir() else _PACKAGE.parent / name


def example_graphs(folder: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """name (file stem) -> graph data for every valid ``*.json`` in ``folder`` (default:
    the shipped examples), sorted by name. Files that do not parse or validate are left out
    (a broken example is not served)."""
    from texgraph.core.errors import GraphError
    from texgraph.core.graph import parse_json, validate

    folder = Path(folder) if folder is not None else data_dir("examples")
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            data = parse_json(path.read_bytes())
            validate(data)
        except (GraphError, OSError, ValueError):
            continue
        out[path.stem] = data
    return out


def example_path(name: str) -> Path:
    """The file of the shipped example ``name``; ValueError listing the names if unknown."""
    path = data_dir("examples") / f"{name}.json"
    if path.suffix == ".json" and path.is_file() and "/" not in name and "\\" not in name:
        return path
    names = ", ".join(sorted(p.stem for p in data_dir("examples").glob("*.json")))
    raise ValueError(f"no example named {name!r}; the examples are: {names}")
