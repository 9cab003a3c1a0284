"""Who may use the service (issue 18 section 2; server/access.py): Host checks against DNS
rebinding, Origin checks against cross-site requests, CORS only for allowed origins, the
token beyond loopback (header, cookie, ?token=, constant-time compare), and ``texgraph
serve``'s choice of these by bind address -- each refusal with its status and a JSON error
naming the header, the allowed cases passing. A real uvicorn process checks the printed
token URL."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import time

import httpx
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

from server.access import is_loopback, split_host
from server.main import create_app
from server.settings import Settings

GRAPH = {"texgraph": 1, "nodes": {"c": {"type": "constant", "params": {"value": 0.5}}},
         "outputs": {"diffuse": "c"}}
BAKE = {"graph": GRAPH, "width": 4, "height": 4, "format": "json"}


def client(base=LOOPBACK, **settings):
    return TestClient(base_url=base, app=create_app(Settings(warmup=False, **settings)),
                      raise_server_exceptions=False)


def refused(r, status, field):
    assert r.status_code == status, r.text
    body = r.json()
    assert body["problems"][0]["field"] == field
    return body


@pytest.mark.parametrize("name, loop", [
    ("localhost", True), ("LOCALHOST.", True), ("app.localhost", True), ("127.0.0.1", True),
    ("127.8.9.10", True), ("::1", True), ("0.0.0.0", False), ("example.org", False),
    ("localhost.example.org", False), ("10.0.0.1", False), ("", False)])
def test_loopback_names(name, loop):
    assert is_loopback(name) is loop


def test_split_host():
    assert split_host("Example.org:8000") == ("example.org", "8000")
    assert split_host("[::1]:80") == ("::1", "80")
    assert split_host("::1") == ("::1", "")
    assert split_host("localhost") == ("localhost", "")


@pytest.mark.parametrize("base", ["http://127.0.0.1:8000", "http://localhost", "http://[::1]:9"])
def test_loopback_hosts_pass(base):
    with client(base) as c:
        assert c.get("/api/health").status_code == 200
        assert c.post("/api/bake", json=BAKE).status_code == 200


@pytest.mark.parametrize("host", ["evil.example", "testserver", "127.0.0.1.nip.io",
                                  "192.168.1.5:8000", "", "[::1"])
def test_foreign_hosts_are_refused(host):
    with client() as c:
        body = refused(c.get("/api/health", headers={"host": host}), 403, "Host")
        assert "allow-host" in body["problems"][0]["message"]
        refused(c.post("/api/bake", json=BAKE, headers={"host": host}), 403, "Host")
        refused(c.get("/", headers={"host": host}), 403, "Host")  # the page too


def test_allow_host_and_no_check():
    with client("http://studio.lan:8000", allow_hosts=("studio.lan",)) as c:
        assert c.get("/api/health").status_code == 200
    with client("http://anything.example", check_host=False) as c:
        assert c.get("/api/health").status_code == 200


def test_env_lists_are_comma_separated():
    s = Settings.from_env({"TEXGRAPH_ALLOW_HOSTS": "a.lan, b.lan",
                           "TEXGRAPH_ALLOW_ORIGINS": "http://x:1"})
    assert s.allow_hosts == ("a.lan", "b.lan") and s.allow_origins == ("http://x:1",)


@pytest.mark.parametrize("origin", ["http://evil.example", "http://127.0.0.1:9999",
                                    "https://127.0.0.1:8000", "null"])
def test_foreign_origins_cannot_change_state(origin):
    with client("http://127.0.0.1:8000") as c:
        for method in ("post", "put", "delete"):
            r = c.request(method, "/api/bake", json=BAKE, headers={"origin": origin})
            refused(r, 403, "Origin")
        pre = c.options("/api/bake", headers={"origin": origin,
                                              "access-control-request-method": "POST"})
        assert pre.status_code == 403 and "access-control-allow-origin" not in pre.headers
        # reads carry no CORS header for it, so the browser hides the answer from the page
        r = c.get("/api/health", headers={"origin": origin})
        assert r.status_code == 200 and "access-control-allow-origin" not in r.headers


def test_own_origin_and_no_origin_pass():
    with client("http://127.0.0.1:8000") as c:
        assert c.post("/api/bake", json=BAKE,
                      headers={"origin": "http://127.0.0.1:8000"}).status_code == 200
        assert c.post("/api/bake", json=BAKE).status_code == 200  # curl, scripts


def test_allowed_origin_gets_cors():
    with client("http://127.0.0.1:8000", allow_origins=("http://localhost:5173",)) as c:
        h = {"origin": "http://localhost:5173"}
        r = c.post("/api/bake", json=BAKE, headers=h)
        assert r.status_code == 200
        assert r.headers["access-control-allow-origin"] == "http://localhost:5173"
        assert "Origin" in r.headers["vary"]
        pre = c.options("/api/bake", headers={**h, "access-control-request-method": "POST",
                                              "access-control-request-headers": "content-type"})
        assert pre.status_code == 204
        assert pre.headers["access-control-allow-origin"] == "http://localhost:5173"
        assert "POST" in pre.headers["access-control-allow-methods"]


TOKEN = "s3cret-token-value"


def test_token_is_required_everywhere():
    with client(token=TOKEN) as c:
        for path in ("/api/health", "/api/nodes", "/"):
            r = c.get(path)
            refused(r, 401, "token")
            assert r.headers["www-authenticate"].startswith("Bearer")
        refused(c.post("/api/bake", json=BAKE), 401, "token")
        for wrong in ("", "s3cret-token-valuX", TOKEN + "x", TOKEN[:-1]):
            refused(c.get("/api/health", headers={"authorization": f"Bearer {wrong}"}), 401,
                    "token")
        refused(c.get("/api/health", headers={"cookie": "texgraph_token=nope"}), 401, "token")
        refused(c.get("/api/health", headers={"cookie": "\x7f;;=bad"}), 401, "token")


def test_token_ways_in():
    with client(token=TOKEN) as c:
        assert c.get("/api/health", headers={"authorization": f"Bearer {TOKEN}"}).status_code \
            == 200
        assert c.get("/api/health", headers={"x-texgraph-token": TOKEN}).status_code == 200
        r = c.get(f"/api/health?token={TOKEN}")
        assert r.status_code == 200
        cookie = r.headers["set-cookie"]
        assert cookie.startswith(f"texgraph_token={TOKEN}") and "HttpOnly" in cookie
        assert "SameSite=Strict" in cookie
        # the browser keeps the cookie: later requests need nothing else
        assert c.post("/api/bake", json=BAKE).status_code == 200


def test_token_must_be_long_enough():
    with pytest.raises(ValueError):
        Settings(token="short")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _serve(args, env=None):
    port = _free_port()
    ws = tempfile.mkdtemp(prefix="texgraph-ws-")  # not ./texgraph-workspace
    proc = subprocess.Popen([sys.executable, "-m", "texgraph.cli", "serve", "--port",
                             str(port), "--workspace", ws, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TEXGRAPH_WARMUP": "0", **(env or {})})
    line = proc.stdout.readline()
    return proc, port, line


def _wait(url, **kw):
    for _ in range(200):
        try:
            return httpx.get(url, timeout=5, **kw)
        except httpx.TransportError:
            time.sleep(0.1)
    raise AssertionError(f"{url} never answered")


def test_serve_beyond_loopback_prints_a_token_url_and_needs_it():
    proc, port, line = _serve(["--host", "0.0.0.0"])
    try:
        m = re.search(r"\?token=([\w-]+)", line)
        assert m, line
        base = f"http://127.0.0.1:{port}"
        assert _wait(base + "/api/health").status_code == 401
        assert httpx.get(base + "/api/health", headers={
            "authorization": f"Bearer {m.group(1)}"}).status_code == 200
        # no Host check beyond loopback: the token protects (any name reaches it)
        assert httpx.get(base + "/api/health", headers={
            "host": "studio.lan", "x-texgraph-token": m.group(1)}).status_code == 200
    finally:
        proc.terminate()
        proc.wait(10)


def test_serve_no_auth_warns_and_loopback_checks_hosts():
    proc, port, line = _serve(["--host", "0.0.0.0", "--no-auth"],
                              env={"TEXGRAPH_TOKEN": "from-the-environment"})
    try:
        assert "token=" not in line
        base = f"http://127.0.0.1:{port}"
        assert _wait(base + "/api/health").status_code == 200
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "warning: --no-auth" in err
    proc, port, line = _serve(["--host", "127.0.0.1"])
    try:
        assert "token=" not in line
        base = f"http://127.0.0.1:{port}"
        assert _wait(base + "/api/health").status_code == 200
        assert httpx.get(base + "/api/health", headers={"host": "evil.example"}
                         ).status_code == 403
    finally:
        proc.terminate()
        proc.wait(10)


def _operations(workspace) -> list[tuple[str, str]]:
    """(method, path) of every operation the service publishes, path params filled in."""
    app = create_app(Settings(warmup=False, workspace=workspace))
    out = []
    for path, item in app.openapi()["paths"].items():
        filled = re.sub(r"\{[^}]*\}", "x.png" if "assets" in path else "x.json", path)
        out += [(m.upper(), filled) for m in item if m in ("get", "post", "put", "patch",
                                                            "delete")]
    return out


def test_every_operation_needs_the_token_and_a_good_origin(tmp_path):
    ops = _operations(tmp_path)
    paths = {p for _, p in ops}
    assert {"/api/files/x.json", "/api/assets/x.png", "/api/thumbnails/x.json",
            "/api/render", "/api/export", "/api/meshes"} <= paths  # the catalogue is complete
    with client(token=TOKEN, workspace=tmp_path) as c:
        for method, path in ops:
            refused(c.request(method, path, content=b"{}"), 401, "token")
    with client(workspace=tmp_path) as c:
        for method, path in ops:
            if method != "GET":  # state-changing: refused from a foreign page
                r = c.request(method, path, content=b"{}",
                              headers={"origin": "https://evil.example"})
                refused(r, 403, "Origin")
    assert list(tmp_path.iterdir()) == []  # nothing was written
