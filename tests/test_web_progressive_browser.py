"""The progressive preview in a real browser (Playwright driving Debian's Chromium against
`texgraph serve`, tests/browser_support.py): while a slider is dragged on a slow graph the page
shows coarse passes, answered as the coarse grid itself and scaled up by the browser, and the
image it ends on is, pixel for pixel, a direct non-progressive POST /api/render of the final
graph; the browser's scaling of a grid looks like the service's bilinear upsampling of it; a
fast graph never shows a coarse pass.

These tests fail (they do not skip) when Chromium or Playwright is missing.
"""

from __future__ import annotations

import base64
import io
import json
import urllib.request

import numpy as np
import pytest
from browser_support import ARTIFACTS, browser_page, service
from PIL import Image

ED = "window.texgraphEditor"

# Slow on purpose: two 16-octave fBm (the height one bumped, so evaluated on the 3x
# differential stack) at 512^2. Measured on this 2-core machine: the first full pass (the
# geometry pass built) 0.27 s; a drag's full passes (one fBm re-evaluated, the geometry warm)
# 0.3-0.7 s under load but 15-60 ms when idle, which the page's default factor rule
# clamp(ceil(sqrt(t / 40 ms)), 1, 8) turns into f = 1, no coarse pass. So the drag tests set
# a target of DRAG_TARGET_MS (contract coarseTarget): f >= 2 from 5 ms on, whatever the load.
SLOW = {"texgraph": 1, "name": "Slow", "nodes": {
    "a": {"type": "fbm", "params": {"octaves": 16, "scale": 9.0, "gain": 0.55, "seed": 3}},
    "b": {"type": "fbm", "params": {"octaves": 16, "scale": 5.0, "seed": 4}},
    "ramp": {"type": "color_ramp", "inputs": {"t": "a"},
             "params": {"stops": [[0.0, [0.1, 0.1, 0.2]], [1.0, [0.9, 0.7, 0.4]]]}}},
    "outputs": {"diffuse": "ramp", "height": "b"}}
DRAG_TARGET_MS = 5.0
# Fast: one single-octave Perlin as the diffuse, no height, at 256^2.
FAST = {"texgraph": 1, "name": "Fast", "nodes": {
    "n": {"type": "perlin", "params": {"scale": 4.0}}},
    "outputs": {"diffuse": "n"}}

pytestmark = pytest.mark.xdist_group("browser")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with service(tmp_path_factory.mktemp("progressive"), {"slow": SLOW, "fast": FAST}) as url:
        yield url


def decode(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def from_src(src: str) -> np.ndarray:
    assert src and src.startswith("data:image/png;base64,")
    return decode(base64.b64decode(src.split(",", 1)[1]))


def shown(page) -> np.ndarray:
    return from_src(page.get_attribute("#preview", "src"))


def open_example(server, name: str, size: str):
    ctx = browser_page(f"{server}/#example={name}")
    page = ctx.__enter__()
    page.wait_for_function(f"{ED} && {ED}.nodeIds().length > 0", timeout=60_000)
    page.select_option("#size", size)
    page.evaluate(f"{ED}.ready()")
    return ctx, page


def drag_slider(page, node: str, param: str, stops=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)):
    """Press on the slider, move through `stops` (fractions of its width) with a pause at
    each (a user's drag: the page renders while the button is held), release. Returns every
    image the preview showed while the button was held, as (the pass shown, its pixels as
    the answer had them: the page's <img> scales them to the frame), recorded by a
    MutationObserver on the <img>'s src (the page sets it and records the pass together)."""
    slider = page.locator(f'.node[data-node="{node}"] .param[data-param="{param}"] '
                          'input[type=range]')
    b = slider.bounding_box()
    y = b["y"] + b["height"] / 2
    page.mouse.move(b["x"] + b["width"] * 0.1, y)
    page.evaluate(f"""() => {{
        window.heldImages = [];
        window.heldObserver = new MutationObserver(() => window.heldImages.push(
            [{ED}.pass(), document.querySelector('#preview').src]));
        window.heldObserver.observe(document.querySelector('#preview'),
                                    {{attributes: true, attributeFilter: ['src']}});
    }}""")
    page.mouse.down()
    for f in stops:
        page.mouse.move(b["x"] + b["width"] * f, y, steps=4)
        page.wait_for_timeout(350)
    held = page.evaluate("() => { window.heldObserver.disconnect(); return window.heldImages; }")
    page.mouse.up()
    page.evaluate(f"{ED}.ready()")
    return [(p, from_src(src)) for p, src in held]


