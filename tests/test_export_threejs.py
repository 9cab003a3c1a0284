"""A .glb export renders in three.js: tests/node/view.html (three's GLTFLoader, WebGL) in
headless Chromium draws the exported sphere, and a strong constant red comes out red.

The page and three (tests/node/node_modules, pinned in tests/node/package.json, installed by
``make test``) are served with the exported file by an http.server thread on a free loopback
port. Chromium has no GPU here: WebGL runs on SwiftShader (ANGLE's software Vulkan backend).
Screenshots go to tests/artifacts/export_threejs*.png. A missing Chromium, Playwright, node
package or WebGL fails the tests, it never skips them.
"""

from __future__ import annotations

import contextlib
import functools
import http.server
import threading
from pathlib import Path
from urllib.parse import quote, urlsplit

import numpy as np
import pytest
from browser_support import ARGS, ARTIFACTS, CHROMIUM
from PIL import Image

from server.process import free_port
from texgraph.export.gltf import write_gltf
from texgraph.export.pbr import pbr_maps

pytestmark = pytest.mark.xdist_group("browser")

ROOT = Path(__file__).resolve().parent.parent
NODE_DIR = ROOT / "tests" / "node"
# WebGL without a GPU: ANGLE on SwiftShader. This Chromium still falls back to it by itself;
# newer ones only when asked to (the automatic fallback is deprecated).
WEBGL_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
RED = [0.8, 0.1, 0.1]  # linear


class _Handler(http.server.SimpleHTTPRequestHandler):
    """tests/node at /, the export folder at /export/."""

    export_dir: Path

    def translate_path(self, path):
        if urlsplit(path).path.startswith("/export/"):
            self.directory = str(self.export_dir)  # a handler serves one request
            path = path[len("/export"):]
        return super().translate_path(path)

    def log_message(self, *args):
        pass


@contextlib.contextmanager
def file_server(export_dir: Path):
    handler = type("Handler", (_Handler,), {"export_dir": export_dir})
    port = free_port()
    httpd = http.server.ThreadingHTTPServer(
        ("127.0.0.1", port), functools.partial(handler, directory=str(NODE_DIR)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=10)


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    """render(maps, screenshot path, geometry, query) -> ((H, W, 3) uint8 canvas pixels, page
    info); ``query`` adds view.html options (``&light=x,y,z&ambient=0``)."""
    three = NODE_DIR / "node_modules" / "three" / "build" / "three.module.js"
    assert three.exists(), "tests/node/node_modules/three is missing: run make test"
    assert CHROMIUM.exists(), "Chromium is missing: apt-get install chromium (make test does)"
    from playwright.sync_api import sync_playwright

    export_dir = tmp_path_factory.mktemp("threejs")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with file_server(export_dir) as url, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS + WEBGL_ARGS)

        def render(maps, shot: Path, geometry: str = "sphere", query: str = ""):
            glb = export_dir / f"{maps.name}_{geometry}.glb"
            if not glb.exists():
                write_gltf(maps, glb, geometry=geometry)
            page = browser.new_page(viewport={"width": 512, "height": 512})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            try:
                page.goto(f"{url}/view.html?file=/export/{quote(glb.name)}{query}")
                page.wait_for_function("window.rendered || window.renderError !== null",
                                       timeout=120_000)
                state = page.evaluate("({ok: window.rendered, error: window.renderError, "
                                      "info: window.info})")
                assert state["ok"], f"three.js failed: {state['error']}\n" + "\n".join(errors)
                page.locator("canvas").screenshot(path=str(shot))
            finally:
                page.close()
            assert not errors, "\n".join(errors)
            with Image.open(shot) as im:
                return np.asarray(im.convert("RGB")), state["info"]

        try:
            yield render
        finally:
            browser.close()


