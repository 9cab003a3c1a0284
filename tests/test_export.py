"""Export basics: the Phong -> PBR mapping against its formulas, the bump -> normal-map
conversion against an analytic ramp and against the renderer's own bump, texture sets
(names, encodings, OpenGL / DirectX, EXR), tileability detection, the CLI and the API.
"""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest
from PIL import Image

import texgraph
from texgraph.export import export, tiles
from texgraph.export.pbr import (
    alpha_mode,
    height_normals,
    pbr_maps,
    roughness_from_shininess,
    shininess_from_roughness,
)
from texgraph.export.textures import file_stem, write_texture_set
from texgraph.images.imagecodec import linear_to_srgb8


def graph(outputs, nodes=None, name="t"):
    return {"texgraph": 1, "name": name, "nodes": nodes or {}, "outputs": outputs}


@pytest.mark.parametrize("n", [0.0, 1.0, 4.0, 32.0, 128.0, 1000.0, 1e4])
def test_roughness_is_the_fourth_root_of_two_over_n_plus_two(n):
    r = float(roughness_from_shininess(n))
    alpha = r * r  # glTF: alpha = roughness^2
    assert abs(alpha * alpha - 2.0 / (n + 2.0)) < 1e-12  # Blinn-Phong n = 2 / alpha^2 - 2
    assert abs(float(shininess_from_roughness(r)) - n) < 1e-6 * max(1.0, n)
    if n > 0:  # the warning: sqrt(2 / (n + 2)) is alpha, not the roughness
        assert abs(r - np.sqrt(2.0 / (n + 2.0))) > 1e-3


def test_roughness_of_bad_exponents_is_finite_and_clamped():
    r = roughness_from_shininess(np.array([-5.0, np.nan, np.inf, 1e9]))
    assert np.all(np.isfinite(r)) and r[0] == 1.0 and r[1] == 1.0
    assert r[2] == r[3] == pytest.approx((2.0 / (1e4 + 2.0)) ** 0.25)


def test_alpha_mode_from_the_opacity_texels():
    assert alpha_mode(np.ones((4, 4))) == "OPAQUE"
    assert alpha_mode(np.array([[0.0, 1.0], [1.0, 0.0]])) == "MASK"
    assert alpha_mode(np.array([[0.5, 1.0]])) == "BLEND"


@pytest.mark.parametrize("axis", ["u", "v"])
def test_height_ramp_gives_the_analytic_normal(axis):
    k, size = 0.6, 32
    u = (np.arange(size) + 0.5) / size
    v = 1.0 - (np.arange(size) + 0.5) / size  # row 0 is the top, v = 1
    h = k * (u[None, :] + 0 * v[:, None]) if axis == "u" else k * (v[:, None] + 0 * u[None, :])
    n = height_normals(h, strength=1.0, surface_size=2.0)
    # the plane [-1, 1]^2: one texture unit is 2 surface units, so dh/ds = k / 2
    expect = np.array([-k / 2, 0.0, 1.0]) if axis == "u" else np.array([0.0, -k / 2, 1.0])
    expect /= np.linalg.norm(expect)
    assert np.abs(n - expect).max() < 1e-6


def test_exported_normal_map_shades_like_the_renderers_bump():
    """A height ramp rendered with the renderer's bump vs the exported normal map fed back
    as the normal channel: the same plane, the same light, the same pixels."""
    k = 0.8
    ramp = graph({"diffuse": [0.7, 0.7, 0.7], "height": "h"},
                 {"uv": {"type": "uv"},
                  "h": {"type": "math", "params": {"op": "multiply"},
                        "inputs": {"a": "uv.u", "b": k}}})
    maps = pbr_maps(ramp, 16)
    nm = maps.normal[8, 8].astype(float)
    mapped = graph({"diffuse": [0.7, 0.7, 0.7], "normal": [float(c) for c in nm]})
    scene = {"geometry": "plane", "lights": [{"type": "directional", "direction": [0.6, -0.3, -1.0],
                                              "intensity": 1.0}]}
    a = texgraph.render(ramp, scene, 48, 48)
    b = texgraph.render(mapped, scene, 48, 48)
    assert np.abs(a.astype(float) - b.astype(float))[8:40, 8:40].max() < 2e-3


