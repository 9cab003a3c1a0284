"""The page's workspace files in a real browser (issue 18 section 1; web/files.js,
web/workspace.js): two browser contexts (two users: separate storage) editing one file never
lose an edit silently (the second save gets the conflict dialog: save as, overwrite or
reload); unsaved edits of a workspace file survive a closed tab and restore onto the file
and version they were based on, and two tabs on two files keep both drafts; a file that no
longer validates, or is not JSON, opens as it is with its errors shown and is never
rewritten; the files dialog lists (with thumbnails), opens, renames and deletes; textures
uploaded through the page land in assets/; and a service SIGKILLed again and again while
the page saves leaves the old or the new file, never a truncated one."""

from __future__ import annotations

import contextlib
import json
import random
import time

import pytest
from browser_support import ARGS, CHROMIUM, browser_page, service

from server.process import free_port
from texgraph.resources import data_dir

pytestmark = pytest.mark.xdist_group("browser")
ED = "window.texgraphEditor"
ROUNDS = 6  # service kills while the page saves
MARBLE = json.loads((data_dir("examples") / "marble.json").read_text())


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    with service(tmp_path_factory.mktemp("workspace")) as u:
        yield u


def put(url, name: str, graph) -> bytes:
    data = (graph if isinstance(graph, str) else json.dumps(graph, indent=2)).encode()
    path = url.workspace / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def on_disk(url, name: str) -> dict:
    return json.loads((url.workspace / name).read_text())


def ready(page, url, where="/#example=marble"):
    page.goto(url + where)
    page.wait_for_function(f"{ED} && {ED}.canvas && {ED}.file()", timeout=60_000)
    page.evaluate(f"{ED}.ready()")


def open_in_dialog(page, path: str):
    """Open `path` as a user does: files, then its name in the list."""
    page.click("#files-open")
    page.click(f"#files-list tr[data-path='{path}'] button.link")
    page.wait_for_function(f"{ED}.file().path === {json.dumps(path)}")
    assert page.is_hidden("#files")
    page.evaluate(f"{ED}.ready()")


def edit(page, node: str, param: str, value):
    """An edit typed in the JSON panel (an undoable edit, as the canvas's are)."""
    g = page.evaluate(f"{ED}.graph()")
    g["nodes"][node]["params"][param] = value
    page.fill("#json", json.dumps(g, indent=2))
    page.wait_for_function(f"{ED}.graph().nodes.{node}.params.{param} === {json.dumps(value)} "
                           f"&& {ED}.file().dirty")
    return page.evaluate(f"{ED}.graph()")


def saved(page):
    page.wait_for_function(f"!{ED}.file().dirty", timeout=30_000)


