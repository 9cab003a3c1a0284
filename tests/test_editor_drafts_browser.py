"""Unsaved edits survive a reload and a closed tab (issue 18 section 1; web/drafts.js), in a
real browser: an edit is kept in the browser's storage, the page offers it at start-up, and
restoring gives exactly the edited graph; a load alone keeps nothing, discarding and
downloading drop the draft."""

from __future__ import annotations

import json

import pytest
from browser_support import browser_page, service

pytestmark = pytest.mark.xdist_group("browser")
ED = "window.texgraphEditor"
KEPT = "JSON.parse(localStorage.getItem('texgraph:draft') || 'null')"


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    with service(tmp_path_factory.mktemp("drafts")) as u:
        yield u


def ready(page, url, where):
    page.goto(url + where)
    page.wait_for_function(f"{ED} && {ED}.canvas", timeout=60_000)
    page.evaluate(f"{ED}.ready()")


def test_unsaved_edits_survive_a_reload_and_a_closed_tab(url, tmp_path):
    with browser_page(url + "/#example=marble", downloads=True) as pg:
        ready(pg, url, "/#example=marble")
        assert pg.is_hidden("#draft")
        pg.wait_for_timeout(400)
        assert pg.evaluate(KEPT) is None  # loading an example is not an edit
        g = pg.evaluate(f"{ED}.graph()")
        g["nodes"]["veins"]["params"]["frequency"] = 7.25
        pg.fill("#json", json.dumps(g, indent=2))
        pg.wait_for_function(f"({KEPT} || {{}}).graph?.nodes?.veins?.params?.frequency === 7.25")
        edited = pg.evaluate(f"{ED}.graph()")
        assert pg.evaluate(KEPT)["graph"] == edited

        pg.reload()  # a reload: the example opens, and the draft is offered
        pg.wait_for_function(f"{ED} && {ED}.canvas", timeout=60_000)
        pg.wait_for_selector("#draft", state="visible")
        assert "marble" in pg.text_content("#draft-text")
        pg.click("#draft-restore")
        pg.wait_for_function(f"{ED}.graph().nodes.veins.params.frequency === 7.25")
        assert pg.evaluate(f"{ED}.graph()") == edited
        assert pg.is_hidden("#draft")

        assert pg.errors == []
        tab = pg.context.new_page()  # the first tab closed, a new one opened
        errors: list[str] = []
        tab.on("pageerror", lambda e: errors.append(str(e)))
        pg.close()
        ready(tab, url, "/#example=wood")
        tab.wait_for_selector("#draft", state="visible")
        tab.click("#draft-restore")
        tab.wait_for_function(f"{ED}.graph().nodes.veins?.params?.frequency === 7.25")
        assert tab.evaluate(f"{ED}.graph()") == edited

        with tab.expect_download() as dl:  # saved: nothing unsaved is left
            tab.click("#download")
        dl.value.save_as(tmp_path / "m.json")
        assert json.loads((tmp_path / "m.json").read_text()) == edited
        assert tab.evaluate(KEPT) is None

        g["nodes"]["veins"]["params"]["frequency"] = 3.5  # a new edit, then discarded
        tab.fill("#json", json.dumps(g, indent=2))
        tab.wait_for_function(f"({KEPT} || {{}}).graph?.nodes?.veins?.params?.frequency === 3.5")
        tab.reload()
        tab.wait_for_selector("#draft", state="visible")
        tab.click("#draft-discard")
        assert tab.is_hidden("#draft") and tab.evaluate(KEPT) is None
        tab.reload()
        tab.wait_for_function(f"{ED} && {ED}.canvas", timeout=60_000)
        tab.wait_for_timeout(300)
        assert tab.is_hidden("#draft")
        assert errors == []
