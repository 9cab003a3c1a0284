"""The service as it runs: uvicorn subprocesses on loopback ports.

* The schemathesis CLI (bench/schemathesis_cli.py, a quick run of ~185 requests) against a
  running uvicorn: no 5xx, no network error, no "internal error" in the server log.
* Bodies of 100 MB are refused with 413 before they are read: with a declared
  Content-Length the answer comes without a single body byte sent; with a chunked body the
  server stops reading a little past its max_body_bytes (the client counts what it could
  send before the answer arrived: a fraction of the 100 MB).
* Every file of the bad-input corpus (tests/data/bad/) gets its expected status and message
  over real HTTP, from a server with the default limits and a texture folder.
* ``uvicorn --workers 2``: one worker is SIGKILLed while 6 clients keep sending renders and
  bakes, retrying on connection errors and 503. No request is lost, uvicorn starts a new
  worker by itself, and the new worker serves requests (its CPU time grows).
"""

from __future__ import annotations

import json
import os
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from server.process import ServerProcess

ROOT = Path(__file__).resolve().parent.parent
BAD = ROOT / "tests" / "data" / "bad"
EXAMPLES = ROOT / "examples"
pytestmark = pytest.mark.xdist_group("live-server")


def uvicorn_server(log: Path, env: dict[str, str], workers: int = 1) -> ServerProcess:
    """uvicorn on a free loopback port, one kernel thread per process."""
    return ServerProcess(workers=workers, env={"TEXGRAPH_THREADS": "1", **env}, log=log)


@pytest.fixture(scope="module")
def live(tmp_path_factory, textures):
    """One uvicorn worker with the default limits (16 MiB bodies) and a texture folder."""
    log = tmp_path_factory.mktemp("log") / "server.log"
    server = uvicorn_server(log, {"TEXGRAPH_WARMUP": "0", "TEXGRAPH_TEXTURES": str(textures)})
    try:
        server.wait_ready(warm=False)
        yield server
    finally:
        server.stop()
    assert "internal error on" not in log.read_text()


# -- schemathesis CLI ------------------------------------------------------------------------
def test_schemathesis_cli_against_running_server():
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "schemathesis_cli.py"),
                           "--max-examples", "60", "--phases", "examples,fuzzing",
                           "--min-requests", "100", "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["server_errors"] == 0, summary
    assert summary["network_errors"] == 0 and summary["internal_error_log_lines"] == 0
    assert summary["exit_code"] == 0, summary["tail"]
    assert summary["requests"] >= 100, summary
    assert int(summary["statuses"].get("200", 0)) > 0  # generated graphs were evaluated
    assert done.returncode == 0


# -- 100 MB bodies ---------------------------------------------------------------------------
HUNDRED_MB = 100 << 20
LIMIT = 16 << 20  # the default max_body_bytes


def _connect(server: ServerProcess) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 16)
    return s


def _response(s: socket.socket) -> tuple[int, dict]:
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = s.recv(65536)
        assert chunk, f"connection closed without an answer: {data!r}"
        data += chunk
    head, _, rest = data.partition(b"\r\n\r\n")
    status = int(head.split(b" ")[1])
    headers = dict(line.split(b": ", 1) for line in head.split(b"\r\n")[1:])
    length = int(headers.get(b"content-length", b"0"))
    while len(rest) < length:
        chunk = s.recv(65536)
        if not chunk:
            break
        rest += chunk
    return status, json.loads(rest[:length])


def test_100mb_declared_body_refused_before_any_byte_is_sent(live):
    with _connect(live) as s:
        s.sendall(b"POST /api/bake HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                  b"Content-Type: application/json\r\n"
                  + f"Content-Length: {HUNDRED_MB}\r\n\r\n".encode())
        status, body = _response(s)  # no body byte sent: the answer cannot wait for it
    assert status == 413
    (p,) = body["problems"]
    assert p["field"] == "body" and "max_body_bytes" in p["message"]
    assert str(HUNDRED_MB) in p["message"]


