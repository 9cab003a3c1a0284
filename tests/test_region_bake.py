"""Region bakes (issue 16 §1): ``texgraph.bake(..., region=(x0, y0, w, h))`` gives exactly
that slice of the whole bake, bit for bit, for every example (plain and supersampled), an
image-texture graph, differential inputs (height_to_normal) and node outputs; graphs with
nodes declared ``spatial`` other than ``point`` are refused by name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import texgraph
from texgraph.core.context import grid_context, jitter, supersampled_grid_context
from texgraph.core.errors import GraphError
from texgraph.core.spec import REGISTRY, InputSpec, NodeSpec, OutputSpec, register
from texgraph.images import imageio

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
W, H = 96, 80
REGIONS = [(0, 0, W, H), (5, 7, 40, 33), (60, 0, 36, 80), (0, H - 1, W, 1), (W - 1, H - 1, 1, 1)]


def _same(full: dict, part: dict, region) -> None:
    x0, y0, w, h = region
    assert full.keys() == part.keys()
    for ch, a in full.items():
        want = a[y0:y0 + h, x0:x0 + w]
        assert part[ch].shape == want.shape, ch
        assert np.array_equal(part[ch], want), (ch, region, np.abs(part[ch] - want).max())


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
@pytest.mark.parametrize("supersample", [1, 2])
def test_region_equals_the_slice_of_the_whole_bake(path, supersample):
    graph = texgraph.load(path)
    full = texgraph.bake(graph, W, H, supersample=supersample)
    for region in REGIONS:
        _same(full, texgraph.bake(graph, W, H, supersample=supersample, region=region), region)


def test_large_regions_cross_the_parallel_chunking():
    graph = texgraph.load(ROOT / "examples" / "stone.json")
    full = texgraph.bake(graph, 640, 512)
    for region in ((17, 33, 600, 400), (0, 256, 640, 256)):
        _same(full, texgraph.bake(graph, 640, 512, region=region), region)


def test_image_texture_graph_and_node_outputs(tmp_path):
    rng = np.random.default_rng(4)
    imageio.save_png(tmp_path / "albedo.png", rng.random((37, 53, 3)), bits=16, srgb=True)
    graph = texgraph.load({"texgraph": 1, "nodes": {
        "img": {"type": "image", "params": {"source": "albedo.png", "scale_u": 3.0,
                                            "rotation": 20.0}},
        "h": {"type": "fbm", "params": {"scale": 6.0}},
        "n": {"type": "height_to_normal", "inputs": {"height": "h"},
              "params": {"strength": 2.0}}},
        "outputs": {"diffuse": "img", "normal": "n"}}, base_dir=tmp_path)
    full = texgraph.bake(graph, W, H)
    node = texgraph.bake(graph, W, H, node="n")
    for region in REGIONS[1:]:
        _same(full, texgraph.bake(graph, W, H, region=region), region)
        _same(node, texgraph.bake(graph, W, H, node="n", region=region), region)


def test_region_contexts_match_the_whole_grid():
    whole = grid_context(30, 20)
    part = grid_context(30, 20, region=(4, 3, 10, 6))
    idx = (np.arange(3, 9)[:, None] * 30 + np.arange(4, 14)[None, :]).ravel()
    assert np.array_equal(part.uv, whole.uv[idx]) and np.array_equal(part.p, whole.p[idx])
    assert part.grid == (6, 10) and part.key != whole.key
    assert np.array_equal(part.duv_dx[0], whole.duv_dx[0])
    ss_whole = supersampled_grid_context(30, 20, 3)
    ss_part = supersampled_grid_context(30, 20, 3, region=(4, 3, 10, 6))
    sub = (idx[:, None] * 9 + np.arange(9)[None, :]).ravel()
    assert np.array_equal(ss_part.uv, ss_whole.uv[sub])
    assert grid_context(30, 20, region=(0, 0, 30, 20)).key == whole.key


def test_jitter_is_uniform_and_stratified():
    """The hashed jitter: uniform on [0, 1) (Kolmogorov-Smirnov), independent of the pixel
    and sub-sample order, and each sub-sample stays in its stratum."""
    j = jitter(np.arange(20000), 16, seed=0, axis=0).ravel()
    assert j.min() >= 0.0 and j.max() < 1.0
    ks = np.abs(np.sort(j) - (np.arange(j.size) + 0.5) / j.size).max()
    assert ks < 1.63 / np.sqrt(j.size)  # 1 % significance
    assert abs(np.corrcoef(j[:-1], j[1:])[0, 1]) < 0.01
    assert not np.array_equal(jitter(np.arange(8), 4, 0, 0), jitter(np.arange(8), 4, 1, 0))
    assert not np.array_equal(jitter(np.arange(8), 4, 0, 0), jitter(np.arange(8), 4, 0, 1))
    ctx = supersampled_grid_context(8, 8, 4)
    px = (ctx.uv[:, 0] * 8).reshape(64, 16) - (np.arange(64) % 8)[:, None]
    strata = np.tile(np.arange(4), 4)[None, :] / 4
    assert ((px >= strata) & (px < strata + 0.25)).all()


@pytest.mark.parametrize("region", [(0, 0, 0, 5), (-1, 0, 4, 4), (90, 0, 7, 5), (0, 0, 1.5, 2),
                                    (1, 2, 3), "0,0,4,4", (0, 0, True, 4)])
def test_bad_regions_are_refused(region):
    with pytest.raises(ValueError, match="region"):
        texgraph.bake(texgraph.load(EXAMPLES[0]), W, H, region=region)


@pytest.fixture
def readers():
    """Two node types that declare they read other samples, unregistered afterwards (the
    registry is shared by every test in the process)."""
    names = []
    yield names
    for name in names:
        REGISTRY.pop(name, None)


def test_nodes_that_read_other_samples_are_refused_by_name(readers):
    for kind in ("neighbours", "global"):
        name = f"test_{kind}_reader"
        if name not in REGISTRY:
            readers.append(name)
            register(NodeSpec(
                type=name, doc="reads other samples", category="test",
                inputs=(InputSpec("x", "float", 0.0, "input"),),
                outputs=(OutputSpec("y", "float", "output"),), params=(),
                fn=lambda ctx, inputs, params: {"y": inputs["x"] * 1.0}, spatial=kind))
        graph = texgraph.load({"texgraph": 1, "nodes": {
            "noise": {"type": "fbm"}, "spread": {"type": name, "inputs": {"x": "noise"}}},
            "outputs": {"height": "spread", "diffuse": [0.5, 0.5, 0.5]}})
        assert texgraph.bake(graph, 16, 16)["height"].shape == (16, 16)  # whole: fine
        texgraph.bake(graph, 16, 16, channels=["diffuse"], region=(0, 0, 8, 8))  # not needed
        with pytest.raises(GraphError) as e:
            texgraph.bake(graph, 16, 16, region=(0, 0, 8, 8))
        problem = e.value.problems[0]
        assert problem.node == "spread" and "cannot be baked by regions or tiles" in str(problem)
    with pytest.raises(ValueError, match="spatial must be one of"):
        register(NodeSpec(type="test_bad_spatial", doc="", category="test", inputs=(),
                          outputs=(OutputSpec("y", "float", ""),), params=(),
                          fn=lambda ctx, inputs, params: {}, spatial="sometimes"))
