"""The node editor in a real browser, driven with the real mouse and keyboard at the
coordinates window.texgraphEditor reports (docs/editor.md): build a material from an empty
graph, refused links, undo / redo through every step, copy / paste, delete, rename,
download and load back, every example laid out without overlap, thumbnails, and graphs the
engine rejects drawn with their problems marked.
"""

from __future__ import annotations

import json

import pytest
from browser_support import ARTIFACTS, ROOT, browser_page, service

pytestmark = pytest.mark.xdist_group("browser")
ED = "window.texgraphEditor"
EXAMPLES = sorted(p.stem for p in (ROOT / "examples").glob("*.json"))


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    with service(tmp_path_factory.mktemp("editor")) as u:  # the shipped examples
        yield u


@pytest.fixture(scope="module")
def page(url, tmp_path_factory):
    with browser_page(url + "/#empty", downloads=True) as pg:
        pg.wait_for_function(f"{ED} && {ED}.canvas", timeout=60_000)
        pg.evaluate(f"{ED}.ready()")
        yield pg


def graph(page):
    return page.evaluate(f"{ED}.graph()")


def settle(page):
    page.evaluate(f"{ED}.ready()")


def add_node(page, query, x, y):
    """Tab with the pointer over the canvas at (x, y), type, Enter: the new node's id."""
    before = set(page.evaluate(f"{ED}.nodeIds()"))
    page.mouse.move(x, y)
    page.keyboard.press("Tab")
    page.wait_for_selector("#node-search", state="visible")
    page.keyboard.type(query)
    page.keyboard.press("Enter")
    page.wait_for_function(f"{ED}.nodeIds().length === {len(before) + 1}")
    (new,) = set(page.evaluate(f"{ED}.nodeIds()")) - before
    return new


def socket(page, node, side, name):
    pos = page.evaluate(f"{ED}.socketPosition({json.dumps(node)}, '{side}', '{name}')")
    assert pos, (node, side, name)
    return pos


def drag(page, a, b):
    page.mouse.move(a["x"], a["y"])
    page.mouse.down()
    page.mouse.move(b["x"], b["y"], steps=8)
    page.mouse.up()


def link(page, src, out, dst, inp):
    drag(page, socket(page, src, "out", out), socket(page, dst, "in", inp))


def click_node(page, node, shift=False):
    r = page.evaluate(f"{ED}.nodeRect({json.dumps(node)})")
    if shift:
        page.keyboard.down("Shift")
    page.mouse.click(r["x"] + r["width"] / 2, r["y"] + 8)  # the title bar
    if shift:
        page.keyboard.up("Shift")


def preview_src(page):
    return page.get_attribute("#preview", "src")


