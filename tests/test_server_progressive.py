"""Progressive preview: POST /api/render with ``"coarse": f`` (server/coarse.py).

Checked against references that do not use the code under test: the full pass against a
plain request's bytes; the coarse image against the full image box-downsampled by f and
upsampled again with Pillow (``reduce`` and ``BILINEAR`` on premultiplied ``RGBa``); the
framing against the full render itself (silhouette area and centre, and an exact crop);
points against the full render's count over f^2; the grid answer (``"upsample": false``)
against the upsampled one through bilinear upsampling written out here, and its placement
stats against sizes worked by hand and the full render's silhouette.
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from PIL import Image

import texgraph
from server import Settings, create_app
from server.coarse import coarse_scene, coarse_size, upsample
from texgraph.renderer import load_scene

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROOT = Path(__file__).resolve().parent.parent
MARBLE = json.loads((ROOT / "examples" / "marble.json").read_text())
STONE = json.loads((ROOT / "examples" / "stone.json").read_text())
BRICKS = json.loads((ROOT / "examples" / "bricks.json").read_text())


@pytest.fixture(scope="module")
def client():
    with TestClient(base_url=LOOPBACK,
                    app=create_app(Settings(warmup=False)), raise_server_exceptions=False) as c:
        yield c


def post(client, **body):
    r = client.post("/api/render", json=body)
    assert r.status_code == 200, r.text
    return r


def decode(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def as_json(client, **body):
    r = post(client, format="json", **body)
    data = r.json()
    return decode(base64.b64decode(data["image"])), data["stats"], r.headers


def premultiplied(img: np.ndarray) -> np.ndarray:
    a = img[..., 3:4].astype(np.float64) / 255.0
    return np.concatenate([img[..., :3] * a, img[..., 3:4].astype(np.float64)], axis=-1)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """In 8-bit codes, of the premultiplied RGBA (colour as composited over black, and the
    coverage): a transparent pixel's colour does not count."""
    return float(np.sqrt(np.mean((premultiplied(a) - premultiplied(b)) ** 2)))


def box_then_bilinear(full: np.ndarray, f: int) -> np.ndarray:
    """Pillow's box reduction by f then bilinear upsampling back, premultiplied."""
    h, w = full.shape[:2]
    small = Image.fromarray(full, "RGBA").convert("RGBa").reduce(f)
    return np.asarray(small.resize((w, h), Image.BILINEAR).convert("RGBA"))


def silhouette(img: np.ndarray) -> tuple[float, float, float]:
    """(covered area in pixels, centre x, centre y) from the alpha channel."""
    a = img[..., 3].astype(np.float64) / 255.0
    ys, xs = np.mgrid[: a.shape[0], : a.shape[1]]
    return a.sum(), (a * xs).sum() / a.sum(), (a * ys).sum() / a.sum()


