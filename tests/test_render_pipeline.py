"""render_scene: channel planning, stats, compositing, exposure / tone maps, environments."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_render_oracle import FakeEval, ortho_plane, plane_pixels, unit

from texgraph.renderer import load_scene, render_scene
from texgraph.renderer.scene import CubeMap, LatLong

ROOT = Path(__file__).resolve().parent.parent
DIR_LIGHT = {"type": "directional", "direction": [0.3, -0.4, -1.0]}


def _requested(scene, ev=None, gc=frozenset(), size=16):
    ev = ev or FakeEval()
    _, st = render_scene(load_scene(scene), size, size, ev, graph_channels=gc)
    return st["channels_requested"], [c for _, c in ev.calls], st


def test_channels_requested_per_scene():
    req, calls, st = _requested({})  # default: ambient + directional, ks = 0 -> no n
    assert req == ["ambient", "diffuse", "emission", "opacity", "specular"]
    assert len(calls) == 1 and st["evaluate_calls"][0]["samples"] == st["points_shaded"]
    req, calls, _ = _requested({}, FakeEval(specular=0.5))
    assert "shininess" in req and calls[-1] == ("shininess",) and len(calls) == 2
    req, _, _ = _requested({"lights": []})
    assert req == ["emission", "opacity"]
    req, _, _ = _requested({"lights": [dict(DIR_LIGHT, specular=0.0)]}, FakeEval(specular=1))
    assert req == ["diffuse", "emission", "opacity"]
    req, _, _ = _requested({"lights": [dict(DIR_LIGHT, diffuse=0.0)]}, FakeEval(specular=1))
    assert req == ["emission", "opacity", "shininess", "specular"]
    req, _, _ = _requested({"environment": {"type": "sky"}, "lights": []})
    assert req == ["emission", "opacity", "reflectivity"]
    # height: only when the graph sets it and the bump strength is not 0; on 3N samples
    req, calls, st = _requested({"lights": []}, gc=frozenset({"height"}))
    assert calls[-1] == ("height",) and st["evaluate_calls"][-1]["samples"] == 3 * st[
        "points_shaded"]
    req, calls, _ = _requested({"lights": [], "bump_strength": 0.0}, gc=frozenset({"height"}))
    assert "height" not in req and len(calls) == 1
    req, _, _ = _requested({"lights": []}, gc=frozenset({"normal"}))
    assert req == ["emission", "normal", "opacity"]


def test_stats_and_geometry_cache():
    scene = {"geometry": "cube", "lights": [DIR_LIGHT]}
    ev = FakeEval(specular=0.3)
    render_scene(load_scene(scene), 24, 20, ev, time=1.5)
    img, st = render_scene(load_scene(dict(scene, lights=[dict(DIR_LIGHT, intensity=2)])),
                           24, 20, ev, time=1.5)
    assert st["geometry_cached"] is True
    assert st["points_shaded"] == int((img[..., 3] > 0).sum()) > 0 and st["pixels"] == 480
    assert st["nodes_evaluated"] == 2 * 2 and st["nodes_cached"] == 2
    assert st["node_times"]["x"] == pytest.approx(0.002)
    assert set(st["times"]) == {"geometry", "evaluate", "shade", "post", "total"}
    assert all(v >= 0 for v in st["times"].values())
    keys = {c.key for c, _ in ev.calls}
    assert len(keys) == 1 and all(c.time == 1.5 for c, _ in ev.calls)  # engine cache key


def test_evaluate_contract_errors_and_defaults():
    def wrong(ctx, channels):
        return {c: np.zeros(3, np.float32) for c in channels}, {}

    with pytest.raises(ValueError, match="'emission'"):
        render_scene(load_scene({}), 8, 8, wrong)

    def partial(ctx, channels):
        return {}, {"warnings": ["w1"]}

    img, st = render_scene(load_scene({"lights": []}), 8, 8, partial)
    assert "w1" in st["warnings"] and any("emission" in w for w in st["warnings"])
    assert np.isfinite(img).all()
    with pytest.raises(ValueError, match="output"):
        render_scene(load_scene({}), 8, 8, FakeEval(), output="png")
    with pytest.raises(ValueError, match="size"):
        render_scene(load_scene({}), 0, 8, FakeEval())


def test_nothing_visible():
    cam = {"position": [0.0, 0.0, 5.0], "target": [0.0, 0.0, 10.0]}
    ev = FakeEval()
    img, st = render_scene(load_scene({"camera": cam, "background": [0.1, 0.2, 0.3]}), 8, 8, ev)
    assert st["points_shaded"] == 0 and ev.calls == []
    np.testing.assert_allclose(img[..., :3], np.broadcast_to([0.1, 0.2, 0.3], (8, 8, 3)),
                               rtol=1e-6)
    assert (img[..., 3] == 0).all()
    s = {"camera": cam, "background": [0.1, 0.2, 0.3], "exposure": 1.0, "tonemap": "reinhard"}
    out, _ = render_scene(load_scene(s), 8, 8, ev, output="srgb8")
    c = np.array([0.1, 0.2, 0.3]) * 2.0
    assert (out[..., :3] == _srgb_code(c / (1 + c))).all() and (out[..., 3] == 0).all()


def test_opacity_composited_over_background():
    w, h = 20, 10
    bg = [0.2, 0.4, 0.1]
    scene = ortho_plane(background=bg, lights=[{"type": "ambient", "intensity": 1.0}])
    op = FakeEval(opacity=lambda c: c.uv[:, 0], ambient=(0.9, 0.3, 0.5))
    img, _ = render_scene(load_scene(scene), w, h, op)
    x, _ = plane_pixels(w, h)
    a = ((x + 1) / 2).reshape(h, w, 1)
    ref = a * np.array([0.9, 0.3, 0.5]) + (1 - a) * np.array(bg)
    np.testing.assert_allclose(img[..., :3], ref, rtol=1e-6)
    np.testing.assert_allclose(img[..., 3], a[..., 0], rtol=1e-6)
    img, _ = render_scene(load_scene(scene), w, h, FakeEval(opacity=0.0, emission=5.0))
    np.testing.assert_allclose(img[..., :3], np.broadcast_to(bg, (h, w, 3)), rtol=1e-6)
    assert (img[..., 3] == 0).all()


def _srgb_code(x):
    x = np.clip(x, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.floor(255 * y + 0.5)


def _aces_fitted(c):
    m_in = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566],
                     [0.02840, 0.13383, 0.83777]])
    m_out = np.array([[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605],
                      [-0.00327, -0.07276, 1.07602]])
    v = c @ m_in.T
    v = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    return v @ m_out.T


@pytest.mark.parametrize("tonemap", ["none", "reinhard", "aces-fitted"])
@pytest.mark.parametrize("ev_stops", [0.0, 2.5, -3.0])
def test_exposure_tonemap_and_srgb8(tonemap, ev_stops):
    w, h = 256, 2
    scene = ortho_plane(exposure=ev_stops, tonemap=tonemap)

    def ramp(c):
        u = c.uv[:, 0]
        return np.stack([4 * u, 2 * u * u, 0.5 * np.sqrt(u)], 1)

    lin, _ = render_scene(load_scene(scene), w, h, FakeEval(emission=ramp))
    x, _ = plane_pixels(w, h)
    e = ramp(type("C", (), {"uv": np.stack([(x + 1) / 2, 0 * x], 1)})).astype(np.float32)
    c = e.astype(np.float64) * 2.0 ** ev_stops
    np.testing.assert_allclose(lin[..., :3].reshape(-1, 3), c, rtol=1e-6)
    out, _ = render_scene(load_scene(scene), w, h, FakeEval(emission=ramp), output="srgb8")
    assert out.dtype == np.uint8 and (out[..., 3] == 255).all()
    t = {"none": c, "reinhard": c / (1 + c), "aces-fitted": _aces_fitted(c)}[tonemap]
    diff = np.abs(out[..., :3].reshape(-1, 3).astype(int) - _srgb_code(t))
    assert diff.max() <= 1 and (diff > 0).mean() < 0.01


def test_srgb_encoding_is_exact():
    rng = np.random.default_rng(1)
    v = np.concatenate([rng.random(3000) ** 3, np.linspace(0, 1.2, 3001), [0.0031308, 1e-7]])
    n = len(v)
    scene = ortho_plane()
    vals = np.tile(v.astype(np.float32)[:, None], (1, 3))
    img, _ = render_scene(load_scene(scene), n, 1, FakeEval(emission=lambda c: vals),
                          output="srgb8")
    assert (img[0, :, 0] == _srgb_code(vals[:, 0].astype(np.float64))).all()


def _dir_colour(d):
    return 0.5 + 0.5 * d  # smooth and seam-free on the sphere


def _latlong(h=128, w=256):
    u = (np.arange(w) + 0.5) / w
    v = 1 - (np.arange(h) + 0.5) / h
    phi, el = 2 * np.pi * (u - 0.5), np.pi * (v - 0.5)
    d = np.stack([np.cos(el)[:, None] * np.sin(phi)[None], np.broadcast_to(
        np.sin(el)[:, None], (h, w)), -np.cos(el)[:, None] * np.cos(phi)[None]], -1)
    return _dir_colour(d).astype(np.float32)


@pytest.mark.parametrize("rotation", [0.0, 90.0])
def test_reflection_mapping_latlong(rotation):
    cam = np.array([0.0, 0.0, 6.0])
    env = LatLong.from_array(_latlong(), rotation=rotation)
    scene = load_scene({"camera": {"position": cam.tolist()}, "lights": []}).model_copy(
        update={"environment": env})
    ev = FakeEval(reflectivity=1.0, diffuse=0.0)
    img, _ = render_scene(scene, 48, 48, ev)
    N = ev.calls[0][0].p
    V = unit(cam - N)
    R = 2 * np.einsum("ij,ij->i", N, V)[:, None] * N - V
    a = math.radians(rotation)
    ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    ref = _dir_colour(R @ ry)  # environment direction = Ry^T R
    got = img[..., :3].reshape(-1, 3)[img[..., 3].reshape(-1) > 0]
    ok = np.einsum("ij,ij->i", N, V) > 2e-3
    np.testing.assert_allclose(got[ok], ref[ok], atol=0.02)
    # background: the environment seen along the camera rays
    # pixel (row 24, col 0) of 48: sx = 1/48 - 1, sy = 1 - 49/48, camera looks along -z
    t = math.tan(math.radians(15.0))
    ray = unit(np.array([(1 / 48 - 1) * t, (1 - 49 / 48) * t, -1.0]))
    assert img[24, 0, 3] == 0
    np.testing.assert_allclose(img[24, 0, :3], _dir_colour(ray @ ry), atol=0.01)


def _cross(face_size=8):
    f = face_size
    img = np.zeros((3 * f, 4 * f, 3), np.float32)
    colours = {"+x": (1, 0, 0), "-x": (0, 1, 1), "+y": (0, 1, 0), "-y": (1, 0, 1),
               "+z": (0, 0, 1), "-z": (1, 1, 0)}
    pos = {"+x": (2, 1), "-x": (0, 1), "+y": (1, 0), "-y": (1, 2), "+z": (3, 1), "-z": (1, 1)}
    for k, (c, r) in pos.items():
        img[r * f:(r + 1) * f, c * f:(c + 1) * f] = colours[k]
    return img, colours


def test_reflection_mapping_cube_cross():
    cross, colours = _cross()
    env = CubeMap.from_array(cross)
    ev = FakeEval(reflectivity=1.0, diffuse=0.0)
    for rot, face in (([0, 0, 0], "+z"), ([0, 45, 0], "+x"), ([-45, 0, 0], "+y")):
        scene = load_scene(ortho_plane(geometry={"type": "plane", "rotation": rot},
                                       camera={"projection": "orthographic",
                                               "extent": [0.3, 0.3]}))
        scene = scene.model_copy(update={"environment": env})
        img, _ = render_scene(scene, 6, 6, ev)
        assert (img[..., 3] == 1).all()
        np.testing.assert_allclose(img[..., :3].reshape(-1, 3),
                                   np.broadcast_to(colours[face], (36, 3)), atol=1e-5)


def test_sky_environment_and_background_colour_wins():
    scene = {"lights": [], "environment": {"type": "sky", "sun_size": 0.0},
             "camera": {"projection": "orthographic"}}
    img, _ = render_scene(load_scene(scene), 16, 16, FakeEval(reflectivity=0.5))
    assert np.isfinite(img).all()
    horizon = np.array([0.75, 0.82, 0.9])  # the sky default, seen along -z
    np.testing.assert_allclose(img[0, 0, :3], horizon, atol=0.05)
    img, _ = render_scene(load_scene(dict(scene, background=[0.3, 0.0, 0.0])), 16, 16,
                          FakeEval())
    np.testing.assert_allclose(img[0, 0, :3], [0.3, 0.0, 0.0])


def test_sphere_grid_overrides():
    cells = [[{"diffuse": [0.1 * (c + 1), 0.0, 0.0], "specular": 0.0} for c in range(3)]
             for _ in range(2)]
    cells[1][2] = {"emission": 0.25}
    scene = {"geometry": {"type": "sphere_grid", "rows": 2, "cols": 3, "cells": cells},
             "camera": {"projection": "orthographic"},
             "lights": [{"type": "ambient", "intensity": 1.0}]}
    ev = FakeEval(diffuse=(0.0, 0.5, 0.0))
    img, st = render_scene(load_scene(scene), 120, 80, ev)
    assert "diffuse" in st["channels_requested"] or "ambient" in st["channels_requested"]
    # sphere centres in pixels: ambient light 1 -> I = ka = kd (ambient follows diffuse)
    for r in range(2):
        for c in range(3):
            px = img[int(80 * (0.25 + 0.5 * r)), int(120 * (c + 0.5) / 3)]
            if (r, c) == (1, 2):
                np.testing.assert_allclose(px[:3], [0.25, 0.75, 0.25], rtol=1e-6)
            else:
                np.testing.assert_allclose(px[:3], [0.1 * (c + 1), 0.0, 0.0], rtol=1e-6)
    # a channel every cell overrides is not requested at all
    cells = [[{"ambient": 0.5} for _ in range(3)] for _ in range(2)]
    scene["geometry"]["cells"] = cells
    _, st = render_scene(load_scene(scene), 60, 40, FakeEval())
    assert "ambient" not in st["channels_requested"]


def test_render_package_does_not_import_the_engine():
    forbidden = ("texgraph.core.engine", "texgraph.core.graph", "texgraph.api", "texgraph.nodes",
                 "texgraph.core.cache")
    files = sorted((ROOT / "texgraph" / "renderer").glob("*.py"))
    files.append(ROOT / "texgraph" / "kernels" / "shade.py")
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""] + [
                    f"{node.module}.{a.name}" for a in node.names if node.module]
                if node.level:
                    names.append("relative")
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            assert "relative" not in names, path
            assert not any(n.startswith(forbidden) for n in names), (path, names)
    code = f"""
