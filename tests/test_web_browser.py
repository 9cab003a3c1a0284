"""The web preview in a real browser: Playwright driving Debian's Chromium against the service
started by `texgraph serve` in a subprocess on a free loopback port.

These tests fail (they do not skip) when Chromium or Playwright is missing: `make test`
installs Chromium. Screenshots go to tests/artifacts/ (git-ignored).
"""

from __future__ import annotations

import base64
import io
import json

import numpy as np
import pytest
from browser_support import ARTIFACTS, browser_page, service
from PIL import Image

DEMO = {"texgraph": 1, "name": "Demo marble", "description": "veined marble",
        "nodes": {
            "veins": {"type": "marble", "params": {"frequency": 3.0, "octaves": 3}},
            "ramp": {"type": "color_ramp", "inputs": {"t": "veins"},
                     "params": {"stops": [[0.0, [0.05, 0.05, 0.06]], [1.0, [0.9, 0.88, 0.85]]]}},
            "shine": {"type": "constant", "params": {"value": 40.0, "color": [0.3, 0.3, 0.3]}}},
        "outputs": {"diffuse": "ramp", "specular": "shine.color", "shininess": "shine.value"}}
PLAIN = {"texgraph": 1, "name": "Plain grey",
         "nodes": {"k": {"type": "constant", "params": {"color": [0.5, 0.5, 0.5]}}},
         "outputs": {"diffuse": "k.color"}}

# Controls and the "animated" badge come from the declarations (advanced, animates, entry).
STACK = {"texgraph": 1, "name": "Stack",
         "nodes": {"k": {"type": "constant", "params": {"color": [0.2, 0.3, 0.4]}},
                   "n": {"type": "perlin", "params": {"speed": 1.0}},  # 3d: speed inert
                   "s": {"type": "layers", "inputs": {"base": "k.color"}, "params": {
                       "layers": [{"input": [1, 0, 0], "mode": "multiply", "opacity": 0.5}]}}},
         "outputs": {"diffuse": "s", "height": "n"}}
CLOCK = {"texgraph": 1, "name": "Clock", "nodes": {"t": {"type": "time"}},
         "outputs": {"height": "t"}}

pytestmark = pytest.mark.xdist_group("browser")


def srgb_hex(lin: float) -> str:
    """IEC 61966-2-1 encoding of a grey linear value as #rrggbb (the oracle)."""
    s = 12.92 * lin if lin <= 0.0031308 else 1.055 * lin ** (1 / 2.4) - 0.055
    return "#" + f"{round(s * 255):02x}" * 3


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with service(tmp_path_factory.mktemp("web"), {"demo": DEMO, "plain": PLAIN, "stack": STACK,
                                                  "clock": CLOCK}) as url:
        yield url


@pytest.fixture(scope="module")
def page(server):
    with browser_page(server + "/") as pg:
        yield pg


def preview_pixels(page) -> np.ndarray:
    src = page.get_attribute("#preview", "src")
    assert src and src.startswith("data:image/png;base64,")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))))


def wait_preview_change(page, old_src: str) -> None:
    page.wait_for_function("old => document.querySelector('#preview').src !== old", arg=old_src,
                           timeout=30_000)


