"""The service in a subprocess on a free loopback port, for benchmarks and live tests.

``ServerProcess(workers=2, env={...})`` starts ``uvicorn server.main:app`` (or, with
``cli=True``, ``texgraph serve``) on 127.0.0.1; ``wait_ready(warm=True)`` polls
``/api/health`` until the kernels are warm; ``workers()`` and ``rss()`` inspect the
processes; ``stop()`` terminates them. Nothing here listens beyond the loopback address.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServerProcess:
    def __init__(self, *, workers: int = 1, env: dict[str, str] | None = None,
                 log: Path | None = None, cli: bool = False, workspace: Path | None = None,
                 port: int | None = None):
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = log
        self._workspace = None
        if cli:  # ``workspace``, else its own empty one (texgraph serve's default: ROOT's)
            if workspace is None:
                self._workspace = tempfile.TemporaryDirectory(prefix="texgraph-ws-")
                workspace = Path(self._workspace.name)
            self.workspace = Path(workspace)
            cmd = [sys.executable, "-m", "texgraph.cli", "serve", "--host", "127.0.0.1",
                   "--port", str(self.port), "--workspace", str(self.workspace)]
        else:
            cmd = [sys.executable, "-m", "uvicorn", "server.main:app", "--host", "127.0.0.1",
                   "--port", str(self.port), "--log-level", "warning"]
            if workers > 1:
                cmd += ["--workers", str(workers)]
        full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
        out = log.open("wb") if log is not None else subprocess.DEVNULL
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=out,
                                     stderr=subprocess.STDOUT)

    def _log_tail(self) -> str:
        return self.log.read_text(errors="replace")[-3000:] if self.log else ""

    def wait_ready(self, warm: bool = True, timeout: float = 900.0) -> None:
        """Until /api/health answers (and reports warm kernels, if ``warm``: the service's
        documented readiness signal). ``timeout`` is a ceiling far above a cold-cache compile
        with both cores busy (about 2 minutes), not an estimate of it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited during start-up\n{self._log_tail()}")
            try:
                r = httpx.get(self.url + "/api/health", timeout=2)
                if r.status_code == 200 and (r.json()["warm"] or not warm):
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"the server was not ready after {timeout:g} s\n{self._log_tail()}")

    def workers(self) -> list:
        """uvicorn's live worker processes (not a killed one awaiting its join)."""
        import psutil

        try:
            kids = psutil.Process(self.proc.pid).children()
        except psutil.NoSuchProcess:
            return []
        out = []
        for k in kids:
            try:
                if k.status() != psutil.STATUS_ZOMBIE and "resource_tracker" not in \
                        " ".join(k.cmdline()):
                    out.append(k)
            except psutil.Error:
                continue
        return out

    def rss(self) -> int:
        """Resident bytes of the serving process(es): the parent plus its workers."""
        import psutil

        total = 0
        for p in [psutil.Process(self.proc.pid), *self.workers()]:
            try:
                total += p.memory_info().rss
            except psutil.Error:
                pass
        return total

    def kill(self) -> None:
        """SIGKILL: the process gets no chance to finish anything."""
        self.proc.kill()
        self.proc.wait()

    def stop(self, timeout: float = 20.0) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self._workspace is not None:
            self._workspace.cleanup()