@pytest.mark.parametrize("w,h,f", [(192, 192, 4), (250, 170, 3), (101, 333, 7), (64, 48, 8)])
def test_coarse_answer_has_the_requested_size_and_says_coarse(client, w, h, f):
    r = post(client, graph=MARBLE, width=w, height=h, coarse=f)
    assert r.headers["content-type"] == "image/png"
    assert r.headers["x-texgraph-pass"] == "coarse" and r.headers["x-texgraph-coarse"] == str(f)
    assert decode(r.content).shape == (h, w, 4)
    img, stats, headers = as_json(client, graph=MARBLE, width=w, height=h, coarse=f)
    assert img.shape == (h, w, 4)
    assert stats["pass"] == "coarse" and stats["coarse"] == f
    cw, ch = -(-w // f), -(-h // f)  # the coarse grid, worked out here
    assert stats["pixels"] == cw * ch
    assert int(headers["x-texgraph-points-shaded"]) == stats["points_shaded"] <= cw * ch


@pytest.mark.parametrize("scene", [None, {"geometry": "torus", "model": "phong"}])
def test_full_pass_is_byte_identical_to_a_plain_request(client, scene):
    plain = post(client, graph=STONE, scene=scene, width=200, height=136)
    full = post(client, graph=STONE, scene=scene, width=200, height=136, coarse=1)
    assert full.content == plain.content
    assert plain.headers["x-texgraph-pass"] == full.headers["x-texgraph-pass"] == "full"
    assert full.headers["x-texgraph-coarse"] == "1"
    a = client.post("/api/render", json={"graph": STONE, "scene": scene, "width": 200,
                                          "height": 136, "format": "json"}).json()
    b = client.post("/api/render", json={"graph": STONE, "scene": scene, "width": 200,
                                          "height": 136, "format": "json", "coarse": 1}).json()
    assert a["image"] == b["image"] == base64.b64encode(plain.content).decode("ascii")
    assert a["stats"]["pass"] == b["stats"]["pass"] == "full" and b["stats"]["coarse"] == 1
    # and a coarse answer is something else
    assert post(client, graph=STONE, scene=scene, width=200, height=136,
                coarse=2).content != plain.content


@pytest.mark.parametrize("graph", [MARBLE, STONE, BRICKS], ids=["marble", "stone", "bricks"])
@pytest.mark.parametrize("f", [2, 4, 8])
def test_coarse_image_is_close_to_the_box_filtered_full_image(client, graph, f):
    """The coarse pass is the full image low-passed to the coarse pixels: against Pillow's
    box-downsampled-then-bilinear full image its RMSE is at most 0.75 x that reference's own
    distance from the full image (the detail a box filter removes). Measured here (192^2,
    f = 2, 3, 4, 8): 0.36-0.63. A coarse image upsampled off the pixel-centre convention
    (u = (j + pad) / f) failed 8 of these 9 cases when tried."""
    size = 192
    full = decode(post(client, graph=graph, width=size, height=size).content)
    coarse = decode(post(client, graph=graph, width=size, height=size, coarse=f).content)
    ref = box_then_bilinear(full, f)
    detail = rmse(ref, full)
    assert detail > 3.0  # the graph has detail at this scale (the test can tell)
    assert rmse(coarse, ref) <= 0.75 * detail, (rmse(coarse, ref), detail)


@pytest.mark.parametrize("w,h,f", [(250, 170, 3), (101, 333, 7), (511, 300, 8)])
def test_coarse_framing_matches_the_full_view(client, w, h, f):
    """Same framing when f does not divide the size: the sphere's silhouette keeps its centre
    (to 0.05 px) and area (to 1.5 %; measured 0.2-1.1 %, the coarse silhouette's own
    quantisation; rendering the rounded size with the scene's own camera is 1.4-7.5 % off)."""
    full = decode(post(client, graph=MARBLE, width=w, height=h).content)
    coarse = decode(post(client, graph=MARBLE, width=w, height=h, coarse=f).content)
    (a0, x0, y0), (a1, x1, y1) = silhouette(full), silhouette(coarse)
    assert abs(x1 - x0) < 0.05 and abs(y1 - y0) < 0.05
    assert abs(a1 - a0) / a0 < 0.015, (a0, a1)


@pytest.mark.parametrize("scene", [None, {"geometry": "torus"}, {"geometry": "plane"},
                                   {"geometry": "cube",
                                    "camera": {"projection": "orthographic"}}])
def test_coarse_camera_pins_the_full_view_exactly(scene):
    """The coarse scene rendered at the extended grid's full resolution W' x H' = (cw f) x
    (ch f) and cropped by the (W' - W) / 2 margins is the full W x H render: the same rays."""
    graph = texgraph.load(MARBLE)
    s = load_scene(scene)
    w, h, f = 250, 170, 4
    cw, ch = coarse_size(w, h, f)
    assert (cw * f, ch * f) == (252, 172)
    full = texgraph.render(graph, s, w, h, output="srgb8")
    wide = texgraph.render(graph, coarse_scene(s, w, h, f), 252, 172, output="srgb8")
    assert np.abs(wide[1:171, 1:251].astype(int) - full).max() <= 1
    assert coarse_scene(s, 256, 128, 4) is s  # f divides both sides: the scene as it is


def bilinear_reference(small: np.ndarray, w: int, h: int, f: int) -> np.ndarray:
    """Premultiplied bilinear upsampling written out from the convention (float64): full
    pixel j sits at coarse coordinate u = (j + 0.5 + (cw f - W) / 2) / f - 0.5, clamped to
    the grid; the straight colour (premultiplied / alpha) and the alpha (0..255)."""
    ch, cw = small.shape[:2]
    pm = premultiplied(small)

    def axis(n, c):
        u = np.clip((np.arange(n) + 0.5 + (c * f - n) / 2.0) / f - 0.5, 0.0, c - 1)
        i0 = np.floor(u).astype(int)
        return i0, np.minimum(i0 + 1, c - 1), u - i0

    x0, x1, tx = axis(w, cw)
    y0, y1, ty = axis(h, ch)
    rows = pm[y0] * (1 - ty)[:, None, None] + pm[y1] * ty[:, None, None]
    return rows[:, x0] * (1 - tx)[None, :, None] + rows[:, x1] * tx[None, :, None]


@pytest.mark.parametrize("w,h,f", [(68, 52, 4), (37, 19, 4), (50, 50, 3), (9, 30, 8)])
def test_upsample_is_premultiplied_bilinear(w, h, f):
    """server.coarse.upsample (Pillow's resampling) against the convention written out in
    NumPy, within 8-bit rounding (premultiplying, resampling and un-premultiplying in 8 bits:
    measured at most 1.6 codes); transparent pixels keep the straight colour."""
    rng = np.random.default_rng(7 + w)
    cw, ch = coarse_size(w, h, f)
    small = rng.integers(0, 256, (ch, cw, 4), dtype=np.uint8)
    small[..., 3] = 255
    opaque = upsample(small, w, h, f)
    assert opaque.shape == (h, w, 4)
    assert np.abs(opaque[..., :3] - bilinear_reference(small, w, h, f)[..., :3]).max() <= 1.01
    small[..., 3] = rng.integers(0, 256, (ch, cw)) * (rng.random((ch, cw)) < 0.7)
    out = upsample(small, w, h, f)
    assert np.abs(premultiplied(out) - bilinear_reference(small, w, h, f)).max() <= 2.0
    small[...] = (90, 120, 150, 0)  # all transparent: the background colour stays
    assert (upsample(small, w, h, f) == (90, 120, 150, 0)).all()


def test_coarse_pass_evaluates_fewer_points(client):
    _, full, _ = as_json(client, graph=STONE, width=256, height=256)
    for f in (2, 4, 8):
        _, coarse, _ = as_json(client, graph=STONE, width=256, height=256, coarse=f)
        assert 0 < coarse["points_shaded"] < full["points_shaded"]
        # the same silhouette on a grid of 1/f^2 the points
        assert abs(coarse["points_shaded"] * f * f / full["points_shaded"] - 1.0) < 0.08
        assert coarse["work_estimate"] * f * f == pytest.approx(full["work_estimate"],
                                                                rel=1e-6)


def test_coarse_pass_is_limited_by_its_own_size(tmp_path):
    with TestClient(base_url=LOOPBACK,
                    app=create_app(Settings(warmup=False)), raise_server_exceptions=False) as c:
        est = c.post("/api/render", json={"graph": STONE, "width": 256, "height": 256,
                                          "format": "json"}).json()["stats"]["work_estimate"]
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False, max_work=est // 2)),
                    raise_server_exceptions=False) as c:
        r = c.post("/api/render", json={"graph": STONE, "width": 256, "height": 256})
        assert r.status_code == 422 and r.json()["problems"][0]["field"] == "work"
        r = c.post("/api/render", json={"graph": STONE, "width": 256, "height": 256,
                                        "coarse": 2})
        assert r.status_code == 200 and r.headers["x-texgraph-pass"] == "coarse"


