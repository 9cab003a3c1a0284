"""Every example graph bakes and renders; each does what its description promises."""

from pathlib import Path

import numpy as np
import pytest

import texgraph
from texgraph.core.context import points_context
from texgraph.core.engine import Engine

EX = Path(__file__).resolve().parent.parent / "examples"
NAMES = sorted(p.stem for p in EX.glob("*.json"))


def test_at_least_the_six_issue_materials_exist():
    assert {"marble", "wood", "planet", "clouds", "layered", "stone"} <= set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_example_bakes_and_renders_finite(name):
    g = texgraph.load(EX / f"{name}.json")
    maps = texgraph.bake(g, 64, 64)
    assert set(maps) == set(g.outputs)
    for arr in maps.values():
        assert np.isfinite(arr).all()
    assert maps["diffuse"].std() > 0.01  # a pattern, not a flat colour
    img = texgraph.render(g, width=64, height=64, output="srgb8")
    assert img.shape == (64, 64, 4) and img[..., 3].max() == 255


def test_planet_specular_is_white_on_water_black_on_land():
    g = texgraph.load(EX / "planet.json")
    maps = texgraph.bake(g, 128, 128, channels=["specular", "height"])
    spec = maps["specular"][..., 0]
    assert (spec < 0.01).mean() > 0.1 and (spec > 0.99).mean() > 0.1
    land = maps["height"] > 0
    assert spec[land].mean() < 0.05


def test_stone_tiles_seamlessly():
    g = texgraph.load(EX / "stone.json")
    v = np.linspace(0.01, 0.99, 50)
    edge0 = points_context(np.stack([np.zeros(50), v], 1), np.stack([np.zeros(50), v,
                                                                    np.zeros(50)], 1))
    edge1 = points_context(np.stack([np.ones(50), v], 1), np.stack([np.ones(50), v,
                                                                   np.zeros(50)], 1))
    a, _ = Engine().evaluate(g, edge0, ["diffuse"])
    b, _ = Engine().evaluate(g, edge1, ["diffuse"])
    np.testing.assert_allclose(a["diffuse"], b["diffuse"], atol=1e-5)


def test_clouds_move_smoothly_over_time():
    g = texgraph.load(EX / "clouds.json")
    eng = Engine()
    f0 = texgraph.bake(g, 64, 64, time=0.0, engine=eng)["diffuse"]
    f1 = texgraph.bake(g, 64, 64, time=0.04, engine=eng)["diffuse"]
    f2 = texgraph.bake(g, 64, 64, time=4.0, engine=eng)["diffuse"]
    small, large = np.abs(f1 - f0).mean(), np.abs(f2 - f0).mean()
    assert 0 < small < large / 5


def test_layered_is_a_stack_of_several_maps():
    g = texgraph.load(EX / "layered.json")
    stacks = [n for n in g.nodes.values() if n.type == "layers"]
    assert stacks and len(stacks[0].params["layers"]) >= 3


# Regression goldens through texgraph's own pytest plugin (texgraph.testing, docs/testing.md):
# tests/golden/<example>/ holds each channel's values as baked (and a PNG to look at), and the
# render's; `pytest --texgraph-update` rewrites them after an intended change.
GOLDEN = ["marble", "wood", "layered"]


@pytest.mark.parametrize("name", GOLDEN)
def test_example_matches_its_golden(name, texgraph_engine):
    from texgraph.testing import assert_bake_matches, assert_render_matches

    graph = EX / f"{name}.json"
    comparisons = assert_bake_matches(graph, f"golden/{name}", size=(32, 32),
                                      engine=texgraph_engine)
    assert {c.name for c in comparisons} == set(texgraph.load(graph).outputs)
    assert texgraph_engine.last.nodes_evaluated > 0  # this test's own engine did the work
    assert_render_matches(graph, f"golden/{name}", size=(32, 32), engine=texgraph_engine,
                          tolerance={"max_abs": 2e-3, "rmse": 2e-4, "delta_e": 0.5})