def test_build_a_material_undo_redo_copy_paste_delete(page):
    box = page.locator("#graph-canvas").bounding_box()
    assert graph(page)["nodes"] == {} and graph(page)["outputs"] == {}
    steps = [graph(page)]

    def step():
        settle(page)
        steps.append(graph(page))

    x0, y0 = box["x"] + 80, box["y"] + 120
    fbm = add_node(page, "fbm", x0, y0)
    step()
    ramp = add_node(page, "color_ramp", x0 + 240, y0)
    step()
    const = add_node(page, "constant", x0, y0 + 260)
    step()
    assert (fbm, ramp, const) == ("fbm", "color_ramp", "constant")
    assert {n["type"] for n in graph(page)["nodes"].values()} == {"fbm", "color_ramp", "constant"}

    # each link changes the preview
    src = preview_src(page)
    link(page, ramp, "color", "@outputs", "diffuse")
    step()
    assert graph(page)["outputs"]["diffuse"] in ("color_ramp", "color_ramp.color")
    assert preview_src(page) != src
    src = preview_src(page)
    link(page, fbm, "value", ramp, "t")
    step()
    assert graph(page)["nodes"]["color_ramp"]["inputs"] == {"t": "fbm"}
    assert preview_src(page) != src
    src = preview_src(page)
    link(page, const, "color", "@outputs", "specular")
    step()
    assert graph(page)["outputs"]["specular"] == "constant.color"
    assert preview_src(page) != src

    # an incompatible link (a color output into fbm's vector input) is refused, with a reason
    before = graph(page)
    link(page, const, "color", fbm, "p")
    page.wait_for_selector("#toast", state="visible")
    reason = page.inner_text("#toast")
    assert "color" in reason and "vector" in reason and "fbm" in reason
    assert graph(page) == before
    # a cycle is refused too: color_ramp.value -> fbm... fbm feeds color_ramp
    link(page, ramp, "value", fbm, "p")
    page.wait_for_function("document.querySelector('#toast').textContent.includes('cycle')")
    assert graph(page) == before

    # undo back to empty, then redo to the end: the same JSON at every step
    for expected in reversed(steps[:-1]):
        page.keyboard.press("Control+z")
        assert graph(page) == expected
    page.keyboard.press("Control+z")  # nothing more to undo
    assert graph(page) == steps[0]
    for i, expected in enumerate(steps[1:]):
        page.keyboard.press("Control+Shift+z" if i % 2 else "Control+y")
        assert graph(page) == expected
    settle(page)

    # copy / paste the two linked nodes: fresh ids, the link between them follows
    click_node(page, fbm)
    click_node(page, ramp, shift=True)
    assert sorted(page.evaluate(f"{ED}.selected()")) == ["color_ramp", "fbm"]
    page.keyboard.press("Control+c")
    page.mouse.move(box["x"] + 80, box["y"] + box["height"] - 200)
    page.keyboard.press("Control+v")
    page.wait_for_function(f"{ED}.nodeIds().length === 5")
    g = graph(page)
    new = sorted(set(g["nodes"]) - set(steps[-1]["nodes"]))
    assert new == ["color_ramp_2", "fbm_2"]
    assert g["nodes"]["color_ramp_2"]["inputs"] == {"t": "fbm_2"}
    assert sorted(page.evaluate(f"{ED}.selected()")) == new
    assert g["outputs"] == steps[-1]["outputs"]
    # delete removes them with their links; the graph is the one before the paste
    page.keyboard.press("Delete")
    page.wait_for_function(f"{ED}.nodeIds().length === 3")
    assert graph(page) == steps[-1]
    page.keyboard.press("Control+z")
    assert sorted(graph(page)["nodes"]) == ["color_ramp", "color_ramp_2", "constant", "fbm",
                                            "fbm_2"]
    page.keyboard.press("Control+y")
    assert graph(page) == steps[-1]
    page.screenshot(path=str(ARTIFACTS / "editor_built.png"))
    assert page.errors == []


def test_link_dragged_into_empty_canvas_adds_a_connected_node(page):
    g = {"texgraph": 1, "nodes": {"k": {"type": "constant"}}, "outputs": {}}
    page.evaluate(f"{ED}.load({json.dumps(g)})")
    settle(page)
    box = page.locator("#graph-canvas").bounding_box()
    drag(page, socket(page, "k", "out", "color"), {"x": box["x"] + box["width"] - 120,
                                                   "y": box["y"] + 80})
    page.wait_for_selector("#node-search", state="visible")
    assert "color" in page.inner_text(".search-title")
    types = page.locator(".search-item").evaluate_all("els => els.map(e => e.dataset.type)")
    # a color output feeds color and float inputs (luminance), never a vector-only node
    assert {"invert", "separate", "hsv_adjust"} <= set(types)
    assert "fbm" not in types and "perlin" not in types
    page.keyboard.type("invert")
    page.keyboard.press("Enter")
    page.wait_for_function(f"{ED}.nodeIds().length === 2")
    assert graph(page)["nodes"]["invert"]["inputs"] == {"value": "k.color"}
    # double-click on empty canvas opens the same box
    page.mouse.dblclick(box["x"] + box["width"] - 60, box["y"] + box["height"] - 60)
    page.wait_for_selector("#node-search", state="visible")
    page.keyboard.press("Escape")
    page.wait_for_selector("#node-search", state="hidden")
    assert page.errors == []


