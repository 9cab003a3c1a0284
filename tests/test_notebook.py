"""Rich display in Jupyter (texgraph.notebook): a graph's HTML holds its node table and
base64 PNGs of the expected sizes, is evaluated once per graph content, keeps the size caps
and survives a graph that fails to evaluate; bake and render results are the plain dict and
array they were; docs/notebook.ipynb runs in a kernel of this venv and shows the reprs."""

from __future__ import annotations

import base64
import io
import json
import pickle
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import texgraph
from texgraph import notebook
from texgraph.images.imagecodec import linear_to_srgb8

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "docs" / "notebook.ipynb"
IMG = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)" width="(\d+)" '
                 r'height="(\d+)"')


def images_in(html: str) -> list[Image.Image]:
    """Every inline PNG of ``html``, decoded; each one's width / height attributes match."""
    out = []
    for data, w, h in IMG.findall(html):
        im = Image.open(io.BytesIO(base64.b64decode(data)))
        im.load()
        assert im.size == (int(w), int(h))
        out.append(im)
    return out


@pytest.fixture
def marble():
    notebook.clear_cache()
    return texgraph.load(ROOT / "examples" / "marble.json")


@pytest.fixture
def calls(monkeypatch):
    """Counts of texgraph.api.bake / render calls (the functions a graph's display uses)."""
    counts = {"bake": 0, "render": 0}
    for name in counts:
        original = getattr(texgraph.api, name)

        def counted(*a, _name=name, _original=original, **kw):
            counts[_name] += 1
            return _original(*a, **kw)

        monkeypatch.setattr(texgraph.api, name, counted)
    return counts


def test_graph_html_shows_preview_channel_thumbnails_and_node_table(marble):
    html = marble._repr_html_()
    ims = images_in(html)
    assert [im.size for im in ims] == [(192, 192)] + [(96, 96)] * 3  # preview, 3 channels
    assert ims[0].mode == "RGBA"
    assert np.asarray(ims[0])[..., 3].max() == 255 and np.asarray(ims[0])[0, 0, 3] == 0
    for name in ("diffuse", "specular", "shininess"):
        assert f"<b>{name}</b>" in html
    assert '<table class="texgraph-nodes"' in html
    rows = re.findall(r"<tr>(.*?)</tr>", html)
    assert len(rows) == 1 + 3  # header + one per node
    assert "<td" in rows[1] and ">veins</td>" in rows[1] and ">marble</td>" in rows[1]
    assert "frequency=4.0" in rows[1] and "value \u2190 veins" in rows[2]
    assert "diffuse \u2190 tint" in html  # the outputs line
    png = marble._repr_png_()
    assert Image.open(io.BytesIO(png)).size == (192, 192)


def test_a_graph_is_evaluated_once_per_content(marble, calls):
    first = marble._repr_html_()
    assert calls == {"bake": 1, "render": 1}
    assert marble._repr_html_() == first
    marble._repr_png_()  # Jupyter asks for both: one evaluation
    texgraph.load(ROOT / "examples" / "marble.json")._repr_html_()  # same content
    assert calls == {"bake": 1, "render": 1}
    data = marble.to_dict()
    data["nodes"]["veins"]["params"]["frequency"] = 8.0
    edited = texgraph.load(data, base_dir=marble.base_dir)
    assert edited._repr_html_() != first
    assert calls == {"bake": 2, "render": 2}
    data["ui"] = {"nodes": {"veins": {"x": 10, "y": 20}}}  # editor-only: same display
    texgraph.load(data, base_dir=marble.base_dir)._repr_html_()
    assert calls == {"bake": 2, "render": 2}


def test_size_caps_hold_for_a_large_request(marble):
    html = notebook.graph_html(marble, preview=4096, thumb=100_000)
    sizes = [im.size for im in images_in(html)]
    assert sizes == [(512, 512)] * 4 and notebook.MAX_SIDE == 512
    assert Image.open(io.BytesIO(notebook.graph_png(marble, preview=9999))).size == (512, 512)
    big = texgraph.bake(marble, 1500, 700, channels=["diffuse", "shininess"])
    # box-filtered by a whole factor: 8 x 8 pixels per thumbnail pixel, 3 x 3 at the cap
    assert [im.size for im in images_in(big._repr_html_())] == [(187, 87)] * 2
    assert Image.open(io.BytesIO(notebook.channel_png("diffuse", big["diffuse"], side=10**6))
                      ).size == (500, 233)
    wide = np.zeros((3, 5000), np.float32)  # thinner than the box: one pixel thick
    w, h = Image.open(io.BytesIO(notebook.channel_png("height", wide))).size
    assert 150 <= w <= 192 and h == 1
    many = notebook.BakeResult({f"n{i}.out": np.zeros((4, 4), np.float32) for i in range(20)})
    html = many._repr_html_()
    assert len(images_in(html)) == notebook.MAX_CHANNELS and "\u2026 8 more" in html


