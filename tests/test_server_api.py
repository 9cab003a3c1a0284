"""HTTP API of the service (FastAPI TestClient): every endpoint, every class of refusal.

Refusals are checked for their status code AND for naming where the problem is (node id,
field) and which limit was hit. Pixel values are checked against independent oracles: the
sRGB transfer function from IEC 61966-2-1 and the bake grid convention
v = 1 - (row + 0.5) / H, decoded with Pillow rather than texgraph's own codec.
"""

from __future__ import annotations

import base64
import io
import json
import threading
import time

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from PIL import Image

from server import Settings, create_app
from texgraph import api
from texgraph.core.schema import graph_json_schema
from texgraph.core.spec import REGISTRY
from texgraph.resources import data_dir

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

RAMP = {"texgraph": 1, "name": "Ramp test", "description": "a uv ramp",
        "nodes": {"uv": {"type": "uv"},
                  "ramp": {"type": "color_ramp", "inputs": {"t": "uv.u"}},
                  "k": {"type": "constant", "params": {"value": 0.5,
                                                       "color": [0.2, 0.4, 0.9]}}},
        "outputs": {"diffuse": "ramp", "height": "uv.v", "specular": "k.color"}}


def srgb8(lin: float) -> int:
    """IEC 61966-2-1 encoding of a linear value, as an 8-bit code (the oracle)."""
    s = 12.92 * lin if lin <= 0.0031308 else 1.055 * lin ** (1 / 2.4) - 0.055
    return int(round(min(max(s, 0.0), 1.0) * 255))