def test_box_select_with_ctrl_drag(page):
    page.select_option("#example", "marble")
    page.wait_for_function(f"{ED}.nodeIds().includes('veins')")
    settle(page)
    rects = [page.evaluate(f"{ED}.nodeRect({json.dumps(i)})") for i in ("veins", "sharp")]
    x0 = min(r["x"] for r in rects) - 10
    y0 = min(r["y"] for r in rects) - 10
    x1 = max(r["x"] + r["width"] for r in rects) + 10
    y1 = max(r["y"] + r["height"] for r in rects) + 10
    page.keyboard.down("Control")
    drag(page, {"x": x0, "y": y0}, {"x": x1, "y": y1})
    page.keyboard.up("Control")
    assert {"veins", "sharp"} <= set(page.evaluate(f"{ED}.selected()"))
    assert "selected:" in page.inner_text("#inspector-scope")
    page.mouse.click(x1 + 200, y1 + 50)  # empty canvas: clears the selection
    assert page.evaluate(f"{ED}.selected()") == []


def test_slider_drag_is_one_undo_step_and_rename_follows_links(page):
    page.select_option("#example", "marble")
    page.wait_for_function(f"{ED}.nodeIds().includes('veins')")
    settle(page)
    start = graph(page)
    click_node(page, "veins")
    slider = page.locator('.node[data-node="veins"] .param[data-param="frequency"] '
                          'input[type=range]')
    b = slider.bounding_box()
    page.mouse.move(b["x"] + 5, b["y"] + b["height"] / 2)
    page.mouse.down()
    for f in (0.3, 0.5, 0.7, 0.9):
        page.mouse.move(b["x"] + b["width"] * f, b["y"] + b["height"] / 2, steps=3)
    page.mouse.up()
    settle(page)
    freq = start["nodes"]["veins"]["params"]["frequency"]
    assert graph(page)["nodes"]["veins"]["params"]["frequency"] != freq
    page.click("#undo")
    assert graph(page) == start
    # rename: links and outputs follow; undo restores
    click_node(page, "veins")
    page.fill("#rename-id", "stone_veins")
    page.press("#rename-id", "Enter")
    page.wait_for_function(f"{ED}.nodeIds().includes('stone_veins')")
    g = graph(page)
    assert "veins" not in g["nodes"]
    refs = json.dumps([{k: v.get("inputs", {}) for k, v in g["nodes"].items()}, g["outputs"]])
    assert "stone_veins" in refs and '"veins' not in refs
    page.click("#undo")
    assert graph(page) == start
    assert page.errors == []