def test_node_tables_stop_after_max_rows():
    nodes = {f"n{i}": {"type": "invert", "inputs": {"value": f"n{i - 1}"} if i else {}}
             for i in range(55)}
    g = texgraph.load({"texgraph": 1, "name": "chain", "nodes": nodes,
                       "outputs": {"height": "n54"}})
    table = notebook.node_table(g)
    assert table.count("<tr>") == 1 + notebook.MAX_ROWS + 1
    assert "\u2026 15 more nodes" in table and ">n39</td>" in table and ">n40</td>" not in table


def test_a_graph_that_fails_to_evaluate_still_displays():
    notebook.clear_cache()
    g = texgraph.load({"texgraph": 1, "name": "broken <i>", "nodes": {
        "img": {"type": "image", "params": {"source": "missing_<b>.png"}}},
        "outputs": {"diffuse": "img"}})
    html = g._repr_html_()
    assert "broken &lt;i&gt;" in html and ">img</td>" in html and ">image</td>" in html
    assert "texgraph-error" in html and "EvaluationError" in html
    assert "missing_&lt;b&gt;.png" in html and "<b>.png" not in html
    assert images_in(html) == []
    assert g._repr_png_() is None
    not_a_graph = object()
    assert "cannot display" in notebook.graph_html(not_a_graph)
    assert notebook.graph_png(not_a_graph) is None


def test_bake_result_is_the_plain_dict(marble):
    maps, stats = texgraph.bake(marble, 24, 16, return_stats=True)
    plain = texgraph.bake(marble, 24, 16, engine=texgraph.Engine())
    assert isinstance(maps, dict) and type(maps) is notebook.BakeResult
    assert isinstance(stats, texgraph.Stats)
    assert list(maps) == list(plain) == ["diffuse", "specular", "shininess"]
    assert dict(maps) == maps and maps == dict(maps)
    assert all(np.array_equal(maps[k], plain[k]) and maps[k].dtype == np.float32
               and type(maps[k]) is np.ndarray for k in maps)
    back = pickle.loads(pickle.dumps(maps))
    assert type(back) is notebook.BakeResult and back.sockets == maps.sockets
    assert list(back) == list(maps) and all(np.array_equal(back[k], maps[k]) for k in maps)
    assert maps.sockets == {"diffuse": "color", "specular": "color", "shininess": "float"}
    html = maps._repr_html_()
    assert [im.size for im in images_in(html)] == [(24, 16)] * 3
    assert "16\u00d724\u00d73 float32" in html and "16\u00d724 float32" in html
    lo, hi = float(maps["diffuse"].min()), float(maps["diffuse"].max())
    assert f"{lo:.4g} .. {hi:.4g}" in html
    node = texgraph.bake(marble, 8, 8, node="veins")
    assert node.sockets == {"veins.value": "float"}
    assert [im.size for im in images_in(node._repr_html_())] == [(8, 8)]


def test_displayed_channels_follow_the_conventions():
    """Colour sRGB-encoded, normal 0.5 + 0.5 v, height over its range; NaN and inf shown
    as finite values, never failing."""
    colour = np.full((2, 2, 3), 0.5, np.float32)
    normal = np.zeros((2, 2, 3), np.float32)
    normal[..., 2] = 1.0
    height = np.array([[0.0, 1.0], [np.nan, np.inf]], np.float32)
    shown = {name: np.asarray(Image.open(io.BytesIO(notebook.channel_png(name, a))))
             for name, a in (("diffuse", colour), ("normal", normal), ("height", height))}
    assert (shown["diffuse"] == linear_to_srgb8(0.5)).all()
    assert (shown["normal"][..., :2] == 128).all() and (shown["normal"][..., 2] == 255).all()
    assert shown["height"][0, 0] == 0 and shown["height"][1, 0] == 0  # NaN -> 0
    assert shown["height"][1, 1] == 255
    html = notebook.BakeResult({"height": height, "junk": "not an array"})._repr_html_()
    assert len(images_in(html)) == 1 and "cannot display" in html