def settings(tmp_path, **kw) -> Settings:
    ex = tmp_path / "examples"
    ex.mkdir(exist_ok=True)
    (ex / "ramp.json").write_text(json.dumps(RAMP))
    (ex / "broken.json").write_text('{"texgraph": 1, "nodes": {"a": {"type": "nope"}}}')
    base = dict(examples_dir=ex, warmup=False, max_side=300, max_pixels=256 * 256,
                max_nodes=32, max_depth=8, max_octaves=8, max_image_bytes=4096,
                max_image_pixels=64 * 64, max_work=10**7, max_body_bytes=64 << 10,
                timeout_s=20.0)
    base.update(kw)
    return Settings(**base)


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("svc")
    with TestClient(base_url=LOOPBACK,
                    app=create_app(settings(tmp)), raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def textures(tmp_path_factory):
    root = tmp_path_factory.mktemp("textures")
    Image.new("RGB", (4, 4), (255, 0, 0)).save(root / "red.png")
    Image.new("RGB", (80, 80), (0, 0, 255)).save(root / "big.png")  # 6400 px > 64 * 64
    outside = root.parent / "secret.png"
    Image.new("RGB", (2, 2)).save(outside)
    (root / "link.png").symlink_to(outside)
    (root / "notes.txt").write_text("not an image")
    return root


def problems(r) -> list[dict]:
    body = r.json()
    assert set(body) == {"error", "problems"}, body
    for p in body["problems"]:
        assert set(p) == {"node", "field", "message", "text"}
    return body["problems"]


def image_graph(source: str) -> dict:
    return {"texgraph": 1, "nodes": {"tex": {"type": "image", "params": {"source": source}}},
            "outputs": {"diffuse": "tex"}}


def png_uri(w: int, h: int) -> str:
    buf = io.BytesIO()
    Image.new("RGB", (w, h), (10, 200, 30)).save(buf, "PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


# --------------------------------------------------------------------------- registry

def test_nodes_lists_every_registered_type_with_param_metadata(client):
    r = client.get("/api/nodes")
    assert r.status_code == 200
    body = r.json()
    listed = {n["type"]: n for n in body["nodes"]}
    assert set(listed) == set(REGISTRY)
    for name, spec in REGISTRY.items():
        node = listed[name]
        assert [i["name"] for i in node["inputs"]] == [i.name for i in spec.inputs]
        assert [o["type"] for o in node["outputs"]] == [o.socket for o in spec.outputs]
        for p, ps in zip(node["params"], spec.params, strict=True):
            assert (p["name"], p["kind"], p["doc"]) == (ps.name, ps.kind, ps.doc)
            assert p.get("min") == ps.min and p.get("max") == ps.max
            assert p.get("unit", "") == ps.unit
    assert {c["name"] for c in body["channels"]} >= {"diffuse", "specular", "height", "normal"}


def test_schema_is_the_graph_json_schema(client):
    r = client.get("/api/schema")
    assert r.status_code == 200
    assert r.json() == json.loads(json.dumps(graph_json_schema()))


def test_openapi_publishes_request_models_and_docs_page(client):
    spec = client.get("/openapi.json").json()
    assert {"/api/nodes", "/api/schema", "/api/examples", "/api/examples/{name}", "/api/bake",
            "/api/render", "/api/health"} <= set(spec["paths"])
    body = spec["paths"]["/api/bake"]["post"]["requestBody"]["content"]["application/json"]
    assert body["schema"]["$ref"] == "#/components/schemas/BakeRequest"
    schemas = spec["components"]["schemas"]
    assert schemas["BakeRequest"]["properties"]["graph"]["allOf"][0]["$ref"].endswith("TexGraph")
    assert "TexGraph" in schemas and "RenderRequest" in schemas and "Scene" in schemas
    assert client.get("/docs").status_code == 200


# --------------------------------------------------------------------------- examples

def test_examples_list_titles_and_skip_invalid_files(client):
    r = client.get("/api/examples")
    assert r.status_code == 200
    assert r.json()["examples"] == [{"name": "ramp", "title": "Ramp test",
                                     "description": "a uv ramp"}]
    assert client.get("/api/examples/ramp").json() == RAMP


def test_unknown_example_is_404_naming_the_choices(client):
    r = client.get("/api/examples/nothing")
    assert r.status_code == 404
    (p,) = problems(r)
    assert p["field"] == "name" and "nothing" in p["message"] and "ramp" in p["message"]


def test_shipped_examples_served_valid_and_bake():
    """Every examples/*.json of the repository is listed, satisfies the published schema
    (GET /api/examples/{name} declares it) and bakes through the API."""
    import jsonschema

    files = sorted(p.stem for p in data_dir("examples").glob("*.json"))
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False))) as c:
        listed = [e["name"] for e in c.get("/api/examples").json()["examples"]]
        assert listed == files
        validator = jsonschema.Draft202012Validator(c.get("/api/schema").json())
        for name in listed:
            graph = c.get(f"/api/examples/{name}").json()
            assert list(validator.iter_errors(graph)) == [], name
            r = c.post("/api/bake", json={"graph": graph, "width": 8, "height": 8})
            assert r.status_code == 200 and r.json()["channels"], name


def test_warmup_runs_in_the_background(tmp_path, monkeypatch):
    from server import work

    release, seen = threading.Event(), []

    def slow_run(self, graphs):
        seen.append(len(graphs))
        release.wait(10)
        self.done.set()

    monkeypatch.setattr(work.Warmup, "_run", slow_run)
    with TestClient(base_url=LOOPBACK, app=create_app(settings(tmp_path, warmup=True))) as c:
        assert c.get("/api/health").json()["warm"] is False  # started, not waited for
        assert c.post("/api/bake", json={"graph": RAMP, "width": 4, "height": 4}
                      ).status_code == 200
        release.set()
        deadline = time.monotonic() + 10
        while not c.get("/api/health").json()["warm"] and time.monotonic() < deadline:
            time.sleep(0.01)
        assert c.get("/api/health").json()["warm"] is True
    assert seen == [1]  # the one valid example of the test folder


# --------------------------------------------------------------------------- bake

