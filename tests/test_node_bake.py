"""Baking one node output (an editor's per-node thumbnails) and editor-only layout data.

* ``texgraph.bake(graph, w, h, node="id.output")`` gives the node's raw (unclamped) output,
  bit-identical to the same output routed to an unclamped channel, through the same cache.
* ``POST /api/bake`` with ``"node"``: 16-bit linear (offset/scale) or 8-bit sRGB PNGs,
  refused with 422 naming ``node`` when the output does not exist or channels are also given,
  limited like channel bakes.
* ``ui`` (node positions) is validated, kept verbatim, and never touches the cache: moving a
  node re-evaluates nothing.
"""

import base64
import io
import json

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from PIL import Image

import texgraph
from server import Settings, create_app
from texgraph.core.engine import Engine
from texgraph.core.schema import graph_json_schema

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

GRAPH = {"texgraph": 1, "nodes": {
    "n": {"type": "fbm", "params": {"octaves": 3.0, "scale": 3.0}},
    "w": {"type": "domain_warp", "params": {"amplitude": 0.5}},
    "r": {"type": "color_ramp", "inputs": {"t": "n"},
          "params": {"stops": [[0.0, [0.1, 0.2, 0.3]], [1.0, [0.9, 0.8, 0.7]]]}}},
    "outputs": {"diffuse": "r", "height": "n"}}


def test_node_bake_equals_the_unclamped_channel_and_shares_the_cache():
    g = texgraph.load(GRAPH)
    eng = Engine()
    maps, _ = texgraph.bake(g, 24, 16, 0.0, ["height"], engine=eng, return_stats=True)
    out, st = texgraph.bake(g, 24, 16, node="n", engine=eng, return_stats=True)
    assert list(out) == ["n.value"] and out["n.value"].shape == (16, 24)
    assert st.nodes_evaluated == 0 and st.nodes_cached == 1  # the channel bake's result
    np.testing.assert_array_equal(out["n.value"], maps["height"])
    assert out["n.value"].min() < 0  # raw: fBm is signed, no channel clamp


def test_colour_and_vector_outputs_and_supersampling():
    g = texgraph.load(GRAPH)
    col = texgraph.bake(g, 8, 8, node="r.color")["r.color"]
    assert col.shape == (8, 8, 3) and col.dtype == np.float32
    np.testing.assert_array_equal(col, texgraph.bake(g, 8, 8, channels=["diffuse"])["diffuse"])
    vec = texgraph.bake(g, 8, 8, node="w.p")["w.p"]
    assert vec.shape == (8, 8, 3) and np.isfinite(vec).all()
    ss = texgraph.bake(g, 8, 8, node="n", supersample=2)["n.value"]
    assert ss.shape == (8, 8) and not np.array_equal(ss, texgraph.bake(g, 8, 8, node="n")
                                                     ["n.value"])


@pytest.mark.parametrize("ref,text", [("nope", "no node 'nope'"),
                                      ("n.colour", "has no output 'colour'")])
def test_a_missing_node_or_output_names_the_field(ref, text):
    with pytest.raises(texgraph.GraphError, match=text) as e:
        texgraph.bake(texgraph.load(GRAPH), 4, 4, node=ref)
    assert e.value.problems[0].field == "node"


def test_layout_is_kept_and_never_touches_the_cache(tmp_path):
    import jsonschema

    placed = dict(GRAPH, ui={"nodes": {"n": {"x": 10, "y": 20}, "r": {"x": 200, "y": 20}},
                             "view": {"zoom": 1.5}})
    jsonschema.validate(placed, graph_json_schema())
    eng = Engine()
    _, first = texgraph.bake(texgraph.load(placed), 16, 16, engine=eng, return_stats=True)
    moved = json.loads(json.dumps(placed))
    moved["ui"]["nodes"]["n"] = {"x": -40.5, "y": 300}
    g = texgraph.load(moved)
    _, again = texgraph.bake(g, 16, 16, engine=eng, return_stats=True)
    assert first.nodes_evaluated == 2 and again.nodes_evaluated == 0  # w is culled
    assert g.to_dict()["ui"] == moved["ui"]
    g.save(tmp_path / "g.json")
    assert json.loads((tmp_path / "g.json").read_text())["ui"] == moved["ui"]


@pytest.mark.parametrize("ui,field", [([], "ui"), ({"nodes": []}, "ui.nodes"),
                                      ({"nodes": {"n": 3}}, "ui.nodes.n"),
                                      ({"nodes": {"n": {"x": "left"}}}, "ui.nodes.n.x"),
                                      ({"nodes": {"n": {"x": 0, "y": True}}}, "ui.nodes.n.y")])
def test_bad_layout_is_named(ui, field):
    with pytest.raises(texgraph.GraphError) as e:
        texgraph.load(dict(GRAPH, ui=ui))
    assert [p.field for p in e.value.problems] == [field]


@pytest.fixture(scope="module")
def client():
    with TestClient(base_url=LOOPBACK,
                    app=create_app(Settings(warmup=False)), raise_server_exceptions=False) as c:
        yield c


def _decode(entry) -> np.ndarray:
    codes = np.asarray(Image.open(io.BytesIO(base64.b64decode(entry["png"]))), np.float64)
    return entry["offset"] + codes / 65535.0 * entry["scale"]


def test_service_bakes_a_node_output(client):
    r = client.post("/api/bake", json={"graph": GRAPH, "width": 16, "height": 8, "node": "n"})
    assert r.status_code == 200, r.text
    entry = r.json()["channels"]["n.value"]
    assert (entry["encoding"], entry["bits"]) == ("linear", 16)
    want = texgraph.bake(texgraph.load(GRAPH), 16, 8, node="n")["n.value"]
    np.testing.assert_allclose(_decode(entry), want, atol=entry["scale"] / 65535 + 1e-7)
    col = client.post("/api/bake", json={"graph": GRAPH, "width": 4, "height": 4,
                                         "node": "r.color"}).json()["channels"]["r.color"]
    assert (col["encoding"], col["bits"]) == ("srgb", 8)
    npy = client.post("/api/bake", json={"graph": GRAPH, "width": 16, "height": 8,
                                         "node": "n", "format": "npy"})
    assert npy.status_code == 200
    np.testing.assert_array_equal(np.load(io.BytesIO(npy.content)), want)


@pytest.mark.parametrize("body,text", [
    ({"node": "nope"}, "no node 'nope'"),
    ({"node": "n.colour"}, "has no output 'colour'"),
    ({"node": "n", "channels": ["height"]}, "not both"),
    ({"node": "n..x"}, "")])
def test_service_refuses_bad_node_requests_naming_node(client, body, text):
    r = client.post("/api/bake", json={"graph": GRAPH, "width": 4, "height": 4, **body})
    assert r.status_code == 422, r.text
    problem = r.json()["problems"][0]
    assert problem["field"] == "node" and text in problem["message"]


def test_node_bakes_are_limited_like_channel_bakes():
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False, max_work=1000)),
                    raise_server_exceptions=False) as c:
        r = c.post("/api/bake", json={"graph": GRAPH, "width": 64, "height": 64, "node": "n"})
        assert r.status_code == 422 and r.json()["problems"][0]["field"] == "work"
        ok = c.post("/api/bake", json={"graph": GRAPH, "width": 4, "height": 4, "node": "n"})
        assert ok.status_code == 200