def test_100mb_chunked_body_refused_while_streaming(live):
    chunk = b"[" * (64 << 10)
    frame = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    sent = 0
    with _connect(live) as s:
        s.sendall(b"POST /api/render HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                  b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
        while sent < HUNDRED_MB:
            readable, _, _ = select.select([s], [], [], 0)
            if readable:
                break  # the server answered
            try:
                s.sendall(frame)
            except (BrokenPipeError, ConnectionResetError):
                break
            sent += len(chunk)
        status, body = _response(s)
    assert status == 413
    (p,) = body["problems"]
    assert p["field"] == "body" and "at least" in p["message"] and "max_body_bytes" in \
        p["message"]
    print(f"\nchunked 100 MB body: refused after {sent} bytes were sent")
    assert LIMIT <= sent < HUNDRED_MB // 3, sent  # read just past the limit, then refused


# -- the corpus over HTTP --------------------------------------------------------------------
def test_corpus_over_http(live):
    manifest = json.loads((BAD / "expected.json").read_text())
    with httpx.Client(base_url=live.url, timeout=60) as client:
        for name, exp in sorted(manifest.items()):
            r = client.post(exp["endpoint"], content=(BAD / name).read_bytes(),
                            headers={"content-type": "application/json"})
            assert r.status_code == exp["status"], (name, r.status_code, r.text[:300])
            assert exp["contains"] in r.text or exp["contains"] in json.dumps(
                r.json(), ensure_ascii=False), (name, r.text[:300])


# -- killing a worker under load ---------------------------------------------------------------
def _requests():
    """(endpoint, body) requests: renders, bakes and one-param edits of the examples."""
    graphs = {p.stem: json.loads(p.read_text()) for p in sorted(EXAMPLES.glob("*.json"))}
    out = []
    rng = random.Random(7)
    for k in range(400):
        name = rng.choice(sorted(graphs))
        g = json.loads(json.dumps(graphs[name]))
        if k % 3 == 2:  # an edit: the first float param of the first node, nudged
            nid = next(iter(g["nodes"]))
            for key, v in g["nodes"][nid].get("params", {}).items():
                if isinstance(v, float) and key not in ("octaves",):
                    g["nodes"][nid]["params"][key] = v * (1 + 1e-4 * k)
                    break
        endpoint = "/api/render" if k % 2 else "/api/bake"
        out.append((endpoint, {"graph": g, "width": 48, "height": 48}))
    return out


class Clients:
    """N threads sending requests until told to stop; a request is retried (new
    connection, short backoff) on transport errors and 503, up to 30 times."""

    def __init__(self, url: str, n: int):
        self.url, self.n = url, n
        self.reqs = _requests()
        self.ok = 0
        self.retries = 0
        self.failures: list[str] = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._loop, args=(i,)) for i in range(n)]

    def _send(self, endpoint: str, body: dict) -> None:
        for attempt in range(30):
            try:
                r = httpx.post(self.url + endpoint, json=body, timeout=60,
                               headers={"Connection": "close"})
                if r.status_code == 200:
                    with self.lock:
                        self.ok += 1
                    return
                if r.status_code != 503:
                    with self.lock:
                        self.failures.append(f"{endpoint}: {r.status_code} {r.text[:200]}")
                    return
            except httpx.TransportError:
                pass
            with self.lock:
                self.retries += 1
            time.sleep(0.05 * (attempt + 1))
        with self.lock:
            self.failures.append(f"{endpoint}: gave up after 30 attempts")

    def _loop(self, i: int) -> None:
        k = i
        while not self.stop.is_set():
            endpoint, body = self.reqs[k % len(self.reqs)]
            self._send(endpoint, body)
            k += self.n

    def __enter__(self):
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=120)


def _wait(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_killing_a_worker_loses_no_retried_request(tmp_path):
    server = uvicorn_server(tmp_path / "server.log", {"TEXGRAPH_MAX_CONCURRENT": "1",
                                               "TEXGRAPH_MAX_QUEUE": "16"}, workers=2)
    try:
        server.wait_ready(warm=True)
        _wait(lambda: len(server.workers()) == 2, 60, "two workers")
        first = {w.pid for w in server.workers()}
        with Clients(server.url, 6) as clients:
            _wait(lambda: clients.ok >= 40, 120, "40 requests before the kill")
            victim = sorted(first)[0]
            os.kill(victim, signal.SIGKILL)
            killed_at = clients.ok
            _wait(lambda: any(w.pid not in first for w in server.workers())
                  and len(server.workers()) == 2, 60, "uvicorn to start a new worker")
            (new,) = [w for w in server.workers() if w.pid not in first]
            _wait(lambda: clients.ok >= killed_at + 20, 120, "requests after the restart")
            cpu0 = sum(new.cpu_times()[:2])
            base = clients.ok
            _wait(lambda: clients.ok >= base + 60, 180, "60 more requests")
            cpu1 = sum(new.cpu_times()[:2])
        assert clients.failures == [], clients.failures[:5]
        assert victim not in {w.pid for w in server.workers()}
        assert cpu1 > cpu0  # the new worker serves requests
        print(f"\nworker kill: {clients.ok} requests ok, {clients.retries} retries, "
              f"{len(clients.failures)} lost")
    finally:
        server.stop()
    log = (tmp_path / "server.log").read_text()
    assert "internal error on" not in log