def test_download_then_load_back_is_identical(page, tmp_path):
    page.select_option("#example", "layered")
    page.wait_for_function(f"{ED}.nodeIds().includes('stack')")
    settle(page)
    before = graph(page)
    assert set(before["ui"]["nodes"]) == set(before["nodes"]) | {"@outputs"}
    with page.expect_download() as dl:
        page.click("#download")
    path = tmp_path / "layered.json"
    dl.value.save_as(path)
    saved = json.loads(path.read_text())
    assert saved == before
    page.click("#new")
    page.wait_for_function(f"{ED}.nodeIds().length === 0")
    page.set_input_files("#upload", str(path))
    page.wait_for_function(f"{ED}.nodeIds().includes('stack')")
    assert graph(page) == before
    # moving a node is an edit of the layout only: no new render is asked for
    settle(page)
    renders = page.evaluate(f"{ED}.previews()")
    r = page.evaluate(f"{ED}.nodeRect('stack')")
    drag(page, {"x": r["x"] + 30, "y": r["y"] + 8}, {"x": r["x"] + 30, "y": r["y"] + 60})
    moved = graph(page)
    assert moved["ui"]["nodes"]["stack"]["y"] > before["ui"]["nodes"]["stack"]["y"] + 20
    del moved["ui"]
    assert moved == {k: v for k, v in before.items() if k != "ui"}
    page.wait_for_timeout(300)
    assert page.evaluate(f"{ED}.previews()") == renders
    assert page.errors == []


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_drawn_without_overlap_with_thumbnails(page, name):
    page.select_option("#example", name)
    want = sorted(json.loads((ROOT / "examples" / f"{name}.json").read_text())["nodes"])
    page.wait_for_function(f"JSON.stringify({ED}.nodeIds().sort()) === "
                           f"JSON.stringify({json.dumps(want)})")
    settle(page)
    rects = {i: page.evaluate(f"{ED}.nodeRect({json.dumps(i)})") for i in [*want, "@outputs"]}
    canvas = page.locator("#graph-canvas").bounding_box()
    for i, r in rects.items():
        assert r and r["width"] > 20 and r["height"] > 20, i
        for a, n in (("x", "width"), ("y", "height")):  # fit-to-view: on screen
            assert canvas[a] - 1 <= r[a] and r[a] + r[n] <= canvas[a] + canvas[n] + 1, i
    ids = list(rects)
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            ra, rb = rects[ids[a]], rects[ids[b]]
            apart = (ra["x"] + ra["width"] <= rb["x"] or rb["x"] + rb["width"] <= ra["x"]
                     or ra["y"] + ra["height"] <= rb["y"] or rb["y"] + rb["height"] <= ra["y"])
            assert apart, (name, ids[a], ids[b])
    # every on-screen node with an output gets its thumbnail
    page.wait_for_function(f"{ED}.thumbnails().length >= {len(want)}", timeout=60_000)
    assert set(page.evaluate(f"{ED}.thumbnails()")) >= set(want)
    if name == "layered":
        page.screenshot(path=str(ARTIFACTS / "editor_layered.png"))
    assert page.errors == []


def test_graphs_the_engine_rejects_are_drawn_with_their_problems(page):
    bad = {"texgraph": 1, "nodes": {
        "a": {"type": "fbm", "params": {"octaves": -3}},
        "b": {"type": "nosuch"},
        "c": {"type": "color_ramp", "inputs": {"t": "ghost.value"}},
        "d": {"type": "invert", "inputs": {"value": "a"}}},
        "outputs": {"diffuse": "c", "height": "d"}}
    page.evaluate(f"{ED}.load({json.dumps(bad)})")
    page.wait_for_function(f"Object.keys({ED}.problems()).length >= 3", timeout=30_000)
    problems = page.evaluate(f"{ED}.problems()")
    assert {"a", "b", "c"} <= set(problems), problems
    assert "octaves" in " ".join(problems["a"])
    assert sorted(page.evaluate(f"{ED}.nodeIds()")) == ["a", "b", "c", "d"]
    # still editable: fix the octaves through the inspector, the mark on a goes away
    click_node(page, "a")
    box = page.locator('.node[data-node="a"] .param[data-param="octaves"] input[type=number]')
    box.fill("4")
    box.press("Enter")
    page.wait_for_function(f"!('a' in {ED}.problems())", timeout=30_000)
    g = graph(page)
    assert g["nodes"]["c"]["inputs"] == {"t": "ghost.value"}  # a dangling link is kept
    for junk in ("not json", "[1, 2]", "null"):
        page.evaluate(f"{ED}.load({junk if junk != 'not json' else json.dumps(junk)})")
        settle(page)
    assert page.errors == []


def test_without_the_canvas_library_the_page_says_what_is_missing(url, page):
    context = page.context.browser.new_context(viewport={"width": 1440, "height": 920})
    try:
        pg = context.new_page()
        errors = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.route("**/node_modules/**", lambda route: route.fulfill(status=404, body="missing"))
        pg.goto(url + "/#example=marble")
        msg = pg.locator("#canvas-missing")
        msg.wait_for(state="visible", timeout=30_000)
        assert "@comfyorg/litegraph" in msg.inner_text() and "make run" in msg.inner_text()
        # the inspector, JSON panel and preview still work
        pg.wait_for_selector('.node[data-node="veins"]')
        pg.wait_for_function("document.querySelector('#preview').src.startsWith('data:')",
                             timeout=60_000)
        assert pg.evaluate(f"{ED}.nodeIds()") == ["veins", "sharp", "tint"]
        assert errors == []
    finally:
        context.close()


