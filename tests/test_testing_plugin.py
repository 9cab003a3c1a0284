"""texgraph's pytest plugin as a user meets it (issue 19 section 1; texgraph/testing/): a user
test file, written here into a fresh folder and run by pytest in a subprocess (the plugin
loaded through its pytest11 entry point, nothing private imported), exercises every fixture
and option: a missing golden fails and says how to write it; --texgraph-update writes it (also
under pytest-xdist, reported by the controller); the same graph then passes; a deliberate
change fails with the numbers, the worst pixel and expected / actual / diff images in
--texgraph-artifacts' folder; --texgraph-validate reports each invalid graph file with its
node and param; *.texgraph.json files are collected on their own. The metric's CIELAB is
checked against published sRGB values."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import texgraph
from texgraph.testing import Tolerance, linear_to_lab

pytest_plugins = ["pytester"]

GRAPH = {"texgraph": 1, "name": "tiles",
         "nodes": {"f": {"type": "fbm", "params": {"scale": 4.0, "octaves": 3}},
                   "ramp": {"type": "color_ramp", "inputs": {"t": "f"}}},
         "outputs": {"diffuse": "ramp", "height": "f"}}

USER_TESTS = '''
import json
from pathlib import Path

from texgraph.testing import assert_bake_matches, assert_render_matches

HERE = Path(__file__).parent


def graph():
    return json.loads((HERE / "tiles.json").read_text())


def test_tiles_bake(texgraph_engine):
    assert_bake_matches(graph(), "golden/tiles", size=(24, 16), engine=texgraph_engine)
    assert texgraph_engine.last is not None and texgraph_engine.last.nodes_evaluated >= 2


def test_tiles_render():
    assert_render_matches("tiles.json", "golden/tiles", size=(20, 20),
                          tolerance={"max_abs": 2e-3, "delta_e": 0.5})
'''


@pytest.fixture(scope="module", autouse=True)
def loaded_kernels():
    """Bake and render once here, so that numba's lazily imported modules are loaded before
    the in-process runs (pytester removes the modules a run imports afterwards, and numba's
    registries cannot be imported twice)."""
    texgraph.bake(GRAPH, 8, 8)
    texgraph.render(GRAPH, None, 8, 8, output="linear")


@pytest.fixture
def user(pytester):
    pytester.makefile(".json", tiles=json.dumps(GRAPH))
    pytester.makepyfile(test_user=USER_TESTS)
    return pytester


def run(pytester, *args):
    """pytest in this process (the plugin loaded by its entry point, as in any session;
    the kernels already loaded), or in a subprocess for xdist's workers."""
    if "-n" in args:
        return pytester.runpytest_subprocess("-p", "no:cacheprovider", *args)
    return pytester.runpytest_inprocess("-p", "no:cacheprovider", *args)


def test_missing_update_pass_then_a_deliberate_change_fails_with_pictures(user):
    missing = run(user)
    missing.assert_outcomes(failed=2)
    out = missing.stdout.str()
    assert "no golden for diffuse, height" in out and "--texgraph-update" in out
    assert "no golden for render" in out

    written = run(user, "--texgraph-update")
    written.assert_outcomes(passed=2)
    golden = user.path / "golden" / "tiles"
    names = sorted(p.name for p in golden.iterdir())
    assert names == ["diffuse.npy", "diffuse.png", "height.npy", "height.png", "render.npy",
                     "render.png"]
    assert "texgraph goldens written" in written.stdout.str()
    baked = texgraph.bake(GRAPH, 24, 16)
    assert np.array_equal(np.load(golden / "diffuse.npy"), baked["diffuse"])  # exact values
    assert Image.open(golden / "diffuse.png").size == (24, 16)

    run(user).assert_outcomes(passed=2)  # the same graph: passes

    changed = dict(GRAPH, nodes=dict(GRAPH["nodes"], f={"type": "fbm", "params": {
        "scale": 4.0, "octaves": 3, "gain": 0.62}}))
    (user.path / "tiles.json").write_text(json.dumps(changed))
    artifacts = user.path / "report"
    failed = run(user, "--texgraph-artifacts", str(artifacts))
    failed.assert_outcomes(failed=2)
    out = failed.stdout.str()
    assert re.search(r"diffuse: max abs [0-9.e-]+, RMSE [0-9.e-]+, max ΔE\*ab [0-9.e-]+; worst "
                     r"pixel \(x=\d+, y=\d+\): expected \(", out), out
    assert "height: max abs" in out and "exceeds the tolerance 0.002" in out
    assert "texgraph mismatches: expected / actual / diff images" in out
    folders = sorted(p.name for p in artifacts.iterdir())
    assert folders == ["test_user.py_test_tiles_bake", "test_user.py_test_tiles_render"]
    bake_dir = artifacts / "test_user.py_test_tiles_bake"
    assert str(bake_dir) in out
    for ch in ("diffuse", "height"):
        files = sorted(p.name for p in (bake_dir / ch).iterdir())
        assert files == ["actual.npy", "actual.png", "diff.png", "expected.png"]
    actual = np.load(bake_dir / "height" / "actual.npy")
    assert np.array_equal(actual, texgraph.bake(changed, 24, 16)["height"])
    diff = np.asarray(Image.open(bake_dir / "height" / "diff.png"))
    expected = np.load(golden / "height.npy")
    worst = np.unravel_index(np.argmax(np.abs(actual - expected)), actual.shape)
    assert diff[worst][0] == 255 and diff.min() < 255  # scaled: the worst pixel is white
    m = re.search(r"height: max abs ([0-9.e-]+)", out)
    assert float(m.group(1)) == pytest.approx(np.abs(actual - expected).max(), rel=1e-2)