def test_bake_json_channels_match_oracles(client):
    r = client.post("/api/bake", json={"graph": RAMP, "width": 16, "height": 8})
    assert r.status_code == 200
    body = r.json()
    assert set(body["channels"]) == {"diffuse", "height", "specular"}
    spec = body["channels"]["specular"]
    assert (spec["encoding"], spec["bits"]) == ("srgb", 8)
    im = np.asarray(Image.open(io.BytesIO(base64.b64decode(spec["png"]))).convert("RGB"))
    assert im.shape == (8, 16, 3)
    assert tuple(im[3, 5]) == (srgb8(0.2), srgb8(0.4), srgb8(0.9))
    h = body["channels"]["height"]
    assert (h["encoding"], h["bits"]) == ("linear", 16)
    codes = np.asarray(Image.open(io.BytesIO(base64.b64decode(h["png"]))), np.float64)
    v = h["offset"] + codes / 65535.0 * h["scale"]
    rows = 1.0 - (np.arange(8) + 0.5) / 8
    np.testing.assert_allclose(v, np.repeat(rows[:, None], 16, axis=1), atol=2e-5)
    assert body["stats"]["nodes_evaluated"] + body["stats"]["nodes_cached"] >= 3


def test_bake_npy_and_png_formats(client):
    r = client.post("/api/bake", json={"graph": RAMP, "width": 4, "height": 3,
                                       "channels": ["diffuse"], "format": "npy"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-npy"
    arr = np.load(io.BytesIO(r.content), allow_pickle=False)
    assert arr.dtype == np.float32 and arr.shape == (3, 4, 3)
    u = (np.arange(4) + 0.5) / 4  # default ramp: black -> white over u, linear
    np.testing.assert_allclose(arr[:, :, 1], np.tile(u, (3, 1)), atol=1e-6)
    r = client.post("/api/bake", json={"graph": RAMP, "width": 4, "height": 3,
                                       "channels": ["diffuse"], "format": "png"})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.headers["x-texgraph-encoding"] == "srgb"
    im = np.asarray(Image.open(io.BytesIO(r.content)).convert("RGB"))
    assert [int(c) for c in im[0, :, 0]] == [srgb8(x) for x in u]


def test_one_param_edit_reevaluates_only_that_node(client):
    graph = {"texgraph": 1,
             "nodes": {"uv": {"type": "uv"},
                       "k": {"type": "constant", "params": {"value": 2.0}},
                       "m": {"type": "math", "params": {"op": "multiply"},
                             "inputs": {"a": "uv.u", "b": "k.value"}},
                       "tint": {"type": "constant", "params": {"color": [0.1, 0.2, 0.3]}}},
             "outputs": {"height": "m", "diffuse": "tint.color"}}
    req = {"graph": graph, "width": 24, "height": 24}
    first = client.post("/api/bake", json=req).json()["stats"]
    assert first["nodes_cached"] + first["nodes_evaluated"] == 4
    again = client.post("/api/bake", json=req).json()["stats"]
    assert (again["nodes_evaluated"], again["nodes_cached"]) == (0, 4)
    graph["nodes"]["tint"]["params"]["color"] = [0.5, 0.2, 0.3]
    edited = client.post("/api/bake", json=req).json()["stats"]
    assert (edited["nodes_evaluated"], edited["nodes_cached"]) == (1, 3)
    graph["nodes"]["k"]["params"]["value"] = 3.0  # k and its downstream m
    edited = client.post("/api/bake", json=req).json()["stats"]
    assert (edited["nodes_evaluated"], edited["nodes_cached"]) == (2, 2)


# --------------------------------------------------------------------------- render

def test_render_png_and_json(client):
    r = client.post("/api/render", json={"graph": RAMP, "width": 48, "height": 32})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    im = np.asarray(Image.open(io.BytesIO(r.content)))
    assert im.shape == (32, 48, 4)
    assert im[16, 24, 3] == 255 and im[0, 0, 3] == 0  # sphere at the centre, not the corner
    r = client.post("/api/render", json={"graph": RAMP, "width": 48, "height": 32,
                                         "format": "json", "scene": {"geometry": "plane"}})
    assert r.status_code == 200
    body = r.json()
    png = np.asarray(Image.open(io.BytesIO(base64.b64decode(body["image"]))))
    assert png.shape == (32, 48, 4)
    st = body["stats"]
    assert 0 < st["points_shaded"] <= 48 * 32
    assert {"nodes_evaluated", "nodes_cached", "queue_seconds"} <= set(st)


INERT = {"texgraph": 1, "nodes": {"p": {"type": "perlin", "params": {"speed": 1}}},
         "outputs": {"height": "p"}}
INERT_TEXT = "node 'p': params.speed: speed = 1 has no effect unless dims is '4d' (dims is '3d')"


@pytest.mark.parametrize("endpoint", ["/api/bake", "/api/render"])
def test_graph_warnings_reach_the_client(client, endpoint):
    """A set param without effect: named (node, field) in the JSON answer's warnings, as
    text in stats.warnings, counted in X-Texgraph-Warnings (image answers too)."""
    req = {"graph": INERT, "width": 16, "height": 16, "time": 1.0}
    for _ in range(2):  # the second answer comes from the cache: still warned
        r = client.post(endpoint, json={**req, "format": "json"})
        assert r.status_code == 200
        body = r.json()
        assert body["warnings"] == [{"node": "p", "field": "params.speed", "text": INERT_TEXT,
                                     "message": INERT_TEXT.split("params.speed: ", 1)[1]}]
        assert body["stats"]["warnings"] == [INERT_TEXT]
        assert r.headers["x-texgraph-warnings"] == "1"
    fmt = {"format": "png", "channels": ["height"]} if endpoint == "/api/bake" else {}
    r = client.post(endpoint, json={**req, **fmt})
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert r.headers["x-texgraph-warnings"] == "1"
    clean = {**INERT, "nodes": {"p": {"type": "perlin", "params": {"speed": 1, "dims": "4d"}}}}
    r = client.post(endpoint, json={**req, "graph": clean, "format": "json"})
    assert r.json()["warnings"] == [] and r.json()["stats"]["warnings"] == []
    assert r.headers["x-texgraph-warnings"] == "0"


def test_nodes_publish_when_params_have_an_effect(client):
    listed = {n["type"]: n for n in client.get("/api/nodes").json()["nodes"]}
    speed = next(p for p in listed["perlin"]["params"] if p["name"] == "speed")
    assert speed["active_if"] == [{"param": "dims", "op": "==", "value": "4d"}]
    for name, spec in REGISTRY.items():
        for p, ps in zip(listed[name]["params"], spec.params, strict=True):
            assert len(p.get("active_if", [])) == len(ps.active_if)


def test_render_repeats_from_cache(client):
    req = {"graph": RAMP, "width": 40, "height": 40, "format": "json"}
    client.post("/api/render", json=req)
    st = client.post("/api/render", json=req).json()["stats"]
    assert st["nodes_evaluated"] == 0 and st["nodes_cached"] > 0


def test_concurrent_requests_match_serial_results(client):
    reqs = [{"graph": RAMP, "width": 32 + 8 * k, "height": 32, "time": 0.0} for k in range(4)]
    serial = [client.post("/api/render", json=q).content for q in reqs]
    results: list = [None] * 8

    def worker(i):
        results[i] = client.post("/api/render", json=reqs[i % 4])

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, r in enumerate(results):
        assert r.status_code == 200
        a = np.asarray(Image.open(io.BytesIO(r.content)))
        b = np.asarray(Image.open(io.BytesIO(serial[i % 4])))
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- health / web

def test_health(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok" and body["warm"] is True and body["textures"] is False
    assert body["limits"]["max_side"] == 300 and body["cache"]["max_bytes"] > 0


def test_web_index_served(client):
    r = client.get("/")
    assert r.status_code == 200 and "<html" in r.text.lower()
    assert client.get("/app.js").status_code == 200


def test_web_serves_the_canvas_library_and_health_reports_it(client, tmp_path):
    # `make test` installs it into web/node_modules (npm ci, from web/package-lock.json).
    pinned = json.loads((data_dir("web") / "package.json").read_text())["dependencies"]
    editor = client.get("/api/health").json()["editor"]
    assert editor["installed"] is True, editor
    assert editor["canvas_library"] == f"@comfyorg/litegraph {pinned['@comfyorg/litegraph']}"
    r = client.get("/node_modules/@comfyorg/litegraph/dist/litegraph.es.js")
    assert r.status_code == 200 and "javascript" in r.headers["content-type"]
    (tmp_path / "index.html").write_text("<html></html>")
    with TestClient(base_url=LOOPBACK, app=create_app(settings(tmp_path, web_dir=tmp_path))) as c:
        editor = c.get("/api/health").json()["editor"]
    assert editor["installed"] is False and "make run" in editor["message"]
    assert editor["canvas_library"] == "@comfyorg/litegraph"


# --------------------------------------------------------------------------- bad JSON

@pytest.mark.parametrize("body, needle", [
    (b'{"graph": ', "malformed JSON"),
    (b'{"graph": {}, "width": NaN}', "NaN"),
    (b'{"graph": {}, "width": Infinity}', "Infinity"),
    (b'{"graph": {}, "graph": {}}', "duplicate key 'graph'"),
    (b'{"graph": {}, "width": 1' + b"0" * 5000 + b"}", "digits"),
    (b"", "empty"),
    (b'{"graph": ' + b"[" * 5000 + b"]" * 5000 + b"}", "nested too deeply"),
])
def test_malformed_json_is_400(client, body, needle):
    for path in ("/api/bake", "/api/render"):
        r = client.post(path, content=body, headers={"content-type": "application/json"})
        assert r.status_code == 400, r.text
        (p,) = problems(r)
        assert p["field"] == "body" and needle in p["message"]


@pytest.mark.parametrize("req, field", [
    ({"graph": RAMP, "width": "wide"}, "width"),
    ({"graph": RAMP, "width": 0}, "width"),
    ({"graph": RAMP, "height": 2.5}, "height"),
    ({"graph": 5}, "graph"),
    ({"graph": RAMP, "time": 1e7}, "time"),
    ({"graph": RAMP, "channels": ["diffuse", "sparkle"]}, "channels[1]"),
    ({"graph": RAMP, "format": "gif"}, "format"),
    ({"graph": RAMP, "colour": 1}, "colour"),
    ({"width": 8}, "graph"),
])
def test_wrong_types_are_422_naming_the_field(client, req, field):
    r = client.post("/api/bake", content=json.dumps(req))
    assert r.status_code == 422, r.text
    assert field in [p["field"] for p in problems(r)]


def test_top_level_json_must_be_object(client):
    r = client.post("/api/render", content=b"[1, 2]")
    assert r.status_code == 422 and problems(r)[0]["field"] == "body"


# --------------------------------------------------------------------------- bad graphs

def _graph(nodes: dict, outputs: dict) -> dict:
    return {"texgraph": 1, "nodes": nodes, "outputs": outputs}


@pytest.mark.parametrize("graph, node, field, needle", [
    (_graph({"n1": {"type": "perlinn"}}, {}), "n1", "type", "unknown node type"),
    (_graph({"a": {"type": "math", "inputs": {"a": "b"}},
             "b": {"type": "math", "inputs": {"a": "a"}}}, {"height": "a"}),
     None, "inputs", "cycle"),
    (_graph({"m": {"type": "math", "inputs": {"a": "ghost.value"}}}, {"height": "m"}),
     "m", "inputs.a", "no node 'ghost'"),
    ('{"texgraph": 1, "nodes": {"k": {"type": "constant", "params": {"value": 1e400}}}}',
     "k", "params.value", "finite"),
    (_graph({"k": {"type": "constant", "params": {"valu": 1}}}, {}), "k", "params.valu",
     "unknown param"),
    (_graph({"r": {"type": "color_ramp", "params": {"interpolation": "cubic"}}}, {}),
     "r", "params.interpolation", "expected one of"),
    ({"nodes": {}}, None, "graph.texgraph", "format version"),
    (_graph({}, {"glow": 1.0}), None, "graph.outputs.glow", "unknown channel"),
])
def test_invalid_graphs_are_422_naming_node_and_field(client, graph, node, field, needle):
    text = graph if isinstance(graph, str) else json.dumps(graph)  # str: raw JSON text
    for path in ("/api/bake", "/api/render"):
        r = client.post(path, content=f'{{"graph": {text}, "width": 8, "height": 8}}')
        assert r.status_code == 422, r.text
        ps = problems(r)
        hit = [p for p in ps if p["field"] == field and needle in p["message"]]
        assert hit, ps
        if node is not None:
            assert hit[0]["node"] == node and repr(node) in hit[0]["text"]
        else:
            assert hit[0]["node"] in (None, "a", "b")


def test_evaluation_error_names_the_node_and_param(client):
    r = client.post("/api/bake", json={"graph": image_graph(""), "width": 8, "height": 8})
    assert r.status_code == 422
    (p,) = problems(r)
    assert (p["node"], p["field"]) == ("tex", "params.source") and "source" in p["message"]
    assert p["text"].startswith("node 'tex': params.source: the image node needs a 'source'")


def test_invalid_scene_is_422_naming_the_scene_field(client):
    r = client.post("/api/render", json={"graph": RAMP, "width": 8, "height": 8, "scene": {
        "lights": [{"type": "point", "intensity": -1}], "exposure": 999}})
    assert r.status_code == 422
    fields = {p["field"] for p in problems(r)}
    assert "scene.lights[0].intensity[0]" in fields and "scene.exposure" in fields
    r = client.post("/api/render", json={"graph": RAMP, "width": 8, "height": 8,
                                         "scene": {"geometry": "teapot"}})
    assert r.status_code == 422 and problems(r)[0]["field"].startswith("scene.geometry")


# --------------------------------------------------------------------------- image sources

@pytest.mark.parametrize("source", ["/etc/passwd", "../secret.png", "red.png",
                                    "file:///etc/passwd"])
def test_file_names_refused_without_texture_folder(client, source):
    r = client.post("/api/bake", json={"graph": image_graph(source), "width": 8, "height": 8})
    assert r.status_code == 422
    (p,) = problems(r)
    assert (p["node"], p["field"]) == ("tex", "params.source") and "texture folder" in \
        p["message"]


def test_embedded_image_accepted(client):
    r = client.post("/api/bake", json={"graph": image_graph(png_uri(4, 4)), "width": 4,
                                       "height": 4, "channels": ["diffuse"], "format": "npy"})
    assert r.status_code == 200
    arr = np.load(io.BytesIO(r.content))
    srgb = np.array([10, 200, 30]) / 255.0  # the IEC 61966-2-1 decoding, as an oracle
    lin = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(arr[2, 2], lin, atol=2e-3)


def test_embedded_image_limits(client):
    r = client.post("/api/bake", json={"graph": image_graph(png_uri(80, 80)), "width": 8,
                                       "height": 8})
    assert r.status_code == 413
    (p,) = problems(r)
    assert p["node"] == "tex" and "max_image_pixels" in p["message"]
    noise = np.random.default_rng(1).integers(0, 255, (48, 48, 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(noise).save(buf, "PNG")  # > 4096 bytes, incompressible
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    r = client.post("/api/bake", json={"graph": image_graph(uri), "width": 8, "height": 8})
    assert r.status_code == 413 and "max_image_bytes" in problems(r)[0]["message"]
    for bad in ("data:image/png;base64,@@@@", "data:text/html;base64,AAAA",
                "data:image/png,plain"):
        r = client.post("/api/bake", json={"graph": image_graph(bad), "width": 8, "height": 8})
        assert r.status_code == 422 and problems(r)[0]["node"] == "tex"


def test_texture_folder_names(tmp_path, textures):
    app = create_app(settings(tmp_path, textures=textures))
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as c:
        def bake(source):
            return c.post("/api/bake", json={"graph": image_graph(source), "width": 4,
                                             "height": 4, "format": "npy",
                                             "channels": ["diffuse"]})

        r = bake("red.png")
        assert r.status_code == 200
        np.testing.assert_allclose(np.load(io.BytesIO(r.content))[1, 1], [1, 0, 0], atol=1e-6)
        for escape in ("../secret.png", "/etc/passwd", "link.png", "sub/../../secret.png",
                       "..\\secret.png", "~/x.png", "C:/x.png"):
            r = bake(escape)
            assert r.status_code == 422, escape
            (p,) = problems(r)
            assert (p["node"], p["field"]) == ("tex", "params.source")
            assert "may not leave" in p["message"], escape
        r = bake("missing.png")
        assert r.status_code == 422 and "no texture named" in problems(r)[0]["message"]
        assert bake("notes.txt").status_code == 422
        r = bake("big.png")
        assert r.status_code == 413 and "max_image_pixels" in problems(r)[0]["message"]
        r = c.post("/api/render", json={"graph": RAMP, "width": 8, "height": 8, "scene": {
            "environment": {
                "type": "latlong", "image": "../secret.png"}}})
        assert r.status_code == 422
        assert problems(r)[0]["field"] == "scene.environment.image"


# --------------------------------------------------------------------------- limits

def test_body_size_limit_from_header_and_stream(client):
    big = json.dumps({"graph": RAMP, "pad": "x" * (70 << 10)}).encode()
    r = client.post("/api/bake", content=big)
    assert r.status_code == 413
    assert "max_body_bytes" in problems(r)[0]["message"]

    def chunks():  # no Content-Length: the streamed size is checked
        for i in range(0, len(big), 8192):
            yield big[i:i + 8192]

    r = client.post("/api/render", content=chunks())
    assert r.status_code == 413 and "max_body_bytes" in problems(r)[0]["message"]


@pytest.mark.parametrize("w, h, field, limit", [(301, 8, "width", "max_side"),
                                                (8, 301, "height", "max_side"),
                                                (300, 256, "width", "max_pixels")])
def test_size_limits(client, w, h, field, limit):
    for path in ("/api/bake", "/api/render"):
        r = client.post(path, json={"graph": RAMP, "width": w, "height": h})
        assert r.status_code == 422
        (p,) = problems(r)
        assert p["field"] == field and limit in p["message"]


def test_node_count_and_depth_limits(client):
    many = _graph({f"k{i}": {"type": "constant"} for i in range(33)}, {})
    r = client.post("/api/bake", json={"graph": many, "width": 8, "height": 8})
    assert r.status_code == 422 and "max_nodes" in problems(r)[0]["message"]
    chain = {"n0": {"type": "uv"}}
    for i in range(1, 9):
        chain[f"n{i}"] = {"type": "math", "inputs": {"a": f"n{i - 1}"}}
    r = client.post("/api/bake", json={"graph": _graph(chain, {"height": "n8"})})
    assert r.status_code == 422
    (p,) = problems(r)
    assert p["node"] == "n8" and "max_depth" in p["message"] and "9" in p["message"]
    del chain["n8"]
    r = client.post("/api/bake", json={"graph": _graph(chain, {"height": "n7"}),
                                       "width": 8, "height": 8})
    assert r.status_code == 200  # a chain of exactly max_depth nodes is fine


def test_octaves_limit(client):
    octave_nodes = [s for s in REGISTRY.values() if s.param("octaves") is not None]
    assert octave_nodes, "the registry has fractal nodes with an octaves param"
    spec = octave_nodes[0]
    hi = spec.param("octaves").max
    assert hi is None or hi > 8, "the test settings' max_octaves (8) must be below the registry"
    g = _graph({"fbm": {"type": spec.type, "params": {"octaves": 9}}}, {"height": "fbm"})
    r = client.post("/api/bake", json={"graph": g, "width": 8, "height": 8})
    assert r.status_code == 422
    (p,) = problems(r)
    assert (p["node"], p["field"]) == ("fbm", "params.octaves") and "max_octaves" in \
        p["message"]


def test_work_budget(client, tmp_path):
    nodes = {"uv": {"type": "uv"}}
    for i in range(7):
        nodes[f"m{i}"] = {"type": "math", "inputs": {"a": "uv.u", "b": float(i)}}
    layers = [{"input": f"m{i}"} for i in range(7)]
    nodes["mix"] = {"type": "layers", "params": {"layers": layers}}
    g = _graph(nodes, {"diffuse": "mix"})
    ok = client.post("/api/bake", json={"graph": g, "width": 64, "height": 64})
    assert ok.status_code == 200
    tiny = create_app(settings(tmp_path, max_work=64 * 64 * 8))  # 9 nodes needed
    with TestClient(base_url=LOOPBACK, app=tiny, raise_server_exceptions=False) as c:
        r = c.post("/api/bake", json={"graph": g, "width": 64, "height": 64})
        assert r.status_code == 422
        (p,) = problems(r)
        assert p["field"] == "work" and "max_work" in p["message"]


# --------------------------------------------------------------------------- time budget

def test_time_budget_504_and_busy_503(tmp_path, monkeypatch):
    release = threading.Event()
    real_bake = api.bake

    def slow_bake(*a, **kw):
        release.wait(5.0)
        return real_bake(*a, **kw)

    monkeypatch.setattr(api, "bake", slow_bake)
    app = create_app(settings(tmp_path, timeout_s=0.3, max_concurrent=1, max_queue=0))
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as c:
        req = {"graph": RAMP, "width": 8, "height": 8}
        t0 = time.perf_counter()
        r = c.post("/api/bake", json=req)
        assert r.status_code == 504 and "timeout_s" in problems(r)[0]["message"]
        assert time.perf_counter() - t0 < 4.0  # answered, not left hanging
        # the overrunning job still holds the only worker: the next request is refused
        r = c.post("/api/bake", json=req)
        assert r.status_code == 503 and "max_concurrent" in problems(r)[0]["message"]
        assert r.headers["retry-after"]
        release.set()
        deadline = time.monotonic() + 5
        while app.state.service.pool.pending and time.monotonic() < deadline:
            time.sleep(0.01)
        assert c.post("/api/bake", json=req).status_code == 200


# --------------------------------------------------------------------------- routing

def test_unknown_routes_and_methods_are_json(client):
    r = client.get("/api/nothing")
    assert r.status_code == 404 and problems(r) == []
    r = client.get("/api/bake")
    assert r.status_code == 405 and "POST" in r.headers["allow"]
    assert r.json()["error"]


def test_settings_from_env_names_the_variable(tmp_path):
    s = Settings.from_env({"TEXGRAPH_MAX_SIDE": "512", "TEXGRAPH_WARMUP": "0",
                           "TEXGRAPH_TEXTURES": str(tmp_path)})
    assert s.max_side == 512 and s.warmup is False and s.textures == tmp_path.resolve()
    with pytest.raises(ValueError, match="TEXGRAPH_MAX_SIDE"):
        Settings.from_env({"TEXGRAPH_MAX_SIDE": "huge"})
    with pytest.raises(ValueError, match="does not exist"):
        Settings.from_env({}, textures=str(tmp_path / "nope"))


def test_memory_estimate_refuses_wide_graphs_before_work():
    from server.main import create_app
    from server.settings import Settings

    app = create_app(Settings(max_memory=64 << 20, warmup=False))
    nodes = {f"c{k}": {"type": "constant", "params": {"value": k}} for k in range(40)}
    nodes["sum"] = {"type": "layers", "params": {"layers": [
        {"input": f"c{k}.color", "mode": "add", "opacity": 0.01} for k in range(40)]}}
    body = {"graph": {"texgraph": 1, "nodes": nodes, "outputs": {"diffuse": "sum"}},
            "width": 512, "height": 512, "format": "json"}
    with TestClient(base_url=LOOPBACK, app=app) as client:
        r = client.post("/api/bake", json=body)
        assert r.status_code == 422
        problem = r.json()["problems"][0]
        assert problem["field"] == "memory" and "max_memory" in problem["message"]
        body["width"] = body["height"] = 64
        assert client.post("/api/bake", json=body).status_code == 200
