"""The preview's mesh choice in a real browser (Playwright, Debian's Chromium, the service in
a subprocess): the geometry select lists the bundled meshes from GET /api/meshes; choosing
one renders it; "Upload mesh…" sends a file once (the service has a workspace, so the file
goes into its assets/: PUT /api/assets/<name>, answered with the parsed mesh) and renders its
id; the file is in the workspace; choosing it again does not upload again; a refused upload
shows the service's message and keeps nothing; a render refused because the service forgot
the id re-uploads the kept bytes once and retries. The graph document is never
touched by the choice.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json

import numpy as np
import pytest
from browser_support import browser_page, service
from PIL import Image
from test_server_meshes import box_obj

pytestmark = pytest.mark.xdist_group("browser")
ED = "window.texgraphEditor"
RAMP = {"texgraph": 1, "name": "Ramp",
        "nodes": {"uv": {"type": "uv"},
                  "ramp": {"type": "color_ramp", "inputs": {"t": "uv.u"}}},
        "outputs": {"diffuse": "ramp"}}


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    with service(tmp_path_factory.mktemp("meshweb"), {"ramp": RAMP}) as u:
        yield u


@pytest.fixture
def page(url):
    with browser_page(url + "/#example=ramp") as pg:
        pg.wait_for_function(f"{ED} && {ED}.previews() > 0", timeout=60_000)
        pg.evaluate(f"{ED}.ready()")
        pg.wait_for_selector('#geometry option[value^="bundled:"]', state="attached")
        pg.posts = []  # type: ignore[attr-defined]
        pg.workspace = url.workspace  # type: ignore[attr-defined]
        pg.on("request", lambda r: r.method in ("POST", "PUT") and pg.posts.append(r))
        yield pg
        assert pg.errors == []


def posts(page, path: str) -> list:
    return [r for r in page.posts if r.url.endswith(path) or f"{path}?" in r.url]


def uploads(page) -> list:
    """The mesh uploads: PUTs into the workspace's assets/ (never POST /api/meshes here)."""
    assert posts(page, "/api/meshes") == []
    return [r for r in page.posts if r.method == "PUT" and "/api/assets/" in r.url]


def mesh_of(request) -> dict:
    return request.response().json()["mesh"]


def pixels(page) -> np.ndarray:
    src = page.get_attribute("#preview", "src")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))))


def choose(page, value: str) -> dict:
    """Select `value` in the geometry select; the render request it causes (parsed), once its
    answer is shown."""
    n = page.evaluate(f"{ED}.previews()")
    with page.expect_request(lambda r: r.url.endswith("/api/render")) as req:
        page.select_option("#geometry", value)
    page.wait_for_function(f"{ED}.previews() > {n}", timeout=60_000)
    page.evaluate(f"{ED}.ready()")
    return json.loads(req.value.post_data)


def shown_ok(page):
    assert not page.locator("#preview-frame").evaluate("e => e.classList.contains('stale')")
    assert page.inner_text("#errors").strip() == ""


def test_bundled_meshes_render_and_leave_the_graph_alone(page):
    graph = page.evaluate(f"{ED}.graph()")
    sphere = pixels(page)
    values = page.eval_on_selector_all("#geometry-bundled option", "os => os.map(o => o.value)")
    assert "bundled:shader_ball" in values and "bundled:rounded_cube" in values
    body = choose(page, "bundled:shader_ball")
    assert body["scene"]["geometry"] == {"type": "mesh", "source": "bundled:shader_ball"}
    assert page.evaluate(f"{ED}.scene()")["geometry"] == body["scene"]["geometry"]
    shown_ok(page)
    ball = pixels(page)
    assert ball.shape == sphere.shape
    assert np.mean(np.any(ball != sphere, axis=-1)) > 0.05  # another object is drawn
    assert page.evaluate(f"{ED}.graph()") == graph  # a scene setting, not an edit
    page.evaluate(f"{ED}.undo()")
    assert page.evaluate(f"{ED}.graph()") == graph
    assert page.evaluate(f"{ED}.scene()")["geometry"]["source"] == "bundled:shader_ball"
    assert uploads(page) == []
    body = choose(page, "torus")
    assert body["scene"]["geometry"] == "torus"


