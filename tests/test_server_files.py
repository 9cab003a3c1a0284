"""The workspace's file API (issue 18 section 1; server/workspace.py, routers/files.py):
versions by ETag, 409 on a conflicting save (two editors of one file never overwrite each
other silently), 428 without a version, create-only saves, rename, delete, the bytes kept
exactly as saved (layout, unknown fields, a graph that no longer validates), a catalogue of
path attacks all refused with 4xx, symlinks out of the folder refused, and saves that a
SIGKILL leaves old or new, never truncated."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

from server.errors import ApiError
from server.main import create_app
from server.settings import Settings
from server.workspace import Workspace, check_name

ROOT = Path(__file__).resolve().parent.parent
GRAPH = {"texgraph": 1, "nodes": {"c": {"type": "constant", "params": {"value": 0.5}}},
         "outputs": {"diffuse": "c"}, "layout": {"c": [120, 40]}, "x-editor": {"zoom": 1.5}}


@pytest.fixture
def ws(tmp_path):
    root = tmp_path / "ws"
    root.mkdir()
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(
            warmup=False, workspace=root, max_body_bytes=4096)),
            raise_server_exceptions=False) as c:
        yield c, root


def put(c, path, doc, **headers):
    return c.put(f"/api/files/{path}", content=json.dumps(doc).encode(),
                 headers={"content-type": "application/json", **headers})


def test_save_read_list_rename_delete(ws):
    c, root = ws
    r = put(c, "walls/brick.json", GRAPH, **{"if-none-match": "*"})
    assert r.status_code == 201 and r.json()["created"]
    tag = r.headers["etag"]
    got = c.get("/api/files/walls/brick.json")
    assert got.status_code == 200 and got.headers["etag"] == tag
    assert got.content == json.dumps(GRAPH).encode()  # the bytes as saved
    assert (root / "walls" / "brick.json").read_bytes() == got.content
    listing = c.get("/api/files").json()
    assert [f["path"] for f in listing["files"]] == ["walls/brick.json"]
    edited = dict(GRAPH, layout={"c": [300, 10]})
    r2 = put(c, "walls/brick.json", edited, **{"if-match": tag})
    assert r2.status_code == 200 and r2.headers["etag"] != tag
    tag2 = r2.headers["etag"]
    r3 = c.patch("/api/files/walls/brick.json", json={"rename_to": "brick2.json"},
                 headers={"if-match": tag2})
    assert r3.status_code == 200 and r3.json()["etag"] == tag2
    assert c.get("/api/files/walls/brick.json").status_code == 404
    assert json.loads(c.get("/api/files/brick2.json").content)["layout"] == {"c": [300, 10]}
    assert c.delete("/api/files/brick2.json", headers={"if-match": tag2}).status_code == 204
    assert c.get("/api/files").json()["files"] == []


def test_two_editors_of_one_file_never_lose_an_edit(ws):
    c, root = ws
    tag = put(c, "g.json", GRAPH).headers["etag"]
    a = dict(GRAPH, layout={"c": [1, 1]})  # both tabs opened version `tag`
    b = dict(GRAPH, layout={"c": [2, 2]})
    ra = put(c, "g.json", a, **{"if-match": tag})
    assert ra.status_code == 200
    rb = put(c, "g.json", b, **{"if-match": tag})
    assert rb.status_code == 409  # B's save over A's newer version: refused
    assert rb.headers["etag"] == ra.headers["etag"]  # the version to reload
    assert rb.json()["problems"][0]["field"] == "If-Match"
    assert json.loads((root / "g.json").read_text())["layout"] == {"c": [1, 1]}  # A's kept
    # B's choices: save as (a new file), or overwrite knowingly (with the current version)
    assert put(c, "g copy.json", b, **{"if-none-match": "*"}).status_code == 201
    assert put(c, "g.json", b, **{"if-match": rb.headers["etag"]}).status_code == 200
    # a save without a version of an existing file is not a blind overwrite
    r = put(c, "g.json", a)
    assert r.status_code == 428 and "If-Match" in r.json()["problems"][0]["message"]
    assert put(c, "g.json", a, **{"if-none-match": "*"}).status_code == 409
    assert c.delete("/api/files/g.json", headers={"if-match": '"stale"'}).status_code == 409
    assert c.delete("/api/files/g.json").status_code == 428
    r = c.patch("/api/files/g.json", json={"rename_to": "g copy.json"},
                headers={"if-match": put(c, "g.json", a, **{
                    "if-match": c.get("/api/files/g.json").headers["etag"]}).headers["etag"]})
    assert r.status_code == 409  # the target exists


def test_a_graph_that_no_longer_validates_is_kept_as_it_is(ws):
    c, root = ws
    broken = {"texgraph": 1, "nodes": {"n": {"type": "no_such_node"}}, "outputs": {}}
    (root / "hand.json").write_text(json.dumps(broken, indent=4))
    raw = (root / "hand.json").read_bytes()
    got = c.get("/api/files/hand.json")
    assert got.status_code == 200 and got.content == raw  # opened, not rewritten
    assert (root / "hand.json").read_bytes() == raw


@pytest.mark.parametrize("body, status", [(b"not json", 422), (b"[1, 2]", 422),
                                          (b'"a string"', 422), (b"{" * 5000, 413)])
def test_bad_bodies(ws, body, status):
    c, root = ws
    r = c.put("/api/files/x.json", content=body, headers={"content-type": "application/json"})
    assert r.status_code == status
    assert not (root / "x.json").exists()


ATTACKS = ["..%2Fescape.json", "%2E%2E/escape.json", "a/%2E%2E/%2E%2E/escape.json",
           "%2Fetc%2Fpasswd.json", "~root.json", "C:%5Cx.json", "a%5C..%5Cx.json",
           "a%00b.json", "nul.json", "CON.json", "com1.json", "lpt9.txt.json", "x.txt",
           ".drafts/x.json", ".hidden.json", "a/.git/config.json", "trailing.json.",
           "sp .json ", "a//b.json", "%2E/a.json", "x" * 300 + ".json",
           "/".join(["d"] * 9) + "/x.json", "bell%07.json", "tab%09.json"]


@pytest.mark.parametrize("name", ATTACKS)
def test_path_attacks_are_refused(ws, name):
    c, root = ws
    before = sorted(p.name for p in root.parent.rglob("*"))
    for r in (c.get(f"/api/files/{name}"), put(c, name, GRAPH),
              c.delete(f"/api/files/{name}", headers={"if-match": "*"}),
              c.patch("/api/files/ok.json", json={"rename_to": name})):
        assert 400 <= r.status_code < 500, (name, r.status_code)
    assert sorted(p.name for p in root.parent.rglob("*")) == before  # nothing written


def test_symlinks_out_are_refused(ws, tmp_path):
    c, root = ws
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.json").write_text('{"secret": 1}')
    os.symlink(outside, root / "link")
    os.symlink(outside / "secret.json", root / "s.json")
    for name in ("link/secret.json", "s.json", "link/new.json"):
        assert c.get(f"/api/files/{name}").status_code == 422
        assert put(c, name, GRAPH).status_code == 422
    assert (outside / "secret.json").read_text() == '{"secret": 1}'
    assert not (outside / "new.json").exists()
    assert c.get("/api/files").json()["files"] == []  # links are not listed


def test_names():
    assert str(check_name("a b/c-d_e.json")) == "a b/c-d_e.json"
    with pytest.raises(ApiError) as e:
        check_name("a/../b.json")
    assert e.value.status == 422 and "'..'" in e.value.problems[0].message


def test_no_workspace_is_404():
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False))) as c:
        assert c.get("/api/files").status_code == 404
        assert put(c, "x.json", GRAPH).status_code == 404


_WRITER = """
import sys
from pathlib import Path
from server.workspace import Workspace, etag_of
ws, name = Workspace(Path(sys.argv[1])), "big.json"
a, b = Path(sys.argv[2]).read_bytes(), Path(sys.argv[3]).read_bytes()
tag = etag_of(ws.read(name)[0])
print("ready", flush=True)
while True:
    for data in (a, b):
        tag = ws.write(name, data, if_match=tag)[0]
"""


def test_a_killed_save_leaves_the_old_or_the_new_file(tmp_path):
    root = tmp_path / "ws"
    root.mkdir()
    big = {"texgraph": 1, "nodes": {f"n{i}": {"type": "constant", "params": {"value": i}}
                                    for i in range(3000)}, "outputs": {}}
    a = json.dumps(big).encode()
    b = json.dumps(dict(big, name="b" * 1000)).encode()
    (tmp_path / "a").write_bytes(a)
    (tmp_path / "b").write_bytes(b)
    Workspace(root).write("big.json", a)
    for i in range(12):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(root), str(tmp_path / "a"),
                                 str(tmp_path / "b")], cwd=ROOT, stdout=subprocess.PIPE,
                                env={**os.environ, "PYTHONPATH": str(ROOT)}, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.05 + 0.037 * i)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        assert (root / "big.json").read_bytes() in (a, b), i
    leftovers = [p.name for p in root.iterdir() if p.name != "big.json"]
    assert all(n.startswith(".") and n.endswith(".tmp") for n in leftovers)
    assert [f["path"] for f in Workspace(root).list()] == ["big.json"]  # not listed
