"""The progressive preview in a real browser (Playwright driving Debian's Chromium against
`texgraph serve`, tests/browser_support.py): while a slider is dragged on a slow graph the page
shows coarse passes, and the image it ends on is, pixel for pixel, a direct non-progressive
POST /api/render of the final graph; a fast graph never shows a coarse pass.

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
# differential stack) at 512^2: 0.3-0.7 s a full pass on this 2-core machine, so the page's
# factor clamp(ceil(sqrt(t / 40 ms)), 1, 8) is 3 or more.
SLOW = {"texgraph": 1, "name": "Slow", "nodes": {
    "a": {"type": "fbm", "params": {"octaves": 16, "scale": 9.0, "gain": 0.55, "seed": 3}},
    "b": {"type": "fbm", "params": {"octaves": 16, "scale": 5.0, "seed": 4}},
    "ramp": {"type": "color_ramp", "inputs": {"t": "a"},
             "params": {"stops": [[0.0, [0.1, 0.1, 0.2]], [1.0, [0.9, 0.7, 0.4]]]}}},
    "outputs": {"diffuse": "ramp", "height": "b"}}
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


def shown(page) -> np.ndarray:
    src = page.get_attribute("#preview", "src")
    assert src and src.startswith("data:image/png;base64,")
    return decode(base64.b64decode(src.split(",", 1)[1]))


def open_example(server, name: str, size: str):
    ctx = browser_page(f"{server}/#example={name}")
    page = ctx.__enter__()
    page.wait_for_function(f"{ED} && {ED}.nodeIds().length > 0", timeout=60_000)
    page.select_option("#size", size)
    page.evaluate(f"{ED}.ready()")
    return ctx, page


def drag_slider(page, node: str, param: str, stops=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)):
    """Press on the slider, move through `stops` (fractions of its width) with a pause at
    each (a user's drag: the page renders while the button is held), release. Returns the
    page's pass log read at each stop, while still held."""
    slider = page.locator(f'.node[data-node="{node}"] .param[data-param="{param}"] '
                          'input[type=range]')
    b = slider.bounding_box()
    y = b["y"] + b["height"] / 2
    page.mouse.move(b["x"] + b["width"] * 0.1, y)
    page.mouse.down()
    held = []
    for f in stops:
        page.mouse.move(b["x"] + b["width"] * f, y, steps=4)
        page.wait_for_timeout(350)
        held.append((page.evaluate(f"{ED}.pass()"), page.evaluate(f"{ED}.passes().length")))
    page.mouse.up()
    page.evaluate(f"{ED}.ready()")
    return held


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
        n0 = len(page.evaluate(f"{ED}.passes()"))
        held = drag_slider(page, "a", "gain")
        during = page.evaluate(f"{ED}.passes()")[n0:]
        coarse = [p for p in during if p["pass"] == "coarse"]
        assert coarse, during
        assert all(2 <= p["factor"] <= 8 for p in coarse)
        # a coarse image was on the page while the button was held
        assert any(p and p["pass"] == "coarse" for p, _ in held), held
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


def test_coarse_stats_line_while_held(server):
    """The stats line names the pass shown: "coarse 1/f" while a coarse image is up."""
    ctx, page = open_example(server, "slow", "512")
    try:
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