@pytest.mark.parametrize("value", [0, 9, -1, 2.5, 2.0, "2", True, None, [2]])
def test_bad_factors_are_422_naming_coarse(client, value):
    r = client.post("/api/render", json={"graph": MARBLE, "width": 64, "height": 64,
                                         "coarse": value})
    assert r.status_code == 422, r.text
    fields = [p["field"] for p in r.json()["problems"]]
    assert fields and all(f == "coarse" for f in fields), fields


def test_coarse_pass_on_a_bundled_mesh(client):
    scene = {"geometry": {"type": "mesh", "source": "bundled:rounded_cube"}}
    full = decode(post(client, graph=MARBLE, scene=scene, width=150, height=110).content)
    img, stats, _ = as_json(client, graph=MARBLE, scene=scene, width=150, height=110, coarse=3)
    assert img.shape == full.shape and stats["pass"] == "coarse"
    (a0, x0, y0), (a1, x1, y1) = silhouette(full), silhouette(img)
    assert abs(x1 - x0) < 0.5 and abs(y1 - y0) < 0.5 and abs(a1 - a0) / a0 < 0.03


@pytest.mark.parametrize("w,h,f,grid,offset", [
    (192, 192, 4, [48, 48], [0.0, 0.0]), (250, 170, 3, [84, 57], [1.0, 0.5]),
    (101, 333, 7, [15, 48], [2.0, 1.5]), (64, 48, 8, [8, 6], [0.0, 0.0])])