def test_an_edit_rebakes_only_the_thumbnails_downstream_of_it(page):
    page.select_option("#example", "marble")  # veins -> sharp -> tint
    page.wait_for_function(f"{ED}.nodeIds().includes('tint')")
    page.wait_for_function(f"{ED}.thumbnails().length === 3", timeout=60_000)
    baked: list[str] = []

    def seen(request):
        if request.url.endswith("/api/bake") and request.post_data:
            node = json.loads(request.post_data).get("node")
            if node:
                baked.append(node)

    page.on("request", seen)
    try:
        edits = (("tint", "interpolation", None, ["tint"]),
                 ("veins", "frequency", "5.5", ["veins", "sharp", "tint"]))
        for node, param, value, expect in edits:
            baked.clear()
            click_node(page, node)
            row = f'.node[data-node="{node}"] .param[data-param="{param}"]'
            if value is None:
                options = page.locator(f"{row} select option").evaluate_all(
                    "os => os.map(o => o.value)")
                current = page.locator(f"{row} select").input_value()
                page.select_option(f"{row} select", next(o for o in options if o != current))
            else:
                page.fill(f"{row} input[type=number]", value)
                page.press(f"{row} input[type=number]", "Enter")
            settle(page)
            page.wait_for_function(f"{ED}.thumbnails().length === 3")
            page.wait_for_timeout(800)  # the thumbnail pump polls every 300 ms
            assert sorted(baked) == sorted(expect), (node, baked)
    finally:
        page.remove_listener("request", seen)
    assert page.errors == []


def test_unlink_and_move_are_undoable_steps(page):
    page.select_option("#example", "marble")
    page.wait_for_function(f"{ED}.nodeIds().includes('tint')")
    settle(page)
    start = graph(page)
    assert start["nodes"]["sharp"]["inputs"] == {"value": "veins"}
    box = page.locator("#graph-canvas").bounding_box()
    # drag the link's end off sharp's input into empty canvas: unlinked
    drag(page, socket(page, "sharp", "in", "value"), {"x": box["x"] + 40,
                                                       "y": box["y"] + box["height"] - 40})
    page.wait_for_function(f"!('value' in ({ED}.graph().nodes.sharp.inputs || {{}}))")
    assert page.is_hidden("#node-search")  # dragging a link off is not an add
    page.keyboard.press("Control+z")
    assert graph(page) == start
    r = page.evaluate(f"{ED}.nodeRect('tint')")
    drag(page, {"x": r["x"] + 30, "y": r["y"] + 8}, {"x": r["x"] + 90, "y": r["y"] + 50})
    assert graph(page)["ui"]["nodes"]["tint"] != start["ui"]["nodes"]["tint"]
    page.keyboard.press("Control+z")
    assert graph(page) == start
    page.keyboard.press("Control+Shift+z")
    assert graph(page)["ui"]["nodes"]["tint"] != start["ui"]["nodes"]["tint"]
    assert page.errors == []


def test_export_menu_downloads_the_export(page, tmp_path):
    import zipfile

    page.select_option("#example", "marble")
    page.wait_for_function(f"{ED}.nodeIds().includes('tint')")
    page.click("#export-menu summary")
    page.select_option("#export-format", "textures")
    assert page.is_hidden("#export-geometry") and page.is_visible("#export-normal")
    page.select_option("#export-size", "256")
    with page.expect_download() as dl:
        page.click("#export-run")
    assert dl.value.suggested_filename == "marble-textures.zip"
    path = tmp_path / "set.zip"
    dl.value.save_as(path)
    assert "marble/marble_basecolor.png" in zipfile.ZipFile(path).namelist()
    page.wait_for_function("document.querySelector('#export-status').textContent"
                           ".startsWith('exported')")
    page.click("#export-menu summary")  # close the menu
    assert page.errors == []