def test_render_result_is_the_plain_array(marble):
    img = texgraph.render(marble, None, 40, 32, output="srgb8")
    plain = texgraph.render(marble, None, 40, 32, output="srgb8", engine=texgraph.Engine())
    assert isinstance(img, np.ndarray) and type(img) is notebook.RenderResult
    assert img.dtype == np.uint8 and img.shape == (32, 40, 4)
    assert img.tobytes() == plain.tobytes() and np.array_equal(img, plain)
    assert type(np.asarray(img)) is np.ndarray
    assert type(img.max()) is np.uint8 and type(img.mean()) is np.float64
    assert type(img[1:3]) is notebook.RenderResult and (img[1:3] == plain[1:3]).all()
    back = pickle.loads(pickle.dumps(img))
    assert type(back) is notebook.RenderResult and back.tobytes() == img.tobytes()
    shown = np.asarray(Image.open(io.BytesIO(img._repr_png_())))
    assert shown.shape == (32, 40, 4) and np.array_equal(shown, np.asarray(img))
    assert img[0, 0]._repr_png_() is None and img[0, 0, 0].shape == ()  # not images
    linear, stats = texgraph.render(marble, None, 40, 32, return_stats=True)
    assert linear.dtype == np.float32 and isinstance(stats, texgraph.Stats)
    shown = np.asarray(Image.open(io.BytesIO(linear._repr_png_())))
    expect = linear_to_srgb8(np.clip(np.asarray(linear[..., :3], np.float64), 0.0, 1.0))
    assert np.array_equal(shown[..., :3], expect)
    bad = np.full((4, 4, 4), np.nan, np.float32).view(notebook.RenderResult)
    assert (np.asarray(Image.open(io.BytesIO(bad._repr_png_()))) == 0).all()
    big = np.zeros((1024, 2048, 4), np.uint8).view(notebook.RenderResult)
    assert Image.open(io.BytesIO(big._repr_png_())).size == (512, 256)


def test_the_committed_notebook_has_no_outputs():
    nb = json.loads(NOTEBOOK.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code and all(c["outputs"] == [] and c["execution_count"] is None for c in code)


def test_the_example_notebook_runs_and_shows_the_reprs(tmp_path, monkeypatch):
    """docs/notebook.ipynb in a kernel of this venv's Python (a kernelspec written here, so
    nothing outside the venv is used), from the top of the checkout: about 4 s with the
    kernel cache warm, 45 s when every kernel it uses compiles first (2 cores)."""
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    for var in ("JUPYTER_RUNTIME_DIR", "JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR", "IPYTHONDIR"):
        monkeypatch.setenv(var, str(tmp_path / var.lower()))
    monkeypatch.setenv("JUPYTER_PLATFORM_DIRS", "1")
    spec = tmp_path / "kernels" / "texgraph-venv"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "texgraph venv", "language": "python"}))
    km = KernelManager(kernel_name="texgraph-venv",
                       kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(tmp_path /
                                                                               "kernels")]))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, km=km, timeout=300, allow_errors=False,
                            resources={"metadata": {"path": str(ROOT)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    data = [o.get("data", {}) for o in outputs]
    graphs = [d["text/html"] for d in data if "texgraph-graph" in d.get("text/html", "")]
    assert len(graphs) == 2 and "marble, frequency 8" in graphs[1]
    assert [im.size for im in images_in(graphs[1])] == [(192, 192)] + [(96, 96)] * 3
    bakes = [d["text/html"] for d in data if d.get("text/html", "").startswith(
        '<div class="texgraph-channels"')]
    assert len(bakes) == 1 and [im.size for im in images_in(bakes[0])] == [(128, 128)] * 3
    pngs = [d["image/png"] for d in data if "image/png" in d and "text/html" not in d]
    assert [Image.open(io.BytesIO(base64.b64decode(p))).size for p in pngs] == [(128, 128)]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "marble.glb" in text and "bytes" in text
