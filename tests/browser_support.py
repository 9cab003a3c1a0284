"""Shared parts of the browser tests: the service in a subprocess (`texgraph serve` on a
free loopback port, serving the example graphs given) and a Chromium page on it.

Chromium is Debian's (`make test` installs it), driven by Playwright without a browser
download; a missing Chromium or Playwright fails the tests, it never skips them.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from server.process import ServerProcess

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "tests" / "artifacts"
CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class ServiceURL(str):
    """The service's URL; ``.workspace`` is its workspace folder, ``.process`` the
    ServerProcess."""

    workspace: Path
    process: ServerProcess


@contextlib.contextmanager
def service(folder: Path, examples: dict[str, dict] | None = None,
            workspace: Path | None = None, port: int | None = None):
    """The service's URL (a ServiceURL), serving `examples` (name -> graph) or the shipped
    examples, with `workspace` (default: a temporary folder of its own) on `port` (default:
    a free one)."""
    env = {"TEXGRAPH_THREADS": "2"}
    if examples is not None:
        graphs = folder / "examples"
        graphs.mkdir()
        for name, graph in examples.items():
            (graphs / f"{name}.json").write_text(json.dumps(graph))
        env["TEXGRAPH_EXAMPLES_DIR"] = str(graphs)
    log = folder / "serve.log"
    proc = ServerProcess(cli=True, log=log, env=env, workspace=workspace, port=port)
    try:
        # The readiness signal: /api/health reports "warm" once the service's warm-up has
        # compiled (cold numba cache) or loaded the kernels its examples use. The ceiling is
        # far above a cold compile with both cores busy (~2 min); the page's own time-outs
        # then only cover warm work.
        proc.wait_ready(warm=True, timeout=900)
        assert f"{proc.url}/" in log.read_text()  # `texgraph serve` prints the URL
        url = ServiceURL(proc.url)
        url.workspace, url.process = proc.workspace, proc
        yield url
    finally:
        proc.stop(timeout=10)


@contextlib.contextmanager
def browser_page(url: str, viewport=(1440, 920), downloads: bool = False):
    """A page on `url`; `page.errors` collects uncaught page errors."""
    assert CHROMIUM.exists(), "Chromium is missing: apt-get install chromium (make test does)"
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]},
                                      accept_downloads=downloads)
        page = context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.errors = errors  # type: ignore[attr-defined]
        try:
            yield page
        finally:
            browser.close()
