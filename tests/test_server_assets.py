"""The workspace's uploaded assets and the graph thumbnails (issue 18 section 1;
server/assets.py, server/routers/assets.py, server/routers/thumbnails.py): textures and
meshes land in assets/ with the limits of their other ways in (image bytes and pixels, mesh
bytes and triangles, a readable image, a mesh that parses), refusals write nothing, graphs
and scenes name them assets/<name>, graph files may not live there, the same path attacks
as the graph files are refused; a thumbnail is rendered once per version of a file and
size (kept in .thumbs/), and a file that does not validate answers 422 and stays as it is;
temporary files a killed save left are swept at start-up."""

from __future__ import annotations

import io
import json
import os

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from PIL import Image
from test_server_files import ATTACKS
from test_server_meshes import box_obj

from server.main import create_app
from server.settings import Settings
from server.workspace import sweep

LIMITS = dict(max_image_bytes=4096, max_image_pixels=64 * 64, max_mesh_bytes=8192,
              max_mesh_triangles=12)
TEX = {"texgraph": 1, "nodes": {"t": {"type": "image", "params": {"source": "assets/red.png"}}},
       "outputs": {"diffuse": "t"}}


def png(w: int, h: int, rgb=(200, 30, 30)) -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (w, h), rgb).save(buf, "PNG")
    return buf.getvalue()


@pytest.fixture
def ws(tmp_path):
    root = tmp_path / "ws"
    root.mkdir()
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(
            warmup=False, workspace=root, **LIMITS)), raise_server_exceptions=False) as c:
        yield c, root


def up(c, name, data, **headers):
    return c.put(f"/api/assets/{name}", content=data,
                 headers={"content-type": "application/octet-stream", **headers})