import sys, types
pkg = types.ModuleType("texgraph"); pkg.__path__ = [{str(ROOT / 'texgraph')!r}]
sys.modules["texgraph"] = pkg  # the package without texgraph/__init__ (which loads the API)
import numpy as np
from texgraph.core.channels import CHANNELS
from texgraph.renderer import load_scene, render_scene
def ev(ctx, chans):
    out = {{}}
    for c in chans:
        d = CHANNELS[c].default
        d = CHANNELS[d].default if isinstance(d, str) else d
        a = np.asarray(d, np.float32)
        out[c] = np.broadcast_to(a, (ctx.n,) + a.shape)
    return out, {{}}
img, st = render_scene(load_scene({{"environment": {{"type": "sky"}}}}), 16, 16, ev,
                       graph_channels=frozenset({{"height", "normal"}}), output="srgb8")
assert img.shape == (16, 16, 4)
print(",".join(m for m in sys.modules if m.startswith({forbidden!r})))
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=str(ROOT))
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == ""


def test_environment_image_through_imageio(tmp_path):
    from PIL import Image

    from texgraph.renderer import SceneError

    Image.fromarray(np.full((16, 32, 3), 128, np.uint8)).save(tmp_path / "env.png")
    path = tmp_path / "scene.json"
    path.write_text('{"environment": {"type": "latlong", "image": "env.png"}, "lights": []}')
    img, _ = render_scene(load_scene(path), 8, 8, FakeEval(reflectivity=1.0, diffuse=0.0))
    srgb128 = ((128 / 255 + 0.055) / 1.055) ** 2.4
    np.testing.assert_allclose(img[..., :3], srgb128, rtol=1e-4)  # background + reflection
    path.write_text('{"environment": {"type": "cubemap", "image": "env.png"}}')
    with pytest.raises(SceneError, match="scene.environment.image"):
        render_scene(load_scene(path), 8, 8, FakeEval())  # 2:1 is not a cube cross
    path.write_text('{"environment": {"type": "latlong", "image": "missing.png"}}')
    with pytest.raises(SceneError, match="scene.environment.image"):
        render_scene(load_scene(path), 8, 8, FakeEval())