def test_red_sphere_renders_red(viewer):
    graph = {"texgraph": 1, "name": "red",
             "nodes": {"c": {"type": "constant", "params": {"color": RED, "value": 32.0}}},
             "outputs": {"diffuse": "c.color", "shininess": "c.value"}}
    pixels, info = viewer(pbr_maps(graph, 64), ARTIFACTS / "export_threejs.png")
    assert info["meshes"] == 1 and info["material"] == "MeshPhysicalMaterial"  # KHR specular
    h, w, _ = pixels.shape
    centre = pixels[h // 2 - 40:h // 2 + 40, w // 2 - 40:w // 2 + 40].reshape(-1, 3)
    r, g, b = centre.astype(float).mean(axis=0)
    assert r > 80, f"the sphere's centre is dark: mean RGB {r:.0f} {g:.0f} {b:.0f}"
    assert r > 1.8 * g and r > 1.8 * b, f"not red: mean RGB {r:.0f} {g:.0f} {b:.0f}"
    corner = pixels[:20, :20].reshape(-1, 3).astype(float).mean(axis=0)
    assert np.abs(corner - corner.mean()).max() < 2  # the grey background around the sphere


def test_layered_example_renders(viewer):
    maps = pbr_maps(str(ROOT / "examples" / "layered.json"), 512)  # also docs/export.md's figure
    pixels, _ = viewer(maps, ARTIFACTS / "export_threejs_layered.png")
    h, w, _ = pixels.shape
    centre = pixels[h // 2 - 60:h // 2 + 60, w // 2 - 60:w // 2 + 60].astype(float)
    assert centre.mean() > 30, f"the sphere is black: mean {centre.mean():.1f}"
    assert centre.std() > 2, "the sphere shows no texture"


def test_plane_texcoords_put_v_up(viewer):
    """diffuse = (u, v, 0) on the plane (uv = ((x + 1) / 2, (y + 1) / 2), seen from +z):
    red grows to the right and green upwards, as in the preview."""
    graph = {"texgraph": 1, "name": "uv",
             "nodes": {"t": {"type": "uv"},
                       "c": {"type": "combine", "inputs": {"r": "t.u", "g": "t.v"}}},
             "outputs": {"diffuse": "c.color"}}
    pixels, _ = viewer(pbr_maps(graph, 64), ARTIFACTS / "export_threejs_uv.png", "plane")
    h, w, _ = pixels.shape

    def at(x, y):  # mean colour around the plane point (x, y); the view spans +-1.125
        col, row = int(w / 2 * (1 + x / 1.125)), int(h / 2 * (1 - y / 1.125))
        return pixels[row - 8:row + 8, col - 8:col + 8].reshape(-1, 3).astype(float).mean(0)

    top_left, top_right = at(-0.7, 0.7), at(0.7, 0.7)
    bottom_left, bottom_right = at(-0.7, -0.7), at(0.7, -0.7)
    assert top_right[0] > top_left[0] + 60 and bottom_right[0] > bottom_left[0] + 60
    assert top_left[1] > bottom_left[1] + 60 and top_right[1] > bottom_right[1] + 60


def test_normal_map_tilts_along_u_and_v(viewer):
    """A constant normal map tilted towards +u and -v (tangent space (0.5, -0.5, 0.71)) on the
    sphere, lit by one directional light: the centre of the view (u = 0.5, where +u is +x and
    +v is +y) is lit from +x and -y and dark from -x and +y, as the preview shades it."""
    graph = {"texgraph": 1, "name": "tilted", "nodes": {},
             "outputs": {"diffuse": [0.5, 0.5, 0.5], "normal": [0.5, -0.5, 0.7071]}}
    maps = pbr_maps(graph, 16)
    mean = {}
    for name, light in (("px", "1,0,0.3"), ("nx", "-1,0,0.3"), ("py", "0,1,0.3"),
                        ("ny", "0,-1,0.3")):
        shot = ARTIFACTS / f"export_threejs_normal_{name}.png"
        pixels, _ = viewer(maps, shot, "sphere", f"&ambient=0&light={light}")
        h, w, _ = pixels.shape
        mean[name] = pixels[h // 2 - 20:h // 2 + 20, w // 2 - 20:w // 2 + 20].mean()
    assert mean["px"] > mean["nx"] + 40 and mean["ny"] > mean["py"] + 40, mean