@contextlib.contextmanager
def two_users(url):
    """Two pages in separate browser contexts (own storage, as two users or profiles)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        pages = []
        for _ in range(2):
            ctx = browser.new_context(viewport={"width": 1440, "height": 920})
            pg = ctx.new_page()
            pg.errors = []  # type: ignore[attr-defined]
            pg.on("pageerror", lambda e, pg=pg: pg.errors.append(str(e)))
            pages.append(pg)
        try:
            yield pages
        finally:
            browser.close()


def test_two_users_on_one_file_never_lose_an_edit(url):
    put(url, "shared.json", MARBLE)
    with two_users(url) as (a, b):
        for pg in (a, b):
            ready(pg, url)
            open_in_dialog(pg, "shared.json")
        mine_a = edit(a, "veins", "frequency", 6.5)
        mine_b = edit(b, "veins", "amplitude", 2.25)
        a.click("#save")
        saved(a)
        assert on_disk(url, "shared.json") == mine_a

        b.click("#save")  # based on the version A replaced: refused, and B is asked
        b.wait_for_selector("#conflict", state="visible")
        assert "saved by someone else" in b.text_content("#conflict-text")
        assert on_disk(url, "shared.json") == mine_a
        assert b.evaluate(f"{ED}.file().dirty") and b.evaluate(f"{ED}.graph()") == mine_b
        b.click("#conflict-save-as")
        b.wait_for_selector("#ask", state="visible")
        assert b.input_value("#ask-input") == "shared-mine.json"
        b.click("#ask-ok")
        b.wait_for_function(f"{ED}.file().path === 'shared-mine.json'")
        saved(b)
        assert on_disk(url, "shared.json") == mine_a  # both edits kept
        assert on_disk(url, "shared-mine.json") == mine_b

        # B goes back to the shared file and overwrites A's next version knowingly
        open_in_dialog(b, "shared.json")
        assert b.evaluate(f"{ED}.graph()") == mine_a
        mine_a = edit(a, "veins", "octaves", 4)
        a.click("#save")
        saved(a)
        mine_b = edit(b, "veins", "gain", 0.6)
        b.click("#save")
        b.wait_for_selector("#conflict", state="visible")
        b.click("#conflict-overwrite")
        saved(b)
        assert on_disk(url, "shared.json") == mine_b

        # A, now behind, edits and saves: refused; A reloads theirs (B's)
        edit(a, "veins", "scale", 2.5)
        a.click("#save")
        a.wait_for_selector("#conflict", state="visible")
        a.click("#conflict-reload")
        a.wait_for_function(f"!{ED}.file().dirty && {ED}.graph().nodes.veins.params.gain === 0.6")
        assert a.evaluate(f"{ED}.graph()") == mine_b == on_disk(url, "shared.json")
        assert a.errors == [] and b.errors == []


def test_unsaved_edits_of_a_file_restore_onto_its_version(url):
    put(url, "draft.json", MARBLE)
    with browser_page(url) as pg:
        ready(pg, url)
        open_in_dialog(pg, "draft.json")
        etag = pg.evaluate(f"{ED}.file().etag")
        edited = edit(pg, "veins", "frequency", 9.5)
        pg.wait_for_function("(JSON.parse(localStorage.getItem('texgraph:draft:file:draft.json'"
                             ")) || {}).graph?.nodes?.veins?.params?.frequency === 9.5")
        tab = pg.context.new_page()
        pg.close()  # the tab closed without saving
        tab.on("pageerror", lambda e: pytest.fail(str(e)))
        ready(tab, url)
        tab.wait_for_selector("#draft", state="visible")
        assert "draft.json" in tab.text_content("#draft-text")
        tab.click("#draft-restore")
        tab.wait_for_function(f"{ED}.file().path === 'draft.json' && {ED}.file().dirty")
        assert tab.evaluate(f"{ED}.graph()") == edited
        assert tab.evaluate(f"{ED}.file().etag") == etag  # based on the version it was
        assert on_disk(url, "draft.json") == MARBLE  # nothing saved without asking
        tab.keyboard.press("Control+s")
        saved(tab)
        assert on_disk(url, "draft.json") == edited
        assert tab.evaluate("Object.keys(localStorage)") == []  # saved: no draft left
        assert tab.input_value("#example") == ""  # no example is open
        tab.reload()  # the address names the file: a reload reopens it
        tab.wait_for_function(f"{ED} && {ED}.file()?.path === 'draft.json'", timeout=60_000)
        assert tab.evaluate(f"{ED}.graph()") == edited and "#file=draft.json" in tab.url


def test_two_tabs_on_two_files_keep_both_drafts(url):
    put(url, "one.json", MARBLE)
    put(url, "two.json", MARBLE)
    with browser_page(url) as first:
        ready(first, url)
        second = first.context.new_page()  # the same browser profile: one storage
        ready(second, url)
        open_in_dialog(first, "one.json")
        open_in_dialog(second, "two.json")
        one = edit(first, "veins", "frequency", 1.5)
        first.wait_for_timeout(400)
        two = edit(second, "veins", "frequency", 2.5)
        second.wait_for_function("Object.keys(localStorage).length === 2")
        tab = first.context.new_page()
        first.close()
        second.close()
        ready(tab, url)
        tab.wait_for_selector("#draft", state="visible")
        rows = tab.locator("#draft .draft-row")
        assert rows.count() == 2
        assert "two.json" in rows.nth(0).inner_text()  # newest first
        assert "one.json" in rows.nth(1).inner_text()
        rows.nth(1).locator("button:text('restore')").click()
        tab.wait_for_function(f"{ED}.file().path === 'one.json' && {ED}.file().dirty")
        assert tab.evaluate(f"{ED}.graph()") == one
        tab.click("#save")
        saved(tab)
        assert on_disk(url, "one.json") == one
        assert tab.locator("#draft .draft-row").count() == 1  # two.json's is still offered
        tab.click("#draft-restore")
        tab.wait_for_function(f"{ED}.file().path === 'two.json' && {ED}.file().dirty")
        assert tab.evaluate(f"{ED}.graph()") == two
        assert tab.is_hidden("#draft")
        tab.click("#save")
        saved(tab)
        assert on_disk(url, "two.json") == two
        assert tab.evaluate("Object.keys(localStorage)") == []


def test_files_that_do_not_validate_open_as_they_are(url):
    broken = put(url, "broken.json", '{"texgraph": 1, "nodes": {"a": {"type": "perlin",,}}}')
    wrong = {"texgraph": 1, "nodes": {"n": {"type": "perlin", "params": {"octaves": "many"}}},
             "outputs": {"diffuse": "n"}, "ui": {"nodes": {"n": {"x": 40, "y": 80}}}}
    wrong_bytes = put(url, "wrong.json", json.dumps(wrong, indent=3))
    with browser_page(url) as pg:
        ready(pg, url)
        pg.click("#files-open")
        pg.wait_for_selector("#files-list tr[data-path='wrong.json'] .badge.invalid")
        pg.wait_for_selector("#files-list tr[data-path='broken.json'] .badge.invalid")
        pg.click("#files-list tr[data-path='wrong.json'] button.link")
        pg.wait_for_function(f"{ED}.file().path === 'wrong.json'")
        assert pg.input_value("#json") == wrong_bytes.decode()  # the file as it is
        pg.wait_for_function(f"Object.keys({ED}.problems()).includes('n')", timeout=30_000)
        assert "octaves" in json.dumps(pg.evaluate(f"{ED}.problems()")["n"])

        assert pg.evaluate(f"{ED}.open('broken.json')")
        assert pg.input_value("#json") == broken.decode()
        assert "not valid JSON" in pg.text_content("#json-status")
        pg.click("#save")  # saving the unfixed text: refused, the file stays as it was
        pg.wait_for_function("document.querySelector('#file-state').textContent"
                             ".includes('not saved')")
        pg.wait_for_timeout(500)
        assert (url.workspace / "broken.json").read_bytes() == broken
        assert (url.workspace / "wrong.json").read_bytes() == wrong_bytes
        fixed = broken.decode().replace(",,", "")
        pg.fill("#json", fixed)
        pg.wait_for_function(f"{ED}.file().dirty && {ED}.graph().nodes.a")
        pg.click("#save")
        saved(pg)
        # the fixed graph as the editor holds it (with the layout it gave the node)
        assert on_disk(url, "broken.json") == pg.evaluate(f"{ED}.graph()")
        assert on_disk(url, "broken.json")["nodes"] == json.loads(fixed)["nodes"]
        assert pg.errors == []


def test_the_files_dialog_renames_deletes_and_uploads(url, tmp_path):
    from PIL import Image

    put(url, "old/name.json", MARBLE)
    image = tmp_path / "bricks.png"
    Image.new("RGB", (16, 8), (180, 60, 40)).save(image)
    with browser_page(url) as pg:
        pg.on("dialog", lambda d: pytest.fail(f"a browser dialog: {d.message}"))
        ready(pg, url)
        pg.click("#files-open")
        row = "#files-list tr[data-path='old/name.json']"
        pg.wait_for_function(f"document.querySelector(\"{row} img\")?.naturalWidth === 64",
                             timeout=60_000)  # the thumbnail: a render of the graph
        pg.click(f"{row} button:text('rename')")
        pg.fill("#ask-input", "new/name")
        pg.click("#ask-ok")
        pg.wait_for_selector("#files-list tr[data-path='new/name.json']")
        assert not (url.workspace / "old/name.json").exists()
        assert on_disk(url, "new/name.json") == MARBLE
        pg.click("#files-list tr[data-path='new/name.json'] button:text('delete')")
        pg.click("#ask-ok")
        pg.wait_for_selector("#files-list tr[data-path='new/name.json']", state="detached")
        assert not (url.workspace / "new/name.json").exists()

        pg.set_input_files("#asset-file", str(image))
        pg.wait_for_selector("#assets-list li[data-name='assets/bricks.png']")
        assert (url.workspace / "assets/bricks.png").read_bytes() == image.read_bytes()
        pg.click("#files-close")

        # the image node's "upload" stores the file and names it in the param
        g = {"texgraph": 1, "nodes": {"tex": {"type": "image", "params": {
            "source": "data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAAC"
                      "0lEQVR42mNk+A8AAQUBAScY42YAAAAASUVORK5CYII="}}},
             "outputs": {"diffuse": "tex"}}
        pg.evaluate(f"g => {ED}.load(g)", g)
        pg.evaluate(f"{ED}.ready()")
        up = pg.locator("article.node[data-node=tex] input[type=file]").nth(1)  # embed, upload
        other = tmp_path / "other" / "bricks.png"
        other.parent.mkdir()
        Image.new("RGB", (8, 8), (20, 90, 200)).save(other)  # a different file, same name
        up.set_input_files(str(other))
        pg.wait_for_function(f"{ED}.graph().nodes.tex.params.source === 'assets/bricks-2.png'")
        assert (url.workspace / "assets/bricks-2.png").read_bytes() == other.read_bytes()
        assert (url.workspace / "assets/bricks.png").read_bytes() == image.read_bytes()
        pg.evaluate(f"{ED}.ready()")
        assert pg.inner_text("#errors").strip() == ""
        assert pg.errors == []


def test_a_service_killed_while_the_page_saves_leaves_old_or_new(tmp_path):
    """SIGKILL the service while the page saves a 4 MB graph over and over, ROUNDS times,
    at points spread over a save's duration (from the PUT on its way): each time the file is
    a whole version the page sent (never truncated), at least the last one the service
    confirmed, and the workspace holds no temporary file once the service is back."""
    workspace = tmp_path / "ws"
    workspace.mkdir()
    g = dict(MARBLE, description="v0 " + "x" * (4 << 20))
    (workspace / "big.json").write_text(json.dumps(g))
    port, rng = free_port(), random.Random(18)
    confirmed, cut_short = 0, 0
    for round_ in range(ROUNDS):
        run = tmp_path / f"run{round_}"
        run.mkdir()
        with service(run, workspace=workspace, port=port) as url:
            assert not list(workspace.rglob("*.tmp"))  # a killed save's temp file: swept
            with browser_page(url) as pg:
                ready(pg, url)
                assert pg.evaluate(f"{ED}.open('big.json')")
                pg.evaluate("""start => {
                  const ed = window.texgraphEditor;
                  window.sent = []; window.confirmed = [];
                  (async () => {
                    for (let i = start; ; i++) {
                      const g = ed.graph();
                      const d = g.description;
                      g.description = `v${i} ` + d.slice(d.indexOf(" ") + 1);
                      ed.load(g);
                      window.sent.push(i);
                      const t0 = performance.now();
                      if (await ed.save()) {
                        window.confirmed.push(i);
                        window.saveMs = performance.now() - t0;
                      }
                    }
                  })();
                }""", round_ * 1000 + 1)
                pg.wait_for_function("window.confirmed.length >= 1", timeout=60_000)
                took = pg.evaluate("window.saveMs") / 1000
                with pg.expect_request(lambda r: r.method == "PUT"):
                    pass  # a save on its way: the kill lands in its read, parse or write
                time.sleep(took * (round_ + rng.random()) / ROUNDS)
                url.process.kill()
                sent = pg.evaluate("window.sent")
                acked = pg.evaluate("window.confirmed")
        cut_short += bool(list(workspace.rglob(".big.json.*.tmp")))  # killed mid-write
        text = (workspace / "big.json").read_text()
        doc = json.loads(text)  # whole: it parses
        version = int(doc["description"].split(" ", 1)[0][1:])
        assert version in sent or version == confirmed, (version, sent[-3:])
        assert version >= max(acked), (version, acked[-3:])
        assert len(doc["description"]) == len(g["description"]) - 1 + len(str(version))
        confirmed = version
    # Most kills land while the service reads and parses the body (the write itself is a
    # few ms of a save's time here); tests/test_server_files.py kills a tight writer loop
    # inside its writes.
    print(f"{cut_short} of {ROUNDS} kills landed inside a write; a save took "
          f"{took * 1000:.0f} ms")