def test_a_channel_the_graph_no_longer_sets_fails_until_updated(user):
    run(user, "--texgraph-update").assert_outcomes(passed=2)
    fewer = dict(GRAPH, outputs={"diffuse": "ramp"})  # height dropped
    (user.path / "tiles.json").write_text(json.dumps(fewer))
    stale = run(user, "-k", "bake")
    stale.assert_outcomes(failed=1, deselected=1)
    assert "holds height, which the graph no longer sets" in stale.stdout.str()
    run(user, "-k", "bake", "--texgraph-update").assert_outcomes(passed=1, deselected=1)
    assert not (user.path / "golden" / "tiles" / "height.npy").exists()
    assert (user.path / "golden" / "tiles" / "render.npy").exists()  # the render's is kept
    run(user, "-k", "bake").assert_outcomes(passed=1, deselected=1)
    render = run(user, "-k", "render")  # without the bump the preview differs: caught too
    render.assert_outcomes(failed=1, deselected=1)
    assert "render: max abs" in render.stdout.str()


def test_update_under_xdist_is_reported_by_the_controller(user):
    result = run(user, "-n", "2", "--texgraph-update")
    result.assert_outcomes(passed=2)
    out = result.stdout.str()
    assert "texgraph goldens written" in out
    for name in ("diffuse.npy", "height.npy", "render.npy"):
        assert str(user.path / "golden" / "tiles" / name) in out
    run(user).assert_outcomes(passed=2)


def test_validate_reports_each_invalid_file_with_node_and_param(pytester):
    graphs = pytester.mkdir("graphs")
    (graphs / "good.json").write_text(json.dumps(GRAPH))
    (graphs / "nested").mkdir()
    bad = {"texgraph": 1, "nodes": {"f": {"type": "fbm", "params": {"octaves": "many"}},
                                    "x": {"type": "no_such_node"}},
           "outputs": {"diffuse": "f"}}
    (graphs / "nested" / "bad.json").write_text(json.dumps(bad))
    (graphs / "notes.txt").write_text("not a graph")
    result = run(pytester, "--texgraph-validate", str(graphs))
    result.assert_outcomes(passed=1, failed=1)
    out = result.stdout.str()
    assert "bad.json: 2 problems" in out
    assert "node 'f': params.octaves" in out and "node 'x'" in out and "no_such_node" in out

    # a file named *.texgraph.json is collected wherever pytest collects
    pytester.makefile(".texgraph.json", lonely=json.dumps(bad))
    pytester.makepyfile(test_other="def test_nothing():\n    pass\n")
    alone = run(pytester, "lonely.texgraph.json", "test_other.py")
    alone.assert_outcomes(passed=1, failed=1)
    assert "lonely.texgraph.json: 2 problems" in alone.stdout.str()
    missing = run(pytester, "--texgraph-validate", "nowhere")
    assert missing.ret == pytest.ExitCode.USAGE_ERROR
    assert "nowhere does not exist" in missing.stderr.str()


def test_the_documented_user_test_file_runs_as_written(pytester):
    """docs/testing.md's complete test file, copied from the page, on copies of two examples
    laid out as the page says: it fails with no goldens, writes them, then passes."""
    from texgraph.resources import data_dir

    page = (Path(__file__).resolve().parent.parent / "docs" / "testing.md").read_text()
    code = re.search(r"`tests/test_materials.py`:\n\n```python\n(.*?)```", page, re.S).group(1)
    materials = pytester.mkdir("materials")
    examples = data_dir("examples")
    (materials / "marble.json").write_bytes((examples / "marble.json").read_bytes())
    (materials / "oak.json").write_bytes((examples / "wood.json").read_bytes())
    pytester.mkdir("tests")
    (pytester.path / "tests" / "test_materials.py").write_text(code)
    run(pytester, "tests").assert_outcomes(failed=4)
    run(pytester, "tests", "--texgraph-update").assert_outcomes(passed=4)
    assert (pytester.path / "tests" / "golden" / "marble_dark" / "diffuse.npy").is_file()
    run(pytester, "tests").assert_outcomes(passed=4)


def test_lab_matches_published_srgb_values():
    # sRGB primaries and white in CIELAB (D65), e.g. Lindbloom's calculator / the CSS Color 4
    # sample values: white (100, 0, 0), red (53.24, 80.09, 67.20), green (87.73, -86.18,
    # 83.18), blue (32.30, 79.19, -107.86), mid grey 0.5 linear (76.07, 0, 0)
    rgb = np.array([[1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0.5]])
    lab = linear_to_lab(rgb)
    want = [[100, 0, 0], [53.24, 80.09, 67.20], [87.73, -86.18, 83.18],
            [32.30, 79.19, -107.86], [76.07, 0, 0]]
    assert np.allclose(lab, want, atol=0.02)


def test_tolerance_forms():
    assert Tolerance.of(None) == Tolerance()
    assert Tolerance.of(0.01) == Tolerance(max_abs=0.01, rmse=None)
    assert Tolerance.of({"delta_e": 1}) == Tolerance(delta_e=1.0)
    with pytest.raises(ValueError, match="unknown tolerance field"):
        Tolerance.of({"maxabs": 1})