def test_texture_set_files_and_encodings(tmp_path):
    g = texgraph.load("examples/layered.json")
    maps = pbr_maps(g, 32)
    man = write_texture_set(maps, tmp_path / "gl")
    stem = file_stem(g.name)
    for channel, entry in man["channels"].items():
        assert entry["file"] == f"{stem}_{channel}.png"
        assert (tmp_path / "gl" / entry["file"]).is_file()
    assert {"basecolor", "roughness", "metallic", "orm", "normal", "height"} <= set(man["channels"])
    diffuse = texgraph.bake(g, 32, 32, channels=["diffuse"])["diffuse"]
    base = np.asarray(Image.open(tmp_path / "gl" / f"{stem}_basecolor.png"))
    assert np.abs(base.astype(int) - linear_to_srgb8(diffuse).astype(int)).max() <= 1
    orm = np.asarray(Image.open(tmp_path / "gl" / f"{stem}_orm.png")).astype(float) / 255
    assert np.all(orm[..., 0] == 1.0) and np.all(orm[..., 2] == 0.0)
    assert np.abs(orm[..., 1] - maps.roughness).max() <= 0.5 / 255 + 1e-6
    h = man["channels"]["height"]
    codes = np.asarray(Image.open(tmp_path / "gl" / h["file"])).astype(float)
    decoded = h["offset"] + codes / 65535 * h["scale"]
    assert np.abs(decoded - maps.height_map).max() <= h["scale"] / 65535
    import OpenEXR

    with OpenEXR.File(str(tmp_path / "gl" / h["exr"])) as f:
        assert np.array_equal(f.channels()["Y"].pixels, maps.height_map)
    dx = write_texture_set(maps, tmp_path / "dx", normal="directx")
    gl_n = np.asarray(Image.open(tmp_path / "gl" / f"{stem}_normal.png")).astype(int)
    dx_n = np.asarray(Image.open(tmp_path / "dx" / f"{stem}_normal.png")).astype(int)
    assert dx["normal_convention"] == "directx"
    assert np.array_equal(gl_n[..., [0, 2]], dx_n[..., [0, 2]])
    assert np.abs(gl_n[..., 1] + dx_n[..., 1] - 255).max() <= 1  # green flipped


def test_tileability_is_detected():
    periodic = graph({"height": "n"}, {"n": {"type": "fbm", "params": {"scale": 4, "period": 4}}})
    plain = graph({"height": "n"}, {"n": {"type": "fbm", "params": {"scale": 4}}})
    assert tiles(periodic) and not tiles(plain)


def test_export_refuses_bad_arguments_by_name(tmp_path):
    g = graph({"diffuse": [0.5, 0.5, 0.5]})
    with pytest.raises(ValueError, match="format"):
        export(g, "fbx", tmp_path / "x")
    with pytest.raises(ValueError, match="geometry"):
        export(g, "glb", tmp_path / "x.glb", geometry="teapot")
    with pytest.raises(ValueError, match="size"):
        export(g, "textures", tmp_path / "x", size=0)


def test_cli_export_textures_json_summary(tmp_path, capsys):
    from texgraph.cli import main

    code = main(["export", "--example", "marble", "--format", "textures", "--size", "16",
                 "-o", str(tmp_path / "set"), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["ok"] and summary["export"]["format"] == "textures"
    assert all((tmp_path / "set" / f.split("/")[-1]).is_file() for f in summary["export"]["files"])
    assert main(["export", "--example", "marble", "--format", "fbx"]) == 2
    assert main(["export", "--example", "marble", "--size", "16x8", "-o", str(tmp_path / "y")]) == 1


def test_api_export_zip_and_refusals():
    from conftest import LOOPBACK
    from fastapi.testclient import TestClient

    from server import Settings, create_app

    client = TestClient(base_url=LOOPBACK, app=create_app(Settings(warmup=False)))
    g = json.loads(open("examples/marble.json").read())
    r = client.post("/api/export", json={"graph": g, "format": "textures", "size": 16})
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert 'filename="marble-textures.zip"' in r.headers["content-disposition"]
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert "marble/manifest.json" in names and "marble/marble_basecolor.png" in names
    assert json.loads(r.headers["x-texgraph-export"])["format"] == "textures"
    for body, field in (({"graph": g, "format": "fbx"}, "format"),
                        ({"graph": g, "size": 100000}, "size"),
                        ({"graph": {"texgraph": 1, "nodes": {"a": {"type": "nope"}}}}, "type")):
        r = client.post("/api/export", json=body)
        assert r.status_code == 422, body
        assert field in json.dumps(r.json()["problems"])


def test_a_tileable_graph_exports_repeating_textures(tmp_path):
    import pygltflib

    periodic = graph({"height": "n"}, {"n": {"type": "fbm", "params": {"scale": 4, "period": 4}}})
    plain = graph({"height": "n"}, {"n": {"type": "fbm", "params": {"scale": 4}}})
    for g, tiled, wrap in ((periodic, True, pygltflib.REPEAT),
                           (plain, False, pygltflib.CLAMP_TO_EDGE)):
        report = export(g, "glb", tmp_path / "m.glb", size=16)
        assert report["tileable"] is tiled
        sampler = pygltflib.GLTF2().load_binary(str(tmp_path / "m.glb")).samplers[0]
        assert (sampler.wrapS, sampler.wrapT) == (wrap, wrap)