def test_grid_answer_is_the_coarse_grid_with_its_placement(client, w, h, f, grid, offset):
    """"upsample": false answers the cw x ch grid (sizes and offsets worked by hand: cw =
    ceil(W / f), ox = (cw f - W) / 2); upsampled by the convention written out here it is
    the upsampled answer, within its 8-bit rounding (test_upsample_is_premultiplied_bilinear)."""
    r = post(client, graph=MARBLE, width=w, height=h, coarse=f, upsample=False)
    small = decode(r.content)
    assert small.shape == (grid[1], grid[0], 4)
    assert r.headers["x-texgraph-pass"] == "coarse"
    assert r.headers["x-texgraph-coarse-grid"] == f"{grid[0]},{grid[1]}"
    assert r.headers["x-texgraph-coarse-offset"] == f"{offset[0]:g},{offset[1]:g}"
    img, stats, _ = as_json(client, graph=MARBLE, width=w, height=h, coarse=f, upsample=False)
    assert np.array_equal(img, small)
    assert stats["coarse_grid"] == grid and stats["coarse_offset"] == offset
    assert stats["upsampled"] is False and stats["pixels"] == grid[0] * grid[1]
    up, up_stats, _ = as_json(client, graph=MARBLE, width=w, height=h, coarse=f)
    assert up_stats["upsampled"] is True and up_stats["coarse_grid"] == grid
    assert up_stats["coarse_offset"] == offset
    assert up_stats["points_shaded"] == stats["points_shaded"]
    assert np.abs(premultiplied(up) - bilinear_reference(small, w, h, f)).max() <= 2.0


@pytest.mark.parametrize("w,h,f", [(250, 170, 3), (101, 333, 7)])
def test_grid_placed_by_its_offset_frames_the_full_view(client, w, h, f):
    """Scaled by f and shifted by -coarse_offset, the grid's silhouette centre is the full
    render's: coarse pixel centre i sits at full coordinate (i + 0.5) f - ox - 0.5."""
    full = decode(post(client, graph=MARBLE, width=w, height=h).content)
    small, stats, _ = as_json(client, graph=MARBLE, width=w, height=h, coarse=f,
                              upsample=False)
    (_, x0, y0), (_, xs, ys) = silhouette(full), silhouette(small)
    ox, oy = stats["coarse_offset"]
    assert abs((xs + 0.5) * f - ox - 0.5 - x0) < 0.1 and abs((ys + 0.5) * f - oy - 0.5 - y0) < 0.1


def test_upsample_false_leaves_the_full_pass_as_it_is(client):
    plain = post(client, graph=STONE, width=200, height=136)
    full = post(client, graph=STONE, width=200, height=136, upsample=False)
    assert full.content == plain.content and full.headers["x-texgraph-pass"] == "full"
    assert "x-texgraph-coarse-grid" not in full.headers
    _, stats, _ = as_json(client, graph=STONE, width=200, height=136, coarse=1,
                          upsample=False)
    assert "coarse_grid" not in stats and "upsampled" not in stats


@pytest.mark.parametrize("value", [0, 1, "false", None, [False]])
def test_bad_upsample_values_are_422_naming_upsample(client, value):
    r = client.post("/api/render", json={"graph": MARBLE, "width": 64, "height": 64,
                                         "coarse": 2, "upsample": value})
    assert r.status_code == 422, r.text
    fields = [p["field"] for p in r.json()["problems"]]
    assert fields and all(f == "upsample" for f in fields), fields