def test_upload_once_render_and_choose_again(page, tmp_path):
    data = box_obj(0.8)
    mesh_id = "sha256:" + hashlib.sha256(data).hexdigest()
    path = tmp_path / "my box.obj"
    path.write_bytes(data)
    before = pixels(page)
    n = page.evaluate(f"{ED}.previews()")
    with page.expect_request(lambda r: r.url.endswith("/api/render")) as req:
        page.set_input_files("#mesh-file", str(path))
    page.wait_for_function(f"{ED}.previews() > {n}", timeout=60_000)
    page.evaluate(f"{ED}.ready()")
    assert json.loads(req.value.post_data)["scene"]["geometry"] == {"type": "mesh",
                                                                    "source": mesh_id}
    (sent,) = uploads(page)
    # (Playwright does not record a Blob body: the answer's id is its sha256)
    assert sent.url.endswith("/api/assets/my%20box.obj") and mesh_of(sent)["id"] == mesh_id
    assert (page.workspace / "assets" / "my box.obj").read_bytes() == data
    assert page.input_value("#geometry") == mesh_id
    assert page.locator(f'#geometry-uploaded option[value="{mesh_id}"]').count() == 1
    assert "12 triangles" in page.inner_text("#mesh-status")
    shown_ok(page)
    box = pixels(page)
    assert np.mean(np.any(box != before, axis=-1)) > 0.05
    choose(page, "sphere")
    body = choose(page, mesh_id)
    assert body["scene"]["geometry"]["source"] == mesh_id
    assert len(uploads(page)) == 1  # chosen again: not uploaded again
    assert np.array_equal(pixels(page), box)


def test_a_refused_upload_shows_the_service_message(page, tmp_path):
    path = tmp_path / "broken.obj"
    path.write_bytes(b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    choose(page, "cube")
    page.set_input_files("#mesh-file", str(path))
    page.wait_for_function("document.querySelector('#mesh-status').textContent"
                           ".includes('refused')", timeout=30_000)
    status = page.inner_text("#mesh-status")
    assert "'broken.obj'" in status and "NaN" in status  # the service's own words
    assert "broken.obj" in page.inner_text("#toast")
    assert page.input_value("#geometry") == "cube"
    assert page.evaluate(f"{ED}.scene()")["geometry"] == "cube"
    assert len(uploads(page)) == 1
    assert not (page.workspace / "assets" / "broken.obj").exists()  # refused: not kept


def test_a_forgotten_mesh_is_uploaded_again_once(page, tmp_path):
    data = box_obj(0.6)
    mesh_id = "sha256:" + hashlib.sha256(data).hexdigest()
    path = tmp_path / "again.obj"
    path.write_bytes(data)
    forgotten = []

    def render_route(route):
        body = json.loads(route.request.post_data)
        geometry = body["scene"]["geometry"]
        if isinstance(geometry, dict) and geometry["source"] == mesh_id and not forgotten:
            forgotten.append(True)  # as a restarted service answers
            route.fulfill(status=422, content_type="application/json", body=json.dumps({
                "error": "unknown mesh", "problems": [{
                    "node": None, "field": "scene.geometry.source", "message": "no mesh",
                    "text": "scene.geometry.source: no mesh"}]}))
        else:
            route.continue_()

    page.route("**/api/render", render_route)
    n = page.evaluate(f"{ED}.previews()")
    page.set_input_files("#mesh-file", str(path))
    page.wait_for_function(f"{ED}.previews() > {n}", timeout=60_000)
    page.evaluate(f"{ED}.ready()")
    assert forgotten == [True]
    sent = uploads(page)
    assert [mesh_of(r)["id"] for r in sent] == [mesh_id, mesh_id]
    assert [r.response().status for r in sent] == [201, 200]  # the same bytes: kept as they are
    renders = [json.loads(r.post_data) for r in posts(page, "/api/render")]
    assert [r["scene"]["geometry"]["source"] for r in renders[-2:]] == [mesh_id, mesh_id]
    shown_ok(page)