def direct_render(server, page, size: int) -> bytes:
    body = {"graph": page.evaluate(f"{ED}.graph()"), "scene": page.evaluate(f"{ED}.scene()"),
            "width": size, "height": size, "time": 0.0, "format": "png"}
    req = urllib.request.Request(f"{server}/api/render", data=json.dumps(body).encode(),
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=120) as r:
        assert r.headers["X-Texgraph-Pass"] == "full"
        return r.read()


def test_drag_on_a_slow_graph_shows_coarse_then_the_exact_full_image(server):
    ctx, page = open_example(server, "slow", "512")
    try:
        before = page.evaluate(f"{ED}.pass()")
        assert before["pass"] == "full"
        assert before["ms"] > 4 * 40, f"the slow graph rendered in {before['ms']} ms"
        assert page.evaluate(f"{ED}.coarseTarget({DRAG_TARGET_MS})") == DRAG_TARGET_MS
        n0 = len(page.evaluate(f"{ED}.passes()"))
        held = drag_slider(page, "a", "gain")
        during = page.evaluate(f"{ED}.passes()")[n0:]
        coarse = [p for p in during if p["pass"] == "coarse"]
        assert coarse, during
        assert all(2 <= p["factor"] <= 8 for p in coarse)
        # a coarse image was on the page while the button was held, the coarse grid itself
        # (every factor the page can pick divides 512: no service-side upsampling)
        coarse_held = [(p, img) for p, img in held if p["pass"] == "coarse"]
        assert coarse_held, [p for p, _ in held]
        for p, img in coarse_held:
            assert p["factor"] in (2, 4, 8) and img.shape == (512 // p["factor"],) * 2 + (4,)
        page.wait_for_function("document.querySelector('#stats').textContent.includes('full')")
        assert page.evaluate(f"{ED}.pass()")["pass"] == "full"
        assert page.get_attribute("#preview-frame", "data-pass") == "full"
        final = shown(page)
        assert final.shape == (512, 512, 4)
        gain = page.evaluate(f"{ED}.graph()")["nodes"]["a"]["params"]["gain"]
        assert gain != SLOW["nodes"]["a"]["params"]["gain"]  # the drag edited the graph
        direct = decode(direct_render(server, page, 512))
        assert np.array_equal(final, direct)
        page.screenshot(path=str(ARTIFACTS / "web_progressive.png"))
        assert page.errors == []
    finally:
        ctx.__exit__(None, None, None)


def direct(server, body: dict) -> bytes:
    req = urllib.request.Request(f"{server}/api/render", data=json.dumps(body).encode(),
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=120) as r:
        return r.read()


def preview_shot(page, png: bytes) -> np.ndarray:
    """The preview <img> showing `png`, as the page draws it (scaled to the frame by CSS)."""
    page.evaluate("""async (b64) => {
        const img = document.querySelector('#preview');
        img.src = 'data:image/png;base64,' + b64;
        await img.decode();
        await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
    }""", base64.b64encode(png).decode("ascii"))
    shot = page.locator("#preview").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB")).astype(np.float64)


def test_browser_scaled_grid_looks_like_the_service_upsampled_image(server):
    """The same coarse render of the page's graph, shown (a) as the 128^2 grid the page now
    asks for, scaled by the <img>, and (b) as the service's premultiplied-bilinear 512^2
    upsampling (server.coarse.upsample, checked against a NumPy reference in
    tests/test_server_progressive.py): on screen (the frame is ~360 CSS px wide here, so (a)
    is magnified and (b) reduced) they differ by at most 4 codes RMSE and 0.3x their
    distance from the full image, and (a) is as close to the full image as (b) (the look of
    a coarse pass is the same). Measured (f = 2, 4, 8): this graph 2.8, 1.6, 1.4 = 0.22,
    0.09, 0.07x; stone 2.9, 1.7, 1.5; marble 0.8-1.1; (a) from full within 0.3 codes of (b)."""
    ctx, page = open_example(server, "slow", "512")
    try:
        body = {"graph": page.evaluate(f"{ED}.graph()"), "scene": page.evaluate(f"{ED}.scene()"),
                "width": 512, "height": 512, "time": 0.0, "format": "png"}
        full = preview_shot(page, direct(server, body))
        for f in (2, 4, 8):
            grid_png = direct(server, {**body, "coarse": f, "upsample": False})
            assert decode(grid_png).shape == (512 // f, 512 // f, 4)
            grid = preview_shot(page, grid_png)
            up = preview_shot(page, direct(server, {**body, "coarse": f}))
            assert grid.shape == up.shape == full.shape and grid.shape[0] > 300

            def rmse(a, b):
                return float(np.sqrt(np.mean((a - b) ** 2)))

            near, apart = rmse(grid, up), rmse(up, full)
            assert near <= 4.0 and near <= 0.3 * apart, (f, near, apart)
            assert rmse(grid, full) <= 1.05 * apart + 0.5, (f, rmse(grid, full), apart)
        assert page.errors == []
    finally:
        ctx.__exit__(None, None, None)


def test_coarse_stats_line_while_held(server):
    """The stats line names the pass shown: "coarse 1/f" while a coarse image is up."""
    ctx, page = open_example(server, "slow", "512")
    try:
        page.evaluate(f"{ED}.coarseTarget({DRAG_TARGET_MS})")
        seen = []
        page.expose_function("note", lambda text: seen.append(text))
        page.evaluate("""() => new MutationObserver(() => window.note(
            document.querySelector('#stats').textContent)).observe(
            document.querySelector('#stats'), {childList: true, subtree: true})""")
        drag_slider(page, "a", "scale", stops=(0.3, 0.45, 0.6))
        page.wait_for_timeout(200)
        assert any(t.startswith("coarse 1/") for t in seen), seen
        assert seen[-1].startswith("full"), seen
    finally:
        ctx.__exit__(None, None, None)


def test_fast_graph_shows_no_coarse_pass(server):
    """A graph whose full pass is below the target never gets a coarse pass. The target is
    raised to 150 ms here (the page's default is 40; tests/js/progressive.test.mjs checks
    the rule at 40 exactly) so that the premise holds on a loaded 2-core machine: a
    single-octave Perlin at 256^2 renders in 5-40 ms there."""
    ctx, page = open_example(server, "fast", "256")
    try:
        assert page.evaluate(f"{ED}.coarseTarget(150)") == 150
        # one edit that is no drag, so that the last full pass is a warm one (the first at a
        # new size also builds its geometry pass)
        box = page.locator('.node[data-node="n"] .param[data-param="scale"] input[type=number]')
        box.fill("4.5")
        box.press("Enter")
        page.wait_for_function(f"{ED}.graph().nodes.n.params.scale === 4.5")
        page.evaluate(f"{ED}.ready()")
        last = page.evaluate(f"{ED}.pass()")
        assert last["pass"] == "full" and last["ms"] < 150, last  # the premise: a fast graph
        n0 = len(page.evaluate(f"{ED}.passes()"))
        drag_slider(page, "n", "scale", stops=(0.55, 0.6, 0.65, 0.7))
        during = page.evaluate(f"{ED}.passes()")[n0:]
        assert during, "the drag rendered"
        assert all(p["ms"] < 150 for p in during), during  # the premise: a fast graph
        assert all(p["pass"] == "full" and p["factor"] == 1 for p in during), during
        assert np.array_equal(shown(page), decode(direct_render(server, page, 256)))
        assert page.errors == []
    finally:
        ctx.__exit__(None, None, None)
