"""Tiled bakes on Dask (issue 16 §2): lazy dask arrays and folder bakes equal the in-process
bake bit for bit (Zarr data, PNG pixels, EXR values); resume keeps verified tiles and
re-bakes damaged ones; refusals name their cause; a bad scheduler address fails fast."""

from __future__ import annotations

import json
import time
from pathlib import Path

import dask
import numpy as np
import pytest
import zarr

import texgraph
from texgraph.cli import main
from texgraph.images.imagecodec import decode_codes, encode_png
from texgraph.images.maps import encode_channel
from texgraph.scale import ScaleError, bake_tiled, bake_to_folder, plan

ROOT = Path(__file__).resolve().parent.parent
GRAPH = ROOT / "examples" / "bricks.json"  # colour, shininess and height channels
W, H, T = 300, 200, 128


@pytest.fixture(scope="module")
def whole():
    return texgraph.bake(texgraph.load(GRAPH), W, H)


def _codes(data: bytes) -> np.ndarray:
    return decode_codes(data, 1 << 30, 1 << 30)[0]


def test_plan_covers_the_image_once():
    tiles = plan(W, H, T)
    cover = np.zeros((H, W), int)
    for t in tiles:
        cover[t.y0:t.y0 + t.h, t.x0:t.x0 + t.w] += 1
    assert (cover == 1).all() and len(tiles) == 3 * 2
    assert [t.index for t in tiles] == list(range(len(tiles)))


def test_lazy_dask_arrays_equal_the_bake(whole):
    arrays = bake_tiled(GRAPH, W, H, tile=T)
    assert set(arrays) == set(whole)
    assert arrays["diffuse"].chunks == ((128, 72), (128, 128, 44), (3,))
    for ch, arr in zip(arrays, dask.compute(*arrays.values(), scheduler="threads"),
                       strict=True):
        assert arr.dtype == np.float32 and np.array_equal(arr, whole[ch]), ch


def test_folder_bake_equals_the_bake_in_every_format(tmp_path, whole):
    manifest = bake_to_folder(GRAPH, W, H, tmp_path, tile=T,
                              formats=("zarr", "png", "png16", "exr"))
    assert manifest["tiles"] == {"total": 6, "baked": 6, "resumed": 0}
    assert json.loads((tmp_path / "manifest.json").read_text()) == manifest
    import OpenEXR

    for ch, arr in whole.items():
        entry = manifest["channels"][ch]
        assert np.array_equal(zarr.open_array(str(tmp_path / entry["zarr"]))[:], arr)
        pixels, bits, srgb, enc = encode_channel(ch, arr)
        assert np.array_equal(_codes((tmp_path / entry["png"]["file"]).read_bytes()),
                              _codes(encode_png(pixels, bits, srgb))), ch
        assert entry["png"]["bits"] == enc["bits"]
        if ch == "height":  # the PNG's range is the whole image's (second pass)
            assert entry["png"]["offset"] == enc["offset"]
        sixteen = _codes((tmp_path / entry["png16"]["file"]).read_bytes())
        assert sixteen.dtype == np.uint16
        exr = OpenEXR.File(str(tmp_path / entry["exr"]["file"])).channels()
        got = exr["RGB"].pixels if "RGB" in exr else exr["Y"].pixels
        assert np.array_equal(got.reshape(arr.shape), arr), ch
    assert manifest["peak_rss"]["client"] > 0 and manifest["peak_rss"]["workers"]
    assert not list(tmp_path.glob(".*.tmp"))


def test_resume_keeps_verified_tiles_and_rebakes_damaged_ones(tmp_path, whole):
    bake_to_folder(GRAPH, W, H, tmp_path, tile=T, formats=("zarr", "png"))
    marks = sorted((tmp_path / ".tiles").glob("*.json"))
    assert len(marks) == 6
    marks[0].unlink()  # a tile the killed run never finished
    z = zarr.open_array(str(tmp_path / "height.zarr"), mode="r+")
    z[130:140, 130:140] = 7.0  # a damaged chunk (tile 4): its checksum no longer matches
    (tmp_path / "height.png").unlink()
    again = bake_to_folder(GRAPH, W, H, tmp_path, tile=T, formats=("zarr", "png"), resume=True)
    assert again["tiles"] == {"total": 6, "baked": 2, "resumed": 4}
    for ch, arr in whole.items():
        assert np.array_equal(zarr.open_array(str(tmp_path / f"{ch}.zarr"))[:], arr)
    pixels, bits, srgb, _ = encode_channel("height", whole["height"])
    assert np.array_equal(_codes((tmp_path / "height.png").read_bytes()),
                          _codes(encode_png(pixels, bits, srgb)))


