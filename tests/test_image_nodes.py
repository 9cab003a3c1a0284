"""The image, normal_map and height_to_normal nodes, and environment-map lookups."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import node_params as params

import texgraph.nodes.image_nodes  # noqa: F401  (registers the nodes)
from texgraph.core.context import grid_context, points_context
from texgraph.core.spec import REGISTRY
from texgraph.images import envmap, imageio
from texgraph.kernels.mipmap import build_pyramid

RNG = np.random.default_rng(7)


def run(node, ctx, inputs=None, **over):
    spec = REGISTRY[node]
    ins = {i.name: None for i in spec.inputs}
    ins.update(inputs or {})
    return spec.fn(ctx, ins, params(node, **over))


def test_image_node_outputs_and_orientation():
    arr = RNG.random((4, 4, 4))
    uri = imageio.encode_data_uri(arr, bits=16, srgb=False)
    out = run("image", grid_context(4, 4), source=uri, colorspace="linear", filter="nearest")
    exact = (np.rint(arr * 65535) / 65535).reshape(-1, 4)  # the bake grid is row-major, top first
    np.testing.assert_allclose(out["color"], exact[:, :3], atol=1e-7)
    np.testing.assert_allclose(out["alpha"], exact[:, 3], atol=1e-7)
    for k, name in enumerate("rgba"):
        np.testing.assert_array_equal(out[name], out["color"][:, k] if k < 3 else out["alpha"])
    assert out["color"].dtype == np.float32 and out["color"].shape == (16, 3)
    assert out["alpha"].dtype == np.float32 and out["alpha"].shape == (16,)


def test_image_node_uv_transform_and_clip_default():
    arr = RNG.random((8, 8, 3))
    uri = imageio.encode_data_uri(arr, bits=16, srgb=False)
    img = imageio.load_image(uri, "linear")
    uv = RNG.random((300, 2))
    ctx = points_context(uv, np.zeros((300, 3)))
    got = run("image", ctx, source=uri, colorspace="linear", filter="bilinear", scale_u=2.0,
              scale_v=3.0, rotation=90.0, offset_u=0.25, offset_v=0.1)["color"]
    # rotate (2u, 3v) by +90 degrees: (x, y) -> (-y, x)
    want_uv = np.stack([-3.0 * uv[:, 1] + 0.25, 2.0 * uv[:, 0] + 0.1], 1)
    want = imageio.sample(img, want_uv, filter="bilinear")[:, :3]
    np.testing.assert_allclose(got, want, atol=1e-6)
    warped = np.zeros((300, 3))
    warped[:, :2] = uv * 1.5 - 0.25
    out = run("image", ctx, {"uv": warped}, source=uri, wrap="clip",
              default_color=(0.2, 0.4, 0.6), default_alpha=0.5)
    outside = ((warped[:, :2] < 0) | (warped[:, :2] > 1)).any(axis=1)
    assert outside.any() and (~outside).any()
    np.testing.assert_allclose(out["color"][outside], np.tile([0.2, 0.4, 0.6], (outside.sum(), 1)),
                               atol=1e-7)
    np.testing.assert_allclose(out["alpha"][outside], 0.5)
    np.testing.assert_allclose(out["alpha"][~outside], 1.0)


def test_image_node_footprint_is_scaled_by_the_tiling():
    check = (np.add.outer(np.arange(64), np.arange(64)) % 2).astype(float)
    uri = imageio.encode_data_uri(check, bits=16, srgb=False)
    ctx = grid_context(64, 64)  # one sample per texel: sharp at scale 1 ...
    sharp = run("image", ctx, source=uri, colorspace="linear")["r"]
    np.testing.assert_allclose(sharp, check.ravel(), atol=1e-5)
    tiled = run("image", ctx, source=uri, colorspace="linear", scale_u=4.0, scale_v=4.0)["r"]
    np.testing.assert_allclose(tiled, 0.5, atol=1e-3)  # ... 16 texels per sample when tiled 4x


def test_image_node_requires_a_source():
    with pytest.raises(ValueError, match="needs a 'source'"):
        run("image", grid_context(2, 2))


def test_normal_map_decoding():
    c = np.array([[0.5, 0.5, 1.0], [1.0, 0.5, 0.5], [0.75, 0.25, 0.9], [0.5, 0.5, 0.5],
                  [np.nan, 0.5, 1.0]], np.float32)
    ctx = points_context(np.zeros((5, 2)), np.zeros((5, 3)))
    n = run("normal_map", ctx, {"in": c})["normal"]
    raw = 2.0 * c.astype(np.float64) - 1.0
    ref = raw[:3] / np.linalg.norm(raw[:3], axis=1, keepdims=True)
    np.testing.assert_allclose(n[:3], ref, atol=1e-12)
    np.testing.assert_array_equal(n[3], [0.0, 0.0, 1.0])  # zero length -> unperturbed
    assert np.isfinite(n).all() and n.dtype == np.float64
    dx = run("normal_map", ctx, {"in": c}, convention="directx")["normal"]
    np.testing.assert_allclose(dx[:3, 1], -n[:3, 1])
    flat = run("normal_map", ctx, {"in": c}, strength=0.0)["normal"]
    np.testing.assert_allclose(flat[:3], np.tile([0, 0, 1.0], (3, 1)), atol=1e-12)
    s2 = run("normal_map", ctx, {"in": c[2:3]}, strength=2.0)["normal"][0]
    want = raw[2] * [2, 2, 1]
    np.testing.assert_allclose(s2, want / np.linalg.norm(want), atol=1e-12)


@pytest.mark.parametrize("step", [0.0, 0.01])
def test_height_to_normal_of_a_plane(step):
    ctx = grid_context(16, 8)
    a, b, strength = 0.7, -0.3, 2.0
    stacked = ctx.differential_stack(step)
    height = (a * stacked.uv[:, 0] + b * stacked.uv[:, 1]).astype(np.float32)
    n = run("height_to_normal", ctx, {"height": height}, strength=strength, step=step)["normal"]
    want = np.array([-strength * a, -strength * b, 1.0])
    np.testing.assert_allclose(n, np.tile(want / np.linalg.norm(want), (ctx.n, 1)), atol=2e-3)
    assert REGISTRY["height_to_normal"].differential_inputs == ("height",)
    with pytest.raises(ValueError, match="stacked"):
        run("height_to_normal", ctx, {"height": height[:ctx.n]})


def test_height_to_normal_flat_and_nonfinite():
    ctx = grid_context(4, 4)
    h = np.zeros(3 * ctx.n, np.float32)
    h[ctx.n] = np.nan
    n = run("height_to_normal", ctx, {"height": h})["normal"]
    assert np.isfinite(n).all()
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)


# -- environment maps -------------------------------------------------------------------

def field(d):
    """A smooth colour of direction, to fill maps with and compare lookups against."""
    return 0.5 + 0.4 * np.stack([d[:, 0], d[:, 1] * d[:, 2], np.tanh(d[:, 2] + d[:, 0])], 1)


def random_dirs(n):
    d = RNG.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def latlong_texel_dirs(w, h):
    u = (np.arange(w) + 0.5) / w
    v = 1.0 - (np.arange(h) + 0.5) / h
    uu, vv = np.meshgrid(u, v)
    phi, theta = (uu - 0.5) * 2 * np.pi, (vv - 0.5) * np.pi
    return np.stack([np.sin(phi) * np.cos(theta), np.sin(theta),
                     -np.cos(phi) * np.cos(theta)], -1).reshape(-1, 3)


def rgba_of(img3, h, w):
    out = np.ones((h, w, 4), np.float32)
    out[..., :3] = img3.reshape(h, w, 3)
    return out


def test_latlong_convention_and_accuracy():
    w, h = 256, 128
    pyr = build_pyramid(rgba_of(field(latlong_texel_dirs(w, h)), h, w))
    d = random_dirs(2000) * 3.0  # unnormalised is fine
    d = d[np.abs(d[:, 1]) < 0.9 * 3.0]  # the poles are squeezed; check them separately
    got = envmap.sample_latlong(pyr, d)
    np.testing.assert_allclose(got, field(d / 3.0), atol=6e-3)
    uv = envmap.latlong_uv(np.array([[0, 0, -1.0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]))
    np.testing.assert_allclose(uv[:2], [[0.5, 0.5], [0.75, 0.5]], atol=1e-12)
    assert uv[2, 1] == 1.0 and uv[3, 0] in (0.0, 1.0)  # up: top row (any u); +z: the seam
    dark = envmap.sample_latlong(pyr, np.array([[0.0, 0, 0], [np.nan, 1, 0]]))
    np.testing.assert_array_equal(dark, 0.0)
    blurred = envmap.sample_latlong(pyr, d[:10], lod=3.0)
    assert np.isfinite(blurred).all()


# Each face as (forward, right, up) axes, as seen from inside the cube (module doc layout).
FACES_H = {"+x": ((1, 0, 0), (0, 0, 1), (0, 1, 0), (2, 1)),
           "-x": ((-1, 0, 0), (0, 0, -1), (0, 1, 0), (0, 1)),
           "-z": ((0, 0, -1), (1, 0, 0), (0, 1, 0), (1, 1)),
           "+z": ((0, 0, 1), (-1, 0, 0), (0, 1, 0), (3, 1)),
           "+y": ((0, 1, 0), (1, 0, 0), (0, 0, 1), (1, 0)),
           "-y": ((0, -1, 0), (1, 0, 0), (0, 0, -1), (1, 2))}
FACES_V = dict(FACES_H, **{"+z": ((0, 0, 1), (1, 0, 0), (0, -1, 0), (1, 3))})


def build_cross(faces, f, cols, rows):
    img = np.zeros((rows * f, cols * f, 4), np.float32)
    s = (np.arange(f) + 0.5) / f * 2 - 1
    ss, tt = np.meshgrid(s, -s)  # tt: +1 at the top row of the face
    for fwd, right, up, (c, r) in faces.values():
        d = (np.asarray(fwd)[None, None] + ss[..., None] * np.asarray(right)
             + tt[..., None] * np.asarray(up))
        d = d.reshape(-1, 3) / np.linalg.norm(d.reshape(-1, 3), axis=1, keepdims=True)
        img[r * f:(r + 1) * f, c * f:(c + 1) * f, :3] = field(d).reshape(f, f, 3)
        img[r * f:(r + 1) * f, c * f:(c + 1) * f, 3] = 1.0
    return build_pyramid(img)


@pytest.mark.parametrize("layout", ["horizontal", "vertical"])
def test_cube_cross_matches_the_field(layout):
    f = 48
    pyr = (build_cross(FACES_H, f, 4, 3) if layout == "horizontal"
           else build_cross(FACES_V, f, 3, 4))
    assert envmap.cross_layout(pyr.width, pyr.height) == (layout, f)
    d = random_dirs(3000)
    np.testing.assert_allclose(envmap.sample_cube_cross(pyr, d), field(d), atol=0.012)
    # straddling a cube edge: both sides agree with the field
    edge = np.array([[1.0, 0.3, -1.0 + 1e-6], [1.0, 0.3, -1.0 - 1e-6], [0.2, 1.0, 1 + 1e-6],
                     [0.2, 1 + 1e-6, 1.0], [-0.5, -1.0, 1 + 1e-6], [-0.5, -1 - 1e-6, 1.0]])
    np.testing.assert_allclose(envmap.sample_cube_cross(pyr, edge),
                               field(edge / np.linalg.norm(edge, axis=1, keepdims=True)),
                               atol=0.02)


def test_cube_cross_rejects_other_aspects():
    with pytest.raises(ValueError, match="4:3"):
        envmap.cross_layout(200, 100)


def test_graph_file_resolves_images_next_to_it(tmp_path):
    import json

    from texgraph import api

    arr = RNG.random((8, 8, 3))
    imageio.save_png(tmp_path / "albedo.png", arr, bits=16, srgb=False)
    imageio.save_png(tmp_path / "bump.png", np.tile(np.linspace(0, 1, 8), (8, 1)), bits=16,
                     srgb=False)
    graph = {"texgraph": 1, "nodes": {
        "col": {"type": "image", "params": {"source": "albedo.png", "colorspace": "linear",
                                            "filter": "nearest"}},
        "h": {"type": "image", "params": {"source": "bump.png", "colorspace": "linear",
                                          "filter": "bilinear", "wrap": "clamp"}},
        "n": {"type": "height_to_normal", "inputs": {"height": "h.r"},
              "params": {"strength": 0.1, "step": 0.01}}},
        "outputs": {"diffuse": "col", "normal": "n"}}
    (tmp_path / "g.json").write_text(json.dumps(graph))
    maps = api.bake(api.load(tmp_path / "g.json"), 8, 8)
    np.testing.assert_allclose(maps["diffuse"], np.rint(arr * 65535) / 65535, atol=1e-6)
    # the ramp rises 1 per 7/8 uv between texel centres: slope 8/7, times strength 0.1
    centre = maps["normal"][3, 2:6]
    want = np.array([-0.1 * 8 / 7, 0.0, 1.0])
    np.testing.assert_allclose(centre, np.tile(want / np.linalg.norm(want), (4, 1)), atol=1e-4)
    with pytest.raises(Exception, match="file paths are not allowed here"):
        api.bake(graph, 4, 4)  # a dict graph has no folder: paths are refused