def test_pick_example_move_slider_preview_changes(page):
    page.wait_for_function("document.querySelector('#preview').src.startsWith('data:')",
                           timeout=60_000)
    page.select_option("#example", "demo")
    page.wait_for_selector('.node[data-node="veins"]')
    page.wait_for_function("document.querySelector('#stats').textContent.includes('cached')")
    page.wait_for_timeout(300)  # let the thumbnails and last render settle
    before_src = page.get_attribute("#preview", "src")
    before = preview_pixels(page)
    assert before.shape[2] == 4 and before[..., 3].max() == 255  # the sphere covers pixels
    thumbs = page.locator(".thumb").evaluate_all("els => els.map(e => e.dataset.channel)")
    assert set(thumbs) == {"diffuse", "specular", "shininess"}
    # the picker shows the linear colour 0.3 in sRGB
    picker = page.locator('.node[data-node="shine"] .param[data-param="color"] input[type=color]')
    assert picker.input_value() == srgb_hex(0.3)

    slider = page.locator('.node[data-node="veins"] .param[data-param="frequency"] '
                          'input[type=range]')
    box = slider.bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.8, box["y"] + box["height"] / 2)
    wait_preview_change(page, before_src)
    # a preview during the press may be half size (docs/editor.md); ready() waits for the
    # full-size one of the released value
    page.evaluate("window.texgraphEditor.ready()")
    after = preview_pixels(page)
    assert after.shape == before.shape
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 1.0
    value = float(page.locator('.node[data-node="veins"] .param[data-param="frequency"] '
                               'input[type=number]').input_value())
    assert value > 3.0
    graph = json.loads(page.input_value("#json"))
    assert graph["nodes"]["veins"]["params"]["frequency"] == value
    stats = page.inner_text("#stats")
    assert "evaluated" in stats and "cached" in stats
    page.screenshot(path=str(ARTIFACTS / "web_slider.png"))
    assert page.errors == []


def test_bad_json_errors_shown_inline_with_the_node(page):
    page.wait_for_selector('.node[data-node="veins"]')
    broken = json.loads(page.input_value("#json"))
    broken["nodes"]["bad1"] = {"type": "nosuch_type"}
    page.fill("#json", json.dumps(broken, indent=2))
    msg = page.locator('.node[data-node="bad1"] .msg')
    msg.wait_for(timeout=30_000)
    assert "bad1" in msg.inner_text() and "unknown node type" in msg.inner_text()
    assert "error" in page.get_attribute('.node[data-node="bad1"]', "class")
    page.screenshot(path=str(ARTIFACTS / "web_error.png"))

    broken["nodes"]["veins"]["params"]["frequency"] = -5
    del broken["nodes"]["bad1"]
    page.fill("#json", json.dumps(broken))
    row = page.locator('.node[data-node="veins"] .param[data-param="frequency"] .msg')
    row.wait_for(timeout=30_000)
    assert "veins" in row.inner_text() and "minimum" in row.inner_text()

    page.fill("#json", '{"texgraph": 1, "nodes": {')
    page.wait_for_function("document.querySelector('#json-status').textContent"
                           ".startsWith('JSON:')")
    assert "invalid" in page.get_attribute("#json", "class")
    assert page.errors == []


def test_controls_and_animation_follow_the_declarations(page):
    from texgraph.kernels.blend import BLEND_MODES

    page.select_option("#example", "stack")
    page.wait_for_selector('.node[data-node="s"] .sub.layer')
    row = page.locator('.node[data-node="s"] .sub.layer').first
    assert row.locator("select").evaluate("s => [...s.options].map(o => o.value)") == \
        list(BLEND_MODES)  # the choices the stack's entry declares
    assert row.locator("select").input_value() == "multiply"
    assert float(row.locator("input[type=range]").input_value()) == 0.5
    assert row.locator("input.mask").get_attribute("placeholder") == "mask"
    page.click('.node[data-node="s"] button:has-text("+ entry")')
    page.wait_for_function("JSON.parse(document.querySelector('#json').value)"
                           ".nodes.s.params.layers.length === 2")
    added = json.loads(page.input_value("#json"))["nodes"]["s"]["params"]["layers"][1]
    assert added == {"input": [1, 1, 1], "mode": "normal", "opacity": 1}
    # advanced params are folded under "more", the others are not
    card = '.node[data-node="n"]'
    assert page.locator(f'{card} details.more .param[data-param="antialias"]').count() == 1
    assert page.locator(f'{card} details.more .param[data-param="dims"]').count() == 0
    # speed animates perlin only with dims 4d (its active_if)
    assert page.locator("#animated").is_hidden()
    page.select_option(f'{card} .param[data-param="dims"] select', "4d")
    page.wait_for_selector("#animated", state="visible")
    page.select_option("#example", "clock")  # a time node animates with its default speed
    page.wait_for_selector('.node[data-node="t"]')
    page.wait_for_selector("#animated", state="visible")
    assert page.errors == []
