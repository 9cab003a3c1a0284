"""The public API is typed: ``mypy --strict`` (configured in pyproject.toml, [tool.mypy]) passes
on the modules that define the names of ``texgraph.__all__``, and those modules are exactly
what it checks, so a new public name cannot escape the check.

mypy runs from this environment in the checkout with a fresh cache folder, so a pass is a cold
check's pass (about 6 s on 2 cores), never a stale cache's.
"""

from __future__ import annotations

import importlib.util
import inspect
import subprocess
import sys
import tomllib
from pathlib import Path

import texgraph

ROOT = Path(__file__).resolve().parent.parent


def _checked_files() -> set[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert config["strict"] is True
    return set(config["files"])


def test_the_check_covers_every_module_defining_a_public_name():
    defining = {"texgraph/__init__.py"}
    for name in texgraph.__all__:
        obj = getattr(texgraph, name)
        module = inspect.getmodule(obj)
        assert module is not None and module.__name__.startswith("texgraph"), name
        defining.add(Path(module.__file__).relative_to(ROOT).as_posix())
    missing = defining - _checked_files()
    assert not missing, f"add to [tool.mypy] files in pyproject.toml: {sorted(missing)}"


def test_mypy_strict_passes_on_the_public_modules(tmp_path):
    # Missing mypy fails here (it is in the dev extra), it never skips.
    assert importlib.util.find_spec("mypy") is not None, \
        "mypy is not installed: pip install -e '.[dev]' (or make test)"
    r = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache")],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"mypy found errors (exit {r.returncode}):\n{r.stdout}{r.stderr}"
    assert "Success: no issues found in" in r.stdout, r.stdout
    # Code using texgraph is checked against these types: a misspelt name is an error (the
    # package's __getattr__ for the deprecated names is hidden from type checkers).
    user = tmp_path / "user_code.py"
    user.write_text("import numpy as np\nimport texgraph\n\n"
                    "ctx = texgraph.points_context(np.zeros((4, 2)), np.zeros((4, 3)))\n"
                    "n: int = ctx.n\nv = texgraph.noise.fbm3(np.zeros((4, 3)), octaves=4.5)\n"
                    "texgraph.bakee\n")
    r = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "cache"),
                        str(user)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert 'user_code.py:7: error: Module has no attribute "bakee"' in r.stdout, r.stdout
    assert "Found 1 error in 1 file" in r.stdout, r.stdout
