"""Meshes in the service (FastAPI TestClient): POST /api/meshes stores an upload by the
sha256 of its bytes (parsed once; the same bytes again are a hit), GET /api/meshes lists the
bundled and the uploaded meshes, and /api/render takes them as scene geometry sources
(``sha256:<hex>``, ``bundled:<name>``, a data: URI, a file name confined to the texture
folder). Every bad mesh or source is a 4xx naming the field, never a 500, and the service
keeps answering.

Oracles: ids are checked against hashlib's sha256 of the bytes sent; triangle counts
against the files the tests write; renders against each other (a box's silhouette is not the
sphere's) with the images decoded by Pillow.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import threading

import numpy as np
import pytest
import trimesh
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from PIL import Image

from server import Settings, create_app
from texgraph.renderer import mesh as meshio
from texgraph.resources import data_dir

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

GRAPH = {"texgraph": 1, "nodes": {"uv": {"type": "uv"},
                                  "ramp": {"type": "color_ramp", "inputs": {"t": "uv.u"}}},
         "outputs": {"diffuse": "ramp"}}
SIZE = 48
BOX_TRIANGLES = 12


def box_obj(half: float = 1.0, extra: str = "") -> bytes:
    """An axis-aligned box, each face mapped to the whole uv square (24 v/vt corners)."""
    lines, faces = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_axis, v_axis = [(1, 2), (2, 0), (0, 1)][axis]
            base = len(lines) // 2
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis], p[u_axis], p[v_axis] = sign * half, du * sign * half, dv * half
                lines += [f"v {p[0]:g} {p[1]:g} {p[2]:g}", f"vt {(du + 1) / 2:g} {(dv + 1) / 2:g}"]
            a, b, c, d = (base + k + 1 for k in range(4))
            faces += [f"f {a}/{a} {b}/{b} {c}/{c}", f"f {a}/{a} {c}/{c} {d}/{d}"]
    return ("\n".join(lines + faces) + "\n" + extra).encode()


def sha(data: bytes) -> str:
    return "sha256:" + hashlib.sha256(data).hexdigest()


def settings(tmp_path, **kw) -> Settings:
    ex = tmp_path / "examples"
    ex.mkdir(exist_ok=True)
    base = dict(examples_dir=ex, warmup=False, max_side=128, max_pixels=128 * 128,
                max_body_bytes=64 << 10, max_mesh_bytes=20_000, max_mesh_triangles=500,
                timeout_s=30.0)
    base.update(kw)
    return Settings(**base)


@pytest.fixture(scope="module")
def textures(tmp_path_factory):
    root = tmp_path_factory.mktemp("assets")
    (root / "box.obj").write_bytes(box_obj(0.5))
    (root / "sub").mkdir()
    (root / "sub" / "box.obj").write_bytes(box_obj(2.0))
    outside = root.parent / "secret.obj"
    outside.write_bytes(box_obj())
    (root / "link.obj").symlink_to(outside)
    (root / "big.obj").write_bytes(box_obj() + b"# padding\n" * 3000)  # > 20 000 bytes
    (root / "notes.txt").write_text("not a mesh")
    return root


@pytest.fixture(scope="module")
def client(tmp_path_factory, textures):
    tmp = tmp_path_factory.mktemp("svc")
    with TestClient(base_url=LOOPBACK, app=create_app(settings(tmp, textures=textures)),
                    raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def bare(tmp_path_factory):
    """A service without a texture folder."""
    with TestClient(base_url=LOOPBACK, app=create_app(settings(tmp_path_factory.mktemp("bare"))),
                    raise_server_exceptions=False) as c:
        yield c


def upload(c, data: bytes, **params):
    headers = params.pop("headers", {})
    return c.post("/api/meshes", content=data, params=params, headers=headers)


def render(c, geometry, **kw):
    body = {"graph": GRAPH, "scene": {"geometry": geometry}, "width": SIZE, "height": SIZE,
            "format": "json", **kw}
    return c.post("/api/render", json=body)


def image(r) -> np.ndarray:
    assert r.status_code == 200, r.text
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(r.json()["image"]))))


def problem(r, status: int, field: str) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert set(body) == {"error", "problems"}, body
    (p,) = [p for p in body["problems"] if p["field"] == field] or [None]
    assert p is not None, body
    return {"error": body["error"], **p}


def alive(c):
    assert c.get("/api/health").status_code == 200
    assert render(c, "sphere").status_code == 200


# -- uploads ---------------------------------------------------------------------------------

def formats() -> dict[str, tuple[bytes, int, bool]]:
    """format -> (bytes, triangles, has uv)."""
    ico = trimesh.creation.icosphere(subdivisions=1)
    return {"obj": (box_obj(), BOX_TRIANGLES, True),
            "glb": (trimesh.creation.box().export(file_type="glb"), 12, False),
            "ply": (ico.export(file_type="ply"), len(ico.faces), False)}


@pytest.mark.parametrize("fmt", ["obj", "glb", "ply"])
def test_upload_answers_the_mesh_by_content_hash(client, fmt, monkeypatch):
    data, triangles, has_uv = formats()[fmt]
    calls = []
    real = meshio.load_mesh_report
    monkeypatch.setattr(meshio, "load_mesh_report",
                        lambda *a, **k: calls.append(a) or real(*a, **k))
    mime = {"obj": "model/obj", "glb": "model/gltf-binary", "ply": "model/ply"}[fmt]
    r = upload(client, data, headers={"content-type": mime})
    assert r.status_code == 200, r.text
    info = r.json()
    assert info["id"] == info["source"] == sha(data)
    assert (info["format"], info["triangles"], info["has_uv"]) == (fmt, triangles, has_uv)
    assert info["bytes"] == len(data) and info["vertices"] >= 3 and not info["cached"]
    assert info["tangents"] == ("mikktspace" if has_uv else "none")
    lo, hi = np.array(info["bounds"])
    assert np.all(lo < hi) and info["radius"] > 0
    assert len(calls) == 1
    # the same bytes again, told another way: the stored mesh, not parsed again
    again = upload(client, data, format=fmt, filename=f"again.{fmt}")
    assert again.status_code == 200 and again.json()["id"] == info["id"]
    assert again.json()["cached"] is True and len(calls) == 1
    listed = client.get("/api/meshes").json()["uploaded"]
    assert info["id"] in [m["id"] for m in listed]


def test_the_format_comes_from_format_then_filename_then_content_type(client):
    data = box_obj(0.7)
    assert upload(client, data, filename="Box.OBJ").json()["format"] == "obj"
    r = upload(client, box_obj(0.72), filename="C:\\models\\box.obj")
    assert r.json()["name"] == "box.obj"  # the base name only
    assert upload(client, data, filename="other.obj").json()["name"] == "Box.OBJ"  # stored
    r = upload(client, data, headers={"content-type": "application/octet-stream"})
    assert problem(r, 422, "format")["message"].startswith("cannot tell the mesh format")
    assert problem(upload(client, data, filename="box.stl"), 422, "filename")
    r = upload(client, data, headers={"content-type": "image/png"})
    assert problem(r, 415, "Content-Type")
    assert problem(upload(client, data, format="stl"), 422, "format")
    # format wins over the filename: OBJ text read as a GLB is refused
    r = upload(client, box_obj(0.71), format="glb", filename="box.obj")
    assert "GLB" in problem(r, 422, "body")["message"]


def test_concurrent_uploads_of_the_same_bytes_agree(client):
    data = box_obj(0.33)
    answers = []

    def send():
        answers.append(upload(client, data, filename="same.obj"))

    threads = [threading.Thread(target=send) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {r.status_code for r in answers} == {200}
    assert {r.json()["id"] for r in answers} == {sha(data)}
    ids = [m["id"] for m in client.get("/api/meshes").json()["uploaded"]]
    assert ids.count(sha(data)) == 1


NAN_OBJ = b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"
BAD = {  # name -> (bytes, query, what the message says)
    "empty": (b"", {"format": "obj"}, "empty"),
    "no triangles": (b"v 0 0 0\nv 1 0 0\n", {"format": "obj"}, "no triangles"),
    "nan vertex": (NAN_OBJ, {"filename": "nan.obj"}, "nan"),
    "index out of range": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", {"format": "obj"},
                           "out of range"),
    "binary obj": (b"v 0 0 0\0\xff\xfe", {"format": "obj"}, "not a text obj"),
    "png as glb": (b"\x89PNG\r\n\x1a\n" + b"\0" * 40, {"filename": "x.glb"}, "not a valid glb"),
    "junk gltf": (b"{not json", {"format": "gltf"}, "not a valid gltf"),
    "junk ply": (b"solid x\nfacet normal 0 0 1\n", {"format": "ply"}, "not a ply"),
    "gltf with an external buffer": (json.dumps({
        "asset": {"version": "2.0"}, "buffers": [{"uri": "../../etc/passwd",
                                                  "byteLength": 10}]}).encode(),
        {"format": "gltf"}, "must be embedded"),
    "degenerate only": (b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", {"format": "obj"},
                        "degenerate"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_meshes_are_refused_naming_the_body_and_the_file(client, name):
    data, query, what = BAD[name]
    r = upload(client, data, **query)
    p = problem(r, 422, "body")
    assert what in p["message"].lower(), p
    assert repr(query.get("filename", f"upload.{query.get('format')}")) in p["message"]
    assert "data:" not in p["message"]  # the file is named, not a data: URI
    assert sha(data) not in [m["id"] for m in client.get("/api/meshes").json()["uploaded"]]
    alive(client)


def test_limits_are_413_naming_them(client):
    big = box_obj() + b"# padding\n" * 3000
    assert len(big) > 20_000
    assert "max_mesh_bytes" in problem(upload(client, big, format="obj"), 413, "body")["message"]

    def chunks():  # no Content-Length: refused while streaming
        for _ in range(30):
            yield b"# padding padding padding\n" * 40

    r = client.post("/api/meshes", content=chunks(), params={"format": "obj"})
    assert "max_mesh_bytes" in problem(r, 413, "body")["message"]
    text = ["v 0 0 0"] + [f"v {i + 1} {i % 7} 0" for i in range(600)]
    text += [f"f 1 {i + 2} {i + 3}" for i in range(501)]
    many = "\n".join(text).encode()
    assert len(many) < 20_000
    p = problem(upload(client, many, format="obj"), 413, "body")
    assert "max_mesh_triangles = 500" in p["message"]
    alive(client)


def test_the_store_is_an_lru_bounded_in_bytes(tmp_path):
    one = box_obj(0.4)
    with TestClient(base_url=LOOPBACK,
                    app=create_app(settings(tmp_path)), raise_server_exceptions=False) as c:
        first = upload(c, one, format="obj").json()
        store = c.app.state.meshes
        entry = store._items[first["id"].removeprefix("sha256:")].nbytes
    limited = settings(tmp_path, mesh_store_bytes=int(entry * 1.5))
    with TestClient(base_url=LOOPBACK, app=create_app(limited), raise_server_exceptions=False) as c:
        a, b = box_obj(0.4), box_obj(0.45)
        assert upload(c, a, format="obj").status_code == 200
        assert upload(c, b, format="obj").status_code == 200
        assert [m["id"] for m in c.get("/api/meshes").json()["uploaded"]] == [sha(b)]
        p = problem(render(c, {"type": "mesh", "source": sha(a)}), 422, "scene.geometry.source")
        assert p["error"] == "unknown mesh" and "POST /api/meshes" in p["message"]
        again = upload(c, a, format="obj").json()
        assert again["id"] == sha(a) and again["cached"] is False
        assert render(c, {"type": "mesh", "source": sha(a)}).status_code == 200
    tiny = settings(tmp_path, mesh_store_bytes=100)
    with TestClient(base_url=LOOPBACK, app=create_app(tiny), raise_server_exceptions=False) as c:
        assert "mesh_store_bytes" in problem(upload(c, one, format="obj"), 413, "body")["message"]


# -- rendering -------------------------------------------------------------------------------

def coverage(img: np.ndarray) -> np.ndarray:
    return img[..., 3] > 127


def test_render_an_upload_bundled_meshes_and_files(client):
    sphere = image(render(client, "sphere"))
    data = box_obj(0.9)
    mesh_id = upload(client, data, filename="box.obj").json()["id"]
    box = image(render(client, {"type": "mesh", "source": mesh_id}))
    assert np.mean(coverage(box) != coverage(sphere)) > 0.05  # a square, not a disc
    assert np.array_equal(image(render(client, {"type": "mesh", "source": mesh_id})), box)
    # another option than the stored defaults: parsed from the kept bytes, then stored
    turned = image(render(client, {"type": "mesh", "source": mesh_id, "rotation": [30, 40, 0],
                                   "normalize": False}))
    assert not np.array_equal(turned, box)
    bundled = {m["id"]: m for m in client.get("/api/meshes").json()["bundled"]}
    names = sorted(p.stem for p in (data_dir("examples") / "meshes").glob("*.obj"))
    assert sorted(bundled) == [f"bundled:{n}" for n in names] and names
    shots = {}
    for source, info in bundled.items():  # shipped files: the service's limits do not apply
        assert info["triangles"] > 500 and info["has_uv"] and info["format"] == "obj"
        shots[source] = image(render(client, {"type": "mesh", "source": source}))
        assert np.mean(np.any(shots[source] != sphere, axis=-1)) > 0.05
    assert len({s.tobytes() for s in shots.values()}) == len(shots)
    in_folder = image(render(client, {"type": "mesh", "source": "box.obj"}))
    assert np.mean(coverage(in_folder) != coverage(sphere)) > 0.05
    uri = "data:model/obj;base64," + base64.b64encode(data).decode()
    assert np.array_equal(image(render(client, {"type": "mesh", "source": uri})), box)


def test_loader_repairs_reach_the_upload_and_every_render(client):
    data = box_obj(0.8, extra="v 5 5 5\nv 6 5 5\nv 7 5 5\nf 25/1 26/2 27/3\n")  # one degenerate
    info = upload(client, data, filename="flawed.obj").json()
    assert info["triangles"] == BOX_TRIANGLES
    (warning,) = info["warnings"]
    assert "degenerate" in warning and "'flawed.obj'" in warning
    for _ in range(2):
        r = render(client, {"type": "mesh", "source": info["id"]})
        assert warning in r.json()["stats"]["warnings"]
        assert r.headers["X-Texgraph-Warnings"] == str(len(r.json()["stats"]["warnings"]))


def test_unknown_and_malformed_ids(client):
    unknown = "sha256:" + hashlib.sha256(b"never uploaded").hexdigest()
    p = problem(render(client, {"type": "mesh", "source": unknown}), 422, "scene.geometry.source")
    assert p["error"] == "unknown mesh"
    assert "upload it again with POST /api/meshes" in p["message"]
    for bad in ("sha256:xyz", "sha256:" + "A" * 64, "sha256:" + "0" * 65):
        p = problem(render(client, {"type": "mesh", "source": bad}), 422, "scene.geometry.source")
        assert "not a mesh id" in p["message"]
    p = problem(render(client, {"type": "mesh", "source": "bundled:teapot"}), 422,
                "scene.geometry.source")
    assert "bundled:shader_ball" in p["message"]
    alive(client)


@pytest.mark.parametrize("name", ["../x.obj", "../secret.obj", "/etc/passwd", "~/x.obj",
                                  "C:/x.obj", "sub\\box.obj", "box\x00.obj", "link.obj",
                                  "missing.obj", "sub/../../secret.obj"])
def test_file_names_stay_in_the_texture_folder(client, name):
    p = problem(render(client, {"type": "mesh", "source": name}), 422, "scene.geometry.source")
    assert "refused" in p["message"] or "no mesh named" in p["message"]
    alive(client)


def test_file_names_in_the_folder(client):
    assert render(client, {"type": "mesh", "source": "sub/box.obj"}).status_code == 200
    p = problem(render(client, {"type": "mesh", "source": "big.obj"}), 413,
                "scene.geometry.source")
    assert "max_mesh_bytes" in p["message"]
    p = problem(render(client, {"type": "mesh", "source": "notes.txt"}), 422,
                "scene.geometry.source")
    assert "unsupported format" in p["message"]


def test_without_a_texture_folder_file_names_are_refused(bare):
    p = problem(render(bare, {"type": "mesh", "source": "box.obj"}), 422,
                "scene.geometry.source")
    assert "no texture folder" in p["message"] and "POST /api/meshes" in p["message"]
    assert render(bare, {"type": "mesh", "source": "bundled:rounded_cube"}).status_code == 200


def test_data_uri_meshes_are_limited(client):
    big = box_obj() + b"#" * 30_000
    uri = "data:model/obj;base64," + base64.b64encode(big).decode()
    body = {"graph": GRAPH, "scene": {"geometry": {"type": "mesh", "source": uri}},
            "width": SIZE, "height": SIZE}
    assert len(json.dumps(body)) < 64 << 10  # under the body limit, over the mesh limit
    r = client.post("/api/render", json=body)
    assert "max_mesh_bytes" in problem(r, 413, "scene.geometry.source")["message"]
    bad = "data:model/obj;base64," + base64.b64encode(NAN_OBJ).decode()
    p = problem(render(client, {"type": "mesh", "source": bad}), 422, "scene.geometry.source")
    assert "nan" in p["message"].lower()
    alive(client)


def test_the_limits_and_endpoints_are_published(client):
    limits = client.get("/api/health").json()["limits"]
    assert limits["max_mesh_bytes"] == 20_000 and limits["max_mesh_triangles"] == 500
    assert "mesh_store_bytes" in limits
    paths = client.get("/openapi.json").json()["paths"]
    assert set(paths["/api/meshes"]) == {"get", "post"}
