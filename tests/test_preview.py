"""The preview through the real engine: what it evaluates (counts) and that shading the
visible points matches bake-then-sample within a stated tolerance."""

import numpy as np

import texgraph
from texgraph.core.engine import Engine
from texgraph.renderer import load_scene, render_scene

# A 2-D (uv-driven) material, point-sampled, so a bake and a preview sample the same function.
UV_GRAPH = {
    "texgraph": 1,
    "nodes": {
        "uv": {"type": "uv"},
        "n": {"type": "perlin", "inputs": {"p": "uv.uv"},
              "params": {"scale": 6.0, "antialias": "off", "period": 6}},
        "t": {"type": "remap", "inputs": {"value": "n"}, "params": {"in_min": -0.7,
                                                                     "in_max": 0.7}},
        "kd": {"type": "color_ramp", "inputs": {"t": "t"},
               "params": {"stops": [[0, [0.1, 0.2, 0.6]], [1, [0.9, 0.7, 0.2]]]}},
        "ks": {"type": "math", "inputs": {"a": "t", "b": 0.5}, "params": {"op": "multiply"}},
    },
    "outputs": {"diffuse": "kd", "specular": "ks", "shininess": 30},
}


def bilinear_wrap_u(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Independent bilinear lookup of a baked (H, W, ...) map: texel centres at (i + 0.5)/n,
    v up, repeat in u (the sphere's seam), clamp in v."""
    h, w = img.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    xs = [np.mod(x0, w), np.mod(x0 + 1, w)]
    ys = [np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)]
    out = 0.0
    for j, wy in ((0, 1 - fy), (1, fy)):
        for i, wx in ((0, 1 - fx), (1, fx)):
            wgt = (wx * wy).reshape(-1, *([1] * (img.ndim - 2)))
            out = out + wgt * img[ys[j], xs[i]]
    return out.astype(np.float32)


def test_visible_points_match_bake_then_sample():
    g = texgraph.load(UV_GRAPH)
    scene = load_scene({"geometry": {"type": "sphere"}})
    w = h = 128
    direct = texgraph.render(g, scene, w, h, engine=Engine())
    maps = texgraph.bake(g, 1024, 512, channels=["diffuse", "specular", "shininess"])

    def from_bake(ctx, channels):
        out = {}
        for ch in channels:
            if ch in maps:
                out[ch] = bilinear_wrap_u(maps[ch], ctx.uv)
            else:  # channels the graph leaves to their defaults
                res, _ = Engine().evaluate(g, ctx, [ch])
                out[ch] = res[ch]
        return out, {"nodes_evaluated": 0, "nodes_cached": 0, "node_times": {},
                     "warnings": []}

    sampled, _ = render_scene(scene, w, h, from_bake, graph_channels=frozenset(g.outputs))
    cover = direct[..., 3] > 0
    diff = direct[..., :3][cover] - sampled[..., :3][cover]
    rmse = float(np.sqrt(np.mean(diff ** 2)))
    # Stated tolerance: bilinear reconstruction of a 1024 x 512 bake seen at 128^2
    # (measured 1.0e-5).
    print(f"visible points vs bake-then-sample: RMSE {rmse:.2e}")
    assert rmse < 1e-4, rmse
    assert float(np.abs(diff).max()) < 0.05


def test_preview_counts_points_nodes_and_channels():
    eng = Engine()
    g = texgraph.load(UV_GRAPH)
    scene = {"geometry": {"type": "plane"}, "camera": {"projection": "orthographic"}}
    _, s1 = texgraph.render(g, scene, 32, 16, engine=eng, return_stats=True)
    assert s1.points_shaded == 32 * 16  # the plane fills the orthographic image
    assert s1.nodes_evaluated == 5 and s1.nodes_cached == 0
    assert "reflectivity" not in s1.channels_requested  # no environment
    assert "height" not in s1.channels_requested and "normal" not in s1.channels_requested
    lit = dict(scene, lights=[{"type": "directional", "direction": [0.3, -0.2, -1],
                               "intensity": 2.0}])
    _, s2 = texgraph.render(g, lit, 32, 16, engine=eng, return_stats=True)
    assert s2.nodes_evaluated == 0 and s2.nodes_cached == 5  # light-only edit
    edited = texgraph.load({**UV_GRAPH, "nodes": {**UV_GRAPH["nodes"], "ks": {
        "type": "math", "inputs": {"a": "t", "b": 0.25}, "params": {"op": "multiply"}}}})
    _, s3 = texgraph.render(edited, lit, 32, 16, engine=eng, return_stats=True)
    assert s3.nodes_evaluated == 1  # only the edited node


def test_zero_specular_skips_shininess():
    g = texgraph.load({"texgraph": 1, "nodes": {"s": {"type": "constant"}},
                       "outputs": {"diffuse": [0.5, 0.5, 0.5], "specular": [0, 0, 0],
                                   "shininess": "s"}})
    _, st = texgraph.render(g, None, 16, 16, engine=Engine(), return_stats=True)
    assert "specular" in st.channels_requested
    assert "shininess" not in st.channels_requested and st.nodes_evaluated == 0
