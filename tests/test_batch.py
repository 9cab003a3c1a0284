"""Variant batches (issue 16 §3): every variant's texture set equals a direct texgraph.bake
with its params, bit for bit (product and zip, threads and processes); index.csv / index.json
and the contact sheets say which variant is where; every bad --vary is refused before any
work with a message naming the node and the param (the validator's own for bad values);
resume keeps finished variants; the CLI runs it end to end."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import pytest

import texgraph
from texgraph.cli import main
from texgraph.core.errors import GraphError
from texgraph.images.imagecodec import decode_codes, encode_png
from texgraph.images.maps import encode_channel
from texgraph.scale import batch, run_batch
from texgraph.scale.batch import make_batch

ROOT = Path(__file__).resolve().parent.parent
GRAPH = ROOT / "examples" / "bricks.json"  # diffuse, specular, shininess and height (16 bit)
W, H = 32, 24


def _codes(data: bytes) -> np.ndarray:
    return decode_codes(data, 1 << 30, 1 << 30)[0]


def _with(params: dict) -> dict:
    """bricks.json with {"node.param": value} set: what a user would bake directly."""
    g = json.loads(GRAPH.read_text())
    for key, value in params.items():
        node, param = key.split(".")
        g["nodes"][node].setdefault("params", {})[param] = value
    return g


def _assert_equals_direct_bake(folder: Path, params: dict) -> None:
    direct = texgraph.bake(texgraph.load(_with(params), base_dir=GRAPH.parent), W, H)
    manifest = json.loads((folder / "manifest.json").read_text())
    assert list(manifest["channels"]) == list(direct)
    for ch, arr in direct.items():
        pixels, bits, srgb, entry = encode_channel(ch, arr)
        assert manifest["channels"][ch] == {**entry, "file": f"{ch}.png"}
        got = _codes((folder / f"{ch}.png").read_bytes())
        assert np.array_equal(got, _codes(encode_png(pixels, bits, srgb))), (folder, ch)


@pytest.fixture(scope="module")
def product(tmp_path_factory):
    """3 seeds x 2 speckle scales on the default (threads) scheduler, 4 thumbnails a sheet."""
    out = tmp_path_factory.mktemp("product")
    seen = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch, "PER_SHEET", 4)
        index = run_batch(GRAPH, ["wall.seed=0..2", "speckle.scale=4,8"], width=W, height=H,
                          out_dir=out, on_variant=lambda p: seen.append(p.done))
        index["variants"] = list(index["variants"])  # rows are built lazily: while patched
    return out, index, seen


def test_product_variants_equal_direct_bakes(product):
    out, index, seen = product
    assert index["count"] == 6 and index["baked"] == 6 and index["resumed"] == 0
    assert seen == [1, 2, 3, 4, 5, 6]
    expect = [{"wall.seed": s, "speckle.scale": c} for s in (0, 1, 2) for c in (4, 8)]
    assert [r["params"] for r in index["variants"]] == expect  # the last vary fastest
    for k, params in enumerate(expect):
        _assert_equals_direct_bake(out / f"{k:04d}", params)


def test_index_json_and_csv_name_every_variant_and_file(product):
    out, index, _ = product
    data = json.loads((out / "index.json").read_text())
    assert data["count"] == 6 and data["combine"] == "product"
    assert data["channels"] == ["diffuse", "specular", "shininess", "height"]
    assert [v["spec"] for v in data["vary"]] == ["wall.seed=0..2", "speckle.scale=4,8"]
    assert data["variants"] == list(index["variants"])
    row = data["variants"][3]
    assert row["id"] == "0003" and row["params"] == {"wall.seed": 1, "speckle.scale": 8}
    assert row["files"]["height"] == "0003/height.png" and row["sheet"] == "contact_sheet.png"
    assert all((out / f).is_file() for r in data["variants"] for f in r["files"].values())
    with open(out / "index.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    assert rows[3]["id"] == "0003" and rows[3]["wall.seed"] == "1"
    assert rows[3]["speckle.scale"] == "8" and rows[3]["diffuse"] == "0003/diffuse.png"
    assert (rows[5]["sheet"], rows[5]["col"], rows[5]["row"]) == ("contact_sheet_2.png", "1",
                                                                   "0")


def test_contact_sheets_hold_a_thumbnail_per_variant(product):
    from PIL import Image

    out, index, _ = product
    assert index["sheets"] == ["contact_sheet.png", "contact_sheet_2.png"]
    cell_w, cell_h = batch.THUMB + batch.GAP, batch.THUMB + batch.LABEL + batch.GAP
    first = np.asarray(Image.open(out / "contact_sheet.png").convert("RGB"))
    second = np.asarray(Image.open(out / "contact_sheet_2.png").convert("RGB"))
    assert first.shape == (2 * cell_h + batch.GAP, 2 * cell_w + batch.GAP, 3)  # 2 x 2
    assert second.shape == (cell_h + batch.GAP, 2 * cell_w + batch.GAP, 3)  # 2 cells, 1 row
    th = round(H * batch.THUMB / W)  # 32 x 24 -> 64 x 48, centred in its cell

    def thumb(sheet, col, row):
        x = batch.GAP + col * cell_w
        y = batch.GAP + row * cell_h + (batch.THUMB - th) // 2
        return sheet[y:y + th, x:x + batch.THUMB].astype(int)

    seed0, seed1 = thumb(first, 0, 0), thumb(first, 0, 1)  # variants 0 and 2
    assert np.abs(seed0 - seed1).mean() > 1  # other seed, other bricks
    mean = _codes((out / "0000" / "diffuse.png").read_bytes()).mean(axis=(0, 1))
    assert np.abs(seed0.mean(axis=(0, 1)) - mean).max() < 3  # it is the diffuse map


def test_zip_on_processes_equals_direct_bakes(tmp_path):
    index = run_batch(str(GRAPH), ["wall.seed=5,6,7", "brick.mode=multiply,screen,overlay",
                                   "wall.scale=2..3:0.5"], combine="zip", width=W, height=H,
                      channels=["diffuse", "height"], scheduler="processes", workers=2,
                      out_dir=tmp_path)
    assert index["count"] == 3 and index["scheduler"] == "processes"
    assert len(index["peak_rss"]["workers"]) >= 1
    for k, (seed, mode, scale) in enumerate(zip((5, 6, 7), ("multiply", "screen", "overlay"),
                                                (2.0, 2.5, 3.0), strict=True)):
        params = {"wall.seed": seed, "brick.mode": mode, "wall.scale": scale}
        assert index["variants"][k]["params"] == params
        direct = texgraph.bake(texgraph.load(_with(params)), W, H,
                               channels=["diffuse", "height"])
        for ch, arr in direct.items():
            pixels, bits, srgb, _ = encode_channel(ch, arr)
            assert np.array_equal(_codes((tmp_path / f"000{k}" / f"{ch}.png").read_bytes()),
                                  _codes(encode_png(pixels, bits, srgb)))


def test_a_variant_folder_is_what_texgraph_bake_writes(tmp_path, product):
    out, index, _ = product
    row = index["variants"][4]
    graph_file = tmp_path / "variant.json"
    graph_file.write_text(json.dumps(_with(row["params"])))
    assert main(["bake", str(graph_file), "--size", f"{W}x{H}", "--out",
                 str(tmp_path / "bake")]) == 0
    baked = sorted(p.name for p in (tmp_path / "bake").iterdir())
    assert baked == sorted(p.name for p in (out / row["dir"]).iterdir())
    for name in baked:  # PNG bytes and manifest.json, byte for byte
        assert (tmp_path / "bake" / name).read_bytes() == (out / row["dir"] / name).read_bytes()


@pytest.mark.parametrize("spec, node, field, text", [
    ("wal.seed=0..3", "wal", "--vary", "no such node in the graph (did you mean 'wall'?)"),
    ("wall.sed=0..3", "wall", "params.sed", "unknown param for bricks (did you mean 'seed'?)"),
    ("brick.base=1,2", "brick", "params.base", "that is an input; --vary sets params"),
    ("wall.seed", None, "--vary", "is not NODE.PARAM=VALUES"),
    ("wall.seed=", "wall", "params.seed", "no values"),
    ("wall.seed=5..1", "wall", "params.seed", "count down with a negative step: 5..1:-1"),
    ("wall.seed=0..1:-1", "wall", "params.seed", "the step goes away from 1"),
    ("wall.seed=0..4:0", "wall", "params.seed", "the step must not be 0"),
    ("wall.scale=0.5..2", "wall", "params.scale", "give a step for other numbers"),
    ("brick.mode=0..3", "brick", "params.mode", "a range a..b needs a number param"),
    ("tint.stops=1,2", "tint", "params.stops", "JSON list form"),
    ("wall.seed=[1, 2", "wall", "params.seed", "must be a JSON list"),
    ("wall.seed=0..2000000", "wall", "params.seed", "more than the limit of 1000000"),
])
def test_bad_vary_specs_are_refused_before_any_work(tmp_path, spec, node, field, text):
    out = tmp_path / "out"
    with pytest.raises(GraphError) as exc:
        run_batch(GRAPH, [spec], width=8, out_dir=out)
    (problem,) = exc.value.problems
    assert (problem.node, problem.field) == (node, field) and text in problem.message
    assert not out.exists()


@pytest.mark.parametrize("spec, value", [
    ("speckle.octaves=4,40", 40),  # above the maximum
    ("wall.seed=1,-3", -3),  # below a seed's range
    ("wall.scale=2,big", "big"),  # not a number
    ("brick.mode=multiply,plaid", "plaid"),  # not a choice
    ("wall.offset=0/0/0,1/2", "1/2"),  # not a vector
    ("brick.opacity=[0.5, true]", True),  # JSON values are checked as well
])
def test_bad_values_get_the_validators_message_naming_the_variant(spec, value):
    node, param = spec.split("=")[0].split(".")
    with pytest.raises(GraphError) as direct:  # what the validator says of that value
        texgraph.load(_with({f"{node}.{param}": value}))
    expected = [p for p in direct.value.problems if p.field == f"params.{param}"][0]
    with pytest.raises(GraphError) as exc:
        make_batch(GRAPH, ["wall.rotation=0/0/0,0/0/90", spec])  # 2 x 2: value 1 is k = 1
    (problem,) = exc.value.problems
    assert (problem.node, problem.field) == (node, f"params.{param}")
    assert problem.message.startswith(expected.message + " (variant 1: wall.rotation=0/0/0, ")
    with pytest.raises(GraphError, match="variant 2: "):  # first axis: a stride of 2
        make_batch(GRAPH, [spec, "wall.rotation=0/0/0,0/0/90"])


def test_a_variant_that_fails_to_evaluate_is_named(tmp_path):
    from PIL import Image

    Image.new("RGB", (4, 4), (200, 10, 10)).save(tmp_path / "ok.png")
    graph = tmp_path / "g.json"
    graph.write_text(json.dumps({"texgraph": 1, "nodes": {"img": {"type": "image", "params": {
        "source": "ok.png"}}}, "outputs": {"diffuse": "img"}}))
    with pytest.raises(texgraph.EvaluationError) as exc:  # valid graph, missing file
        run_batch(graph, ["img.source=ok.png,missing.png"], width=8, out_dir=tmp_path / "o")
    assert exc.value.node == "img" and exc.value.field == "params.source"
    assert str(exc.value).endswith("(variant 1: img.source=missing.png)")
    assert (tmp_path / "o" / "0000" / "manifest.json").is_file()


def test_combinations_counts_and_the_variant_limit():
    with pytest.raises(GraphError, match="zip needs equal lengths: wall.seed has 3, "
                                         "speckle.scale has 2"):
        make_batch(GRAPH, ["wall.seed=0..2", "speckle.scale=4,8"], combine="zip")
    with pytest.raises(GraphError, match=r"2000000 variants \(1000000 x 2\) exceed the limit"):
        make_batch(GRAPH, ["wall.seed=0..999999", "speckle.scale=4,8"])
    with pytest.raises(GraphError, match="varied more than once"):
        make_batch(GRAPH, ["wall.seed=1,2", "wall.seed=3"])
    with pytest.raises(ValueError, match="combine must be product or zip"):
        make_batch(GRAPH, ["wall.seed=1,2"], combine="outer")
    t0 = time.perf_counter()
    job = make_batch(GRAPH, ["wall.seed=0..999999"])  # a million variants: checked quickly
    assert time.perf_counter() - t0 < 5 and job.count == 1_000_000
    assert job.vid(7) == "000007" and job.params(999_999) == {"wall.seed": 999_999}


def test_value_syntax():
    job = make_batch(GRAPH, ["wall.scale=0..1:0.25", "wall.seed=10..0:-5",
                             "wall.offset=0.1/0.2/0.3,2", "wall.antialias=auto,off",
                             'speckle.scale=[3, 4.5]', "brick.opacity=1e-1,.5"])
    values = {v.key: list(v.values) for v in job.varies}
    assert values == {"wall.scale": [0.0, 0.25, 0.5, 0.75, 1.0], "wall.seed": [10, 5, 0],
                      "wall.offset": [[0.1, 0.2, 0.3], 2], "wall.antialias": ["auto", "off"],
                      "speckle.scale": [3, 4.5], "brick.opacity": [0.1, 0.5]}
    assert make_batch(GRAPH, ["wall.scale=0..0.3:0.1"]).varies[0].values == (0.0, 0.1, 0.2,
                                                                             0.3)


def test_cli_batch_end_to_end_and_resume(tmp_path, capsys):
    out = tmp_path / "b"
    args = ["batch", "--example", "bricks", "--vary", "wall.seed=0..3", "--size", "16",
            "--out", str(out), "--json"]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and summary["command"] == "batch" and summary["variants"] == 4
    assert summary["baked"] == 4 and Path(summary["index"]["csv"]).is_file()
    assert [Path(s).name for s in summary["sheets"]] == ["contact_sheet.png"]
    sheet = (out / "contact_sheet.png").read_bytes()
    index = (out / "index.json").read_bytes()
    _ = capsys.readouterr()
    assert main(args) == 1  # the folder holds a batch: refused, nothing touched
    assert "already holds a batch" in capsys.readouterr().err
    (out / "0002" / "manifest.json").unlink()  # as if killed while writing variant 2
    assert main([*args, "--resume", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["baked"], summary["resumed"]) == (1, 3)
    assert (out / "contact_sheet.png").read_bytes() == sheet  # thumbnails read back alike
    assert (out / "index.json").read_bytes() == index
    assert main([*args[:4], "wall.seed=0..4", *args[5:], "--resume"]) == 1
    assert "a different one" in capsys.readouterr().err


def test_cli_batch_errors_and_usage(tmp_path, capsys):
    out = tmp_path / "b"
    code = main(["batch", "--example", "bricks", "--vary", "wall.sed=1,2", "--out", str(out),
                 "--json"])
    assert code == 1 and not out.exists()
    (err,) = json.loads(capsys.readouterr().out)["errors"]
    assert (err["node"], err["field"]) == ("wall", "params.sed") and "'seed'" in err["text"]
    assert main(["batch", "--example", "bricks", "--out", str(out)]) == 2  # no --vary
    assert main(["batch", "--example", "bricks", "--vary", "wall.seed=1", "--combine",
                 "outer"]) == 2
    assert main(["batch", "--example", "bricks", "--vary", "wall.seed=1", "--workers",
                 "0"]) == 2
    assert main(["batch", "--vary", "wall.seed=1"]) == 2  # neither GRAPH nor --example
    capsys.readouterr()
    assert main(["batch", "--help"]) == 0
    assert "--combine" in capsys.readouterr().out