def test_textures_and_meshes_land_in_assets_and_are_named_there(ws):
    c, root = ws
    r = up(c, "red.png", png(8, 8), **{"if-none-match": "*"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "assets/red.png" and r.json()["kind"] == "texture"
    assert (root / "assets" / "red.png").read_bytes() == png(8, 8)
    again = up(c, "red.png", png(8, 8), **{"if-none-match": "*"})  # the same bytes: fine
    assert again.status_code == 200 and again.headers["etag"] == r.headers["etag"]
    other = up(c, "red.png", png(8, 8, (0, 0, 255)), **{"if-none-match": "*"})
    assert other.status_code == 409  # another file of that name is never replaced silently
    assert (root / "assets" / "red.png").read_bytes() == png(8, 8)

    mesh = up(c, "shapes/box.obj", box_obj(0.5))
    assert mesh.status_code == 201 and mesh.json()["mesh"]["triangles"] == 12
    listing = c.get("/api/assets").json()["files"]
    assert [(f["name"], f["kind"]) for f in listing] == [("assets/red.png", "texture"),
                                                         ("assets/shapes/box.obj", "mesh")]
    assert c.get("/api/assets/shapes/box.obj").content == box_obj(0.5)

    # a graph names the texture by its workspace path; a scene the mesh
    render = {"graph": TEX, "width": 8, "height": 8, "format": "json",
              "scene": {"geometry": "plane"}}
    r = c.post("/api/bake", json={"graph": TEX, "width": 4, "height": 4, "format": "npy"})
    assert r.status_code == 200, r.text
    baked = np.load(io.BytesIO(r.content))
    assert np.allclose(baked[..., 0], (200 / 255) ** 2.2, atol=0.02)  # sRGB decoded, linear
    assert c.post("/api/render", json=render).status_code == 200
    render["scene"] = {"geometry": {"type": "mesh", "source": "assets/shapes/box.obj"}}
    assert c.post("/api/render", json=render).status_code == 200
    render["scene"]["geometry"]["source"] = mesh.json()["mesh"]["id"]  # or by its id
    assert c.post("/api/render", json=render).status_code == 200

    tag = listing[1]["etag"]
    assert c.delete("/api/assets/shapes/box.obj").status_code == 428
    assert c.delete("/api/assets/shapes/box.obj", headers={"if-match": tag}).status_code == 204
    assert not (root / "assets" / "shapes" / "box.obj").exists()


@pytest.mark.parametrize("name, data, status, words", [
    ("big.png", png(80, 80), 413, "max_image_pixels"),
    ("noise.png", os.urandom(5000), 413, "max_image_bytes"),
    ("fake.png", b"GIF89a not a png", 422, "PNG or JPEG"),
    ("fake.jpg", b"\xff\xd8\xff garbage", 422, "PNG or JPEG"),
    ("many.obj", box_obj(0.5) + b"f 1 2 3\n", 413, "max_mesh_triangles"),
    ("huge.obj", b"v 0 0 0\n" * 2000, 413, "max_mesh_bytes"),
    ("nan.obj", b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", 422, "NaN"),
    ("empty.ply", b"", 422, "empty"),
    ("script.js", b"alert(1)", 422, ".png"),
    ("graph.json", json.dumps(TEX).encode(), 422, ".png"),
])
def test_uploads_keep_the_limits_and_refusals_write_nothing(ws, name, data, status, words):
    c, root = ws
    r = up(c, name, data)
    assert r.status_code == status, r.text
    assert words in r.text
    assert not (root / "assets").exists() or not any((root / "assets").rglob("*"))


def test_graph_files_may_not_live_in_assets(ws):
    c, root = ws
    r = c.put("/api/files/assets/g.json", content=json.dumps(TEX))
    assert r.status_code == 422 and "assets/" in r.text
    up(c, "red.png", png(8, 8))
    assert [f["path"] for f in c.get("/api/files").json()["files"]] == []


@pytest.mark.parametrize("name", [a.replace(".json", ".png") for a in ATTACKS])
def test_asset_path_attacks_are_refused(ws, name):
    c, root = ws
    before = sorted(p.name for p in root.parent.rglob("*"))
    for r in (c.get(f"/api/assets/{name}"), up(c, name, png(4, 4)),
              c.delete(f"/api/assets/{name}", headers={"if-match": "*"})):
        assert 400 <= r.status_code < 500, (name, r.status_code)
    assert sorted(p.name for p in root.parent.rglob("*")) == before


def test_a_symlinked_assets_folder_is_refused(ws, tmp_path):
    c, root = ws
    outside = tmp_path / "outside"
    outside.mkdir()
    (root / "assets").symlink_to(outside, target_is_directory=True)
    assert up(c, "red.png", png(4, 4)).status_code == 422
    assert c.get("/api/assets").json()["files"] == []
    assert list(outside.iterdir()) == []


def test_thumbnails_render_once_per_version(ws):
    c, root = ws
    up(c, "red.png", png(8, 8))
    c.put("/api/files/t.json", content=json.dumps(TEX), headers={"if-none-match": "*"})
    r = c.get("/api/thumbnails/t.json?size=32")
    assert r.status_code == 200 and r.headers["x-texgraph-thumbnail"] == "rendered"
    img = np.asarray(Image.open(io.BytesIO(r.content)))
    assert img.shape == (32, 32, 4)
    centre = img[16, 16, :3].astype(int)
    assert centre[0] > 2 * max(centre[1], centre[2])  # the red texture on the lit sphere
    kept = r.content
    r2 = c.get("/api/thumbnails/t.json?size=32")
    assert r2.headers["x-texgraph-thumbnail"] == "cached" and r2.content == kept
    assert c.get("/api/thumbnails/t.json?size=32",
                 headers={"if-none-match": r.headers["etag"]}).status_code == 304
    assert len(list((root / ".thumbs").glob("*.png"))) == 1
    tag = c.get("/api/files/t.json").headers["etag"]
    blue = dict(TEX, nodes={"t": {"type": "constant", "params": {"color": [0.0, 0.0, 1.0]}}},
                outputs={"diffuse": "t.color"})
    c.put("/api/files/t.json", content=json.dumps(blue), headers={"if-match": tag})
    r3 = c.get("/api/thumbnails/t.json?size=32")  # a new version: rendered again
    assert r3.headers["x-texgraph-thumbnail"] == "rendered" and r3.content != kept
    assert [f["path"] for f in c.get("/api/files").json()["files"]] == ["t.json"]


@pytest.mark.parametrize("text", ['{"texgraph": 1, "nodes": {"a": ,}}',
                                  '{"texgraph": 1, "nodes": {"n": {"type": "nope"}}}'])
def test_a_thumbnail_of_an_invalid_graph_is_422_and_the_file_stays(ws, text):
    c, root = ws
    (root / "bad.json").write_text(text)
    r = c.get("/api/thumbnails/bad.json")
    assert r.status_code == 422 and r.json()["problems"]
    assert (root / "bad.json").read_text() == text
    assert c.get("/api/thumbnails/missing.json").status_code == 404
    assert c.get("/api/thumbnails/bad.json?size=4").status_code == 422  # size 16..256


def test_sweep_removes_only_dead_processes_temporary_files(tmp_path):
    dead = tmp_path / ".big.json.999999999.1.tmp"  # no such pid
    alive = tmp_path / f".big.json.{os.getppid()}.1.tmp"  # a running process's
    other = tmp_path / ".notes.tmp"
    for p in (dead, alive, other):
        p.write_text("x")
    (tmp_path / "sub").mkdir()
    deep = tmp_path / "sub" / ".x.png.999999998.7.tmp"
    deep.write_text("x")
    assert sorted(sweep(tmp_path)) == sorted([dead, deep])
    assert alive.exists() and other.exists()


def test_concurrent_uploads_of_one_name_create_it_once(ws):
    """Eight different files PUT at once as a new assets/race.png: one is created, the others
    are refused with 409 (the check and the write are one step), and the file is the one
    created."""
    from concurrent.futures import ThreadPoolExecutor

    c, root = ws
    files = [png(4, 4, (30 * i, 0, 0)) for i in range(8)]
    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda d: up(c, "race.png", d, **{"if-none-match": "*"}),
                                files))
    statuses = sorted(r.status_code for r in answers)
    assert statuses == [201] + [409] * 7
    (won,) = [d for d, r in zip(files, answers, strict=True) if r.status_code == 201]
    assert (root / "assets" / "race.png").read_bytes() == won