def test_refusals_name_the_cause(tmp_path):
    bake_to_folder(GRAPH, 64, 64, tmp_path, tile=32, formats=("zarr",))
    with pytest.raises(ScaleError, match="already holds a tiled bake"):
        bake_to_folder(GRAPH, 64, 64, tmp_path, tile=32)
    with pytest.raises(ScaleError, match="different bake"):
        bake_to_folder(GRAPH, 64, 48, tmp_path, tile=32, resume=True)
    with pytest.raises(ValueError, match="unknown output format 'tiff'"):
        bake_to_folder(GRAPH, 64, 64, tmp_path / "b", tile=32, formats=("tiff",))
    with pytest.raises(ValueError, match="unknown scheduler"):
        bake_to_folder(GRAPH, 64, 64, tmp_path / "c", tile=32, scheduler="gpu")


def test_a_bad_scheduler_address_fails_within_seconds(tmp_path):
    t0 = time.monotonic()
    with pytest.raises(ScaleError, match=r"cannot reach the Dask scheduler at tcp://127\.0\.0"):
        bake_to_folder(GRAPH, 64, 64, tmp_path, tile=32, scheduler="tcp://127.0.0.1:9",
                       formats=("zarr",))
    assert time.monotonic() - t0 < 20


def test_cli_tiled_bake(tmp_path, capsys, whole):
    out = tmp_path / "out"
    assert main(["bake", str(GRAPH), "--size", f"{W}x{H}", "--tile", str(T), "--out",
                 str(out), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["ok"] and summary["tiles"]["total"] == 6
    assert "tiles 6/6" in captured.err  # the progress bar
    assert np.array_equal(zarr.open_array(str(out / "height.zarr"))[:], whole["height"])
    assert main(["bake", str(GRAPH), "--size", "20000", "--out", str(tmp_path / "x")]) == 1
    assert "needs a tiled bake" in capsys.readouterr().err


def test_resume_after_the_bake_process_is_killed(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    out = tmp_path / "killed"
    args = ["bake", str(GRAPH), "--size", "384", "--tile", "32", "--out", str(out),
            "--format", "zarr,png", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "texgraph.cli", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path,
                            env={**os.environ, "TEXGRAPH_PLUGINS": "0"})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / ".tiles").glob("*.json"))) >= 20:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    done_before = len(list((out / ".tiles").glob("*.json")))
    assert 20 <= done_before < 144 and not (out / "manifest.json").exists()
    assert main([*args, "--resume"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["tiles"]["resumed"] >= done_before - 2  # a torn last record is re-baked
    assert manifest["tiles"]["baked"] + manifest["tiles"]["resumed"] == 144
    whole = texgraph.bake(texgraph.load(GRAPH), 384, 384)
    for ch, arr in whole.items():
        assert np.array_equal(zarr.open_array(str(out / f"{ch}.zarr"))[:], arr), ch
        pixels, bits, srgb, _ = encode_channel(ch, arr)
        assert np.array_equal(_codes((out / f"{ch}.png").read_bytes()),
                              _codes(encode_png(pixels, bits, srgb))), ch


def test_a_worker_killed_mid_bake_loses_no_tile(tmp_path):
    import os
    import signal

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, memory_limit="2GiB",
                      env={"TEXGRAPH_THREADS": "1"}) as cluster, Client(cluster) as client:
        pids = sorted(client.run(os.getpid).values())
        killed = []

        def kill_one(prog):
            if prog.done == 3 and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        manifest = bake_to_folder(GRAPH, 256, 256, tmp_path, tile=32, formats=("zarr",),
                                  scheduler=cluster.scheduler_address, on_tile=kill_one)
    assert killed and manifest["tiles"]["baked"] == 64
    whole = texgraph.bake(texgraph.load(GRAPH), 256, 256)
    for ch, arr in whole.items():
        assert np.array_equal(zarr.open_array(str(tmp_path / f"{ch}.zarr"))[:], arr), ch


def test_errors_survive_the_trip_from_a_worker():
    import pickle

    from texgraph.core.errors import EvaluationError, GraphError, Problem

    g = pickle.loads(pickle.dumps(GraphError([Problem("n", "params.scale", "too big")])))
    assert str(g) == "node 'n': params.scale: too big" and g.problems[0].node == "n"
    e = pickle.loads(pickle.dumps(EvaluationError("img", "image", "no such file",
                                                  "params.source")))
    assert (e.node, e.node_type, e.field, e.message) == ("img", "image", "params.source",
                                                         "no such file")
    assert str(e) == "node 'img' (image): params.source: no such file"
