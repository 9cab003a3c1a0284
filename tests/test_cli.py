"""The texgraph command: bake, render (still and animated), validate, examples, nodes, schema,
exit codes (0 ok, 1 invalid input, 2 usage) and --json summaries."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from texgraph.cli import main
from texgraph.core.spec import REGISTRY

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"


def test_bake_writes_one_png_per_channel_with_manifest(tmp_path, capsys):
    assert main(["bake", str(EX / "stone.json"), "--size", "32", "--out", str(tmp_path),
                 "--npy"]) == 0
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert set(manifest["channels"]) == {"diffuse", "specular", "shininess", "normal"}
    diffuse = Image.open(tmp_path / "diffuse.png")
    assert diffuse.size == (32, 32) and diffuse.mode == "RGB"
    normal = np.asarray(Image.open(tmp_path / "normal.png"), np.float64) / 255 * 2 - 1
    raw = np.load(tmp_path / "normal.npy")
    np.testing.assert_allclose(normal, raw, atol=1.5 / 255 * 2)  # 8-bit (N + 1) / 2
    shin = manifest["channels"]["shininess"]
    assert shin["bits"] == 16 and shin["encoding"] == "linear"
    # sRGB encoding of colour channels: decode and compare with the float data
    d = np.asarray(diffuse, np.float64) / 255
    lin = np.where(d <= 0.04045, d / 12.92, ((d + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(lin, np.load(tmp_path / "diffuse.npy"), atol=0.01)


def test_bake_height_is_16_bit_with_stated_range(tmp_path):
    assert main(["bake", str(EX / "planet.json"), "--size", "24", "--channels", "height",
                 "--out", str(tmp_path), "--npy"]) == 0
    entry = json.loads((tmp_path / "manifest.json").read_text())["channels"]["height"]
    img = np.asarray(Image.open(tmp_path / "height.png"), np.float64)
    assert img.max() > 255  # really 16-bit
    decoded = entry["offset"] + img / 65535 * entry["scale"]
    np.testing.assert_allclose(decoded, np.load(tmp_path / "height.npy"), atol=entry["scale"] / 6e4)


def test_validate_reports_node_and_field(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"texgraph": 1, "nodes": {"n": {"type": "fbm",
                                                             "params": {"octave": 3}}}}))
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "node 'n'" in err and "params.octave" in err and "'octaves'" in err
    assert main(["validate", str(EX / "marble.json")]) == 0


def test_nodes_and_schema_come_from_the_registry(capsys):
    assert main(["nodes", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["nodes"]
    assert {n["type"] for n in listed} == set(REGISTRY)
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["properties"]["texgraph"]["const"] == 1


def _frames(path, n: int) -> list[np.ndarray]:
    """The n frames of an animated image as float RGB arrays (checks there are n)."""
    anim = Image.open(path)
    assert anim.n_frames == n
    out = []
    for k in range(n):
        anim.seek(k)
        out.append(np.asarray(anim.convert("RGB"), np.float64))
    return out


def test_render_still_and_animation(tmp_path):
    out = tmp_path / "p.png"
    assert main(["render", str(EX / "marble.json"), "--size", "48", "--model", "blinn-phong",
                 "-o", str(out)]) == 0
    im = Image.open(out)
    assert im.size == (48, 48) and im.mode == "RGBA"
    gif = tmp_path / "a.gif"
    assert main(["render", str(EX / "clouds.json"), "--size", "32", "--frames", "3",
                 "--fps", "10", "-o", str(gif)]) == 0
    frames = _frames(gif, 3)
    assert np.abs(frames[0] - frames[2]).mean() > 0.1  # the clouds move


def test_cli_entry_point_runs_as_a_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "texgraph.cli", "validate",
                        str(EX / "nope.json")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and "cannot read graph file" in r.stderr


def test_version_names_the_kernel_cache(capsys):
    import texgraph
    from texgraph.kernels.compile_cache import cache_dir

    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"texgraph {texgraph.__version__} ") and cache_dir() in out


def test_exit_codes_are_0_ok_1_invalid_input_2_usage(tmp_path, capsys):
    assert main(["validate", "--example", "marble"]) == 0
    assert main(["no-such-command"]) == 2
    assert main(["bake", "--size", "0", str(EX / "marble.json")]) == 2
    assert main(["render"]) == 2  # neither GRAPH nor --example
    assert main(["render", str(EX / "marble.json"), "--example", "marble"]) == 2
    assert main(["render", str(EX / "marble.json"), "--frames", "0"]) == 2
    assert main(["validate", str(tmp_path / "missing.json")]) == 1
    assert main(["validate", "--example", "no-such-example"]) == 1
    bad_scene = tmp_path / "scene.json"
    bad_scene.write_text('{"geometry": "dodecahedron"}')
    assert main(["render", "--example", "marble", "--scene", str(bad_scene), "--size", "8",
                 "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert "no example named 'no-such-example'" in err and "marble" in err
    assert "geometry" in err


def test_json_summaries_for_scripts(tmp_path, capsys):
    out_dir = tmp_path / "maps"
    assert main(["bake", "--example", "stone", "--size", "16", "--out", str(out_dir),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] is True and summary["command"] == "bake"
    assert {Path(f).name for f in summary["files"]} == {f"{c}.png" for c in summary["channels"]}
    assert all(Path(f).is_file() for f in summary["files"])
    assert summary["stats"]["nodes_evaluated"] > 0 and summary["graph"]["name"]

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"texgraph": 1, "nodes": {"n": {"type": "fbm",
                                                             "params": {"octaves": -3}}}}))
    assert main(["--json", "validate", str(bad)]) == 1
    failed = json.loads(capsys.readouterr().out)
    assert failed["ok"] is False and failed["exit_code"] == 1
    assert failed["errors"][0]["node"] == "n" and failed["errors"][0]["field"] == \
        "params.octaves"

    assert main(["examples", "--json"]) == 0
    names = {e["name"] for e in json.loads(capsys.readouterr().out)["examples"]}
    assert names == {p.stem for p in EX.glob("*.json")}


def test_render_an_example_by_name_from_anywhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no checkout-relative path is involved
    assert main(["render", "--example", "marble", "--size", "24", "-o", "m.png"]) == 0
    assert Image.open(tmp_path / "m.png").size == (24, 24)


def test_render_on_a_mesh_and_a_bad_mesh_named(tmp_path, capsys):
    from PIL import Image

    from texgraph.cli import main

    out = tmp_path / "cube.png"
    assert main(["render", "--example", "marble", "--mesh",
                 str(ROOT / "examples" / "meshes" / "rounded_cube.obj"), "--size", "64",
                 "-o", str(out)]) == 0
    alpha = np.asarray(Image.open(out))[..., 3]
    assert 0.2 < (alpha > 0).mean() < 0.9  # the cube covers part of the frame
    bad = tmp_path / "empty.obj"
    bad.write_bytes(b"")
    capsys.readouterr()
    assert main(["render", "--example", "marble", "--mesh", str(bad), "-o",
                 str(tmp_path / "x.png")]) == 1
    assert "empty.obj" in capsys.readouterr().err


def test_animation_frames_on_a_mesh(tmp_path):
    from texgraph.cli import main

    ball = str(ROOT / "examples" / "meshes" / "shader_ball.obj")
    gif = tmp_path / "ball.gif"
    assert main(["render", str(EX / "clouds.json"), "--mesh", ball, "--size", "48",
                 "--frames", "3", "--fps", "10", "-o", str(gif)]) == 0
    still = tmp_path / "still.png"
    assert main(["render", str(EX / "clouds.json"), "--mesh", ball, "--size", "48",
                 "-o", str(still)]) == 0
    covered = np.asarray(Image.open(still))[..., 3] > 0
    assert 0.2 < covered.mean() < 0.9
    frames = _frames(gif, 3)
    moved = np.abs(frames[0] - frames[2]).mean(axis=2)
    assert moved[covered].mean() > 0.5 and moved[~covered].max() == 0  # only the mesh changes


def test_mesh_without_uv_warns_on_the_cli(tmp_path, capsys):
    from texgraph.cli import main

    (tmp_path / "tri.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n")
    graph = tmp_path / "g.json"
    graph.write_text('{"texgraph": 1, "nodes": {"coords": {"type": "uv"}}, '
                     '"outputs": {"diffuse": "coords.u"}}')
    capsys.readouterr()
    assert main(["render", str(graph), "--mesh", str(tmp_path / "tri.obj"), "--size", "16",
                 "-o", str(tmp_path / "t.png")]) == 0
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert "has no uv" in text and "'coords'" in text and "tri.obj" in text
