"""A real package: build the wheel, install it (not editable) into a new virtualenv, and use
it from a folder that is not a checkout: ``texgraph --version``, ``texgraph render --example``,
and ``texgraph serve`` answering ``/``, the canvas library under ``/node_modules/``,
``/docs``, ``/api/examples`` and a render.

The new virtualenv reaches the already-installed dependencies (numpy, numba, fastapi, ...)
through a ``.pth`` line naming this environment's site-packages, so nothing is downloaded;
its own site-packages comes first, so ``import texgraph`` finds the installed wheel, never
the checkout (asserted).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
import venv
import zipfile
from pathlib import Path

import httpx
import pytest

from server.process import free_port

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.xdist_group("wheel")
# The page's own files ship (pyproject's package-data for texgraph.web), and of its canvas
# library, installed into web/node_modules by `make test` (npm ci), only the runtime files.
PAGE_SUFFIXES = {".html", ".js", ".css", ".svg", ".png", ".ico"}
LIBRARY = "node_modules/@comfyorg/litegraph"
LIBRARY_FILES = [f"{LIBRARY}/{name}" for name in ("dist/litegraph.es.js",
                                                   "dist/css/litegraph.css", "package.json",
                                                   "LICENSE")]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    dist, src = tmp / "dist", tmp / "src"
    # Built from a copy of the sources: setuptools builds in the source folder, and a build/
    # left there by an earlier build would leak removed modules into the wheel.
    junk = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    missing = [name for name in LIBRARY_FILES if not (ROOT / "web" / name).is_file()]
    assert not missing, f"web/{LIBRARY} is not installed: run `make test` (npm ci in web/)"
    for name in ("texgraph", "server", "web", "examples"):
        shutil.copytree(ROOT / name, src / name, ignore=junk)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(dist), str(src)], check=True, cwd=tmp,
                   capture_output=True, timeout=600)
    wheel = next(dist.glob("texgraph-*.whl"))
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True)
    (Path(site.stdout.strip()) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
                    "-q", str(wheel)], check=True, capture_output=True, timeout=600)
    work = tmp / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env.update(TEXGRAPH_CACHE_DIR=str(tmp / "kernel-cache"), TEXGRAPH_THREADS="2")
    return {"wheel": wheel, "bin": env_dir / "bin", "work": work, "env": env}


def _run(installed, *args, timeout=600):
    return subprocess.run([str(installed["bin"] / "texgraph"), *args], cwd=installed["work"],
                          env=installed["env"], capture_output=True, text=True,
                          timeout=timeout)


def test_wheel_holds_every_module_the_examples_and_the_page(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    assert "texgraph/py.typed" in names  # PEP 561: type checkers read texgraph's annotations
    for pkg in ("texgraph", "server"):
        for path in (ROOT / pkg).rglob("*.py"):
            assert path.relative_to(ROOT).as_posix() in names, path
    for path in (ROOT / "examples").rglob("*"):  # the graphs and the bundled meshes
        if path.is_file():
            assert f"texgraph/examples/{path.relative_to(ROOT / 'examples').as_posix()}" \
                in names, path
    for path in (ROOT / "web").iterdir():
        if path.is_file() and path.suffix in PAGE_SUFFIXES:
            assert f"texgraph/web/{path.name}" in names, path
    shipped = {n for n in names if n.startswith("texgraph/web/node_modules/")}
    assert shipped == {f"texgraph/web/{name}" for name in LIBRARY_FILES}


def test_installed_cli_runs_without_a_checkout(installed):
    r = _run(installed, "--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("texgraph ") and installed["env"]["TEXGRAPH_CACHE_DIR"] in \
        r.stdout
    where = subprocess.run([str(installed["bin"] / "python"), "-c",
                            "import texgraph; print(texgraph.__file__)"], capture_output=True,
                           text=True, cwd=installed["work"], env=installed["env"], check=True)
    assert str(ROOT) not in where.stdout and "site-packages" in where.stdout
    r = _run(installed, "render", "--example", "marble", "--size", "16", "-o", "m.png",
             "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["ok"] and (installed["work"] / "m.png").stat().st_size > 0
    assert "site-packages" in summary["graph"]["source"]
    r = _run(installed, "examples", "--json")
    assert {e["name"] for e in json.loads(r.stdout)["examples"]} == \
        {p.stem for p in (ROOT / "examples").glob("*.json")}


def test_installed_service_serves_page_docs_examples_and_renders(installed):
    port = free_port()
    env = dict(installed["env"], TEXGRAPH_WARMUP="0")
    proc = subprocess.Popen([str(installed["bin"] / "texgraph"), "serve", "--port", str(port)],
                            cwd=installed["work"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            assert proc.poll() is None, proc.stdout.read().decode(errors="replace")
            try:
                if httpx.get(url + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, "the installed service did not start"
            time.sleep(0.2)
        page = httpx.get(url + "/")
        assert page.status_code == 200 and "<html" in page.text.lower()
        assert httpx.get(url + "/app.js").status_code == 200
        lib = httpx.get(url + f"/{LIBRARY}/dist/litegraph.es.js")
        assert lib.status_code == 200 and "javascript" in lib.headers["content-type"]
        assert lib.content == (ROOT / "web" / LIBRARY / "dist" / "litegraph.es.js").read_bytes()
        editor = httpx.get(url + "/api/health").json()["editor"]
        assert editor["installed"] is True and editor["canvas_library"].startswith(
            "@comfyorg/litegraph ")
        assert httpx.get(url + "/docs").status_code == 200
        listed = httpx.get(url + "/api/examples").json()["examples"]
        assert {e["name"] for e in listed} == {p.stem for p in (ROOT / "examples").glob("*.json")}
        graph = httpx.get(url + "/api/examples/marble").json()
        r = httpx.post(url + "/api/render", json={"graph": graph, "width": 16, "height": 16},
                       timeout=600)
        assert r.status_code == 200 and r.content[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        proc.terminate()
        proc.wait(timeout=30)
