"""Plugins (issue 12, part 2): a node type from outside the package, without editing texgraph.

The plugin is tests/data/plugin_example: the distribution ``texgraph-ripples``, its module
``texgraph_ripples`` (one node type, ``ripples``, with a numba kernel, ranged params, a
limit, a cost, an animating and an advanced param) and an entry point in the group
``texgraph.nodes``. It is really installed: pip builds it from its pyproject.toml (offline,
``--no-build-isolation``) into a throwaway folder (``--target``), which the tests put on
``sys.path`` (importlib.metadata discovers the distribution from its dist-info) or on
``PYTHONPATH`` for subprocesses. Beside it, faulty plugins, installed as dist-info folders
with an ``entry_points.txt``: one raising on import, one registering a node of its own and
then a built-in type name, one with a malformed declaration, and (for the service) one whose
param declares a limit that is no service setting.

Each point of the issue is checked: the registry, ``texgraph nodes --json``, the schema,
``/api/nodes``, the docs generator (docs/nodes.md stays built-ins only), bakes and renders
against an independent NumPy formula, the cache, validation naming node and param, the
service's limits (the declared limit and cost), faulty plugins reported by name while the
service starts and serves, and ``TEXGRAPH_PLUGINS=0``.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import re
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import httpx
import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

import texgraph
from server import Settings, create_app
from server.process import ServerProcess
from texgraph import plugins
from texgraph.core.context import grid_context
from texgraph.core.engine import Engine
from texgraph.core.errors import GraphError
from texgraph.core.spec import REGISTRY

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "tests" / "data" / "plugin_example"
pytestmark = pytest.mark.xdist_group("plugins")

FAULTY = {  # entry point name -> (module, source)
    "broken": ("plug_broken", "import math\n\nraise RuntimeError('the broken plugin breaks')\n"),
    "clash": ("plug_clash", """\
import numpy as np

from texgraph import NodeSpec, OutputSpec, register_node


def _zero(ctx, inputs, params):
    return {"v": np.zeros(ctx.n, np.float32)}


for name in ("clash_own", "perlin"):  # its own node, then a built-in type name
    register_node(NodeSpec(type=name, doc="clash", category="test", inputs=(),
                           outputs=(OutputSpec(name="v", socket="float", doc="v"),),
                           params=(), fn=_zero))
"""),
    "malformed": ("plug_malformed", """\
from texgraph import NodeSpec, OutputSpec, ParamSpec, register_node

register_node(NodeSpec(
    type="malformed_node", doc="malformed", category="test", inputs=(),
    outputs=(OutputSpec(name="v", socket="float", doc="v"),),
    params=(ParamSpec(name="a", kind="float", default=1.0, doc="a",
                      active_if=(("missing", "==", 1),)),),
    fn=lambda ctx, inputs, params: {}))
"""),
}
UNLIMITED = ("plug_unlimited", """\
import numpy as np

from texgraph import NodeSpec, OutputSpec, ParamSpec, register_node

register_node(NodeSpec(
    type="unlimited_node", doc="unlimited", category="test", inputs=(),
    outputs=(OutputSpec(name="v", socket="float", doc="v"),),
    params=(ParamSpec(name="n", kind="int", default=1, doc="n", limit="max_bananas"),),
    fn=lambda ctx, inputs, params: {"v": np.zeros(ctx.n, np.float32)}))
""")


def distribution(site: Path, name: str, module: str, source: str) -> Path:
    """Install a one-module distribution ``plug-<name>`` by hand: the module and a dist-info
    folder whose entry_points.txt names it in the group texgraph.nodes."""
    site.mkdir(parents=True, exist_ok=True)
    (site / f"{module}.py").write_text(source)
    info = site / f"plug_{name}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: plug-{name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{plugins.GROUP}]\n{name} = {module}\n")
    return site


@pytest.fixture(scope="module")
def sites(tmp_path_factory) -> dict[str, Path]:
    """``good``: the example plugin pip-installed; ``faulty``: the broken, clashing and
    malformed ones; ``unlimited``: the one declaring a limit that is no service setting."""
    tmp = tmp_path_factory.mktemp("plugins")
    src = tmp / "src"  # a copy: building writes build/ and *.egg-info next to the sources
    shutil.copytree(EXAMPLE, src)
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--no-index", "-q", "--target", str(tmp / "good"), str(src)],
                   check=True, capture_output=True, timeout=600)
    for name, (module, source) in FAULTY.items():
        distribution(tmp / "faulty", name, module, source)
    distribution(tmp / "unlimited", "unlimited", *UNLIMITED)
    return {"good": tmp / "good", "faulty": tmp / "faulty", "unlimited": tmp / "unlimited"}


def _clear_registry_caches() -> None:
    from server.routers.nodes import node_list
    from texgraph.core import schema

    for f in (node_list, schema.node_models, schema.graph_model, schema.graph_json_schema):
        f.cache_clear()


@contextlib.contextmanager
def installed(*folders: Path):
    """The distributions in ``folders`` on sys.path and loaded (``plugins.load()``, as
    texgraph does on first import); yields the warnings logged. Afterwards the registry,
    the plugin records, sys.path and sys.modules are as before."""
    state = (dict(REGISTRY), dict(plugins._records), dict(plugins._origins),
             dict(plugins._modules), set(sys.modules))
    logged: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: logged.append(record.getMessage())  # type: ignore[method-assign]
    plugins.log.addHandler(handler)
    sys.path[:0] = [str(f) for f in folders]
    try:
        plugins.load()
        _clear_registry_caches()
        yield logged
    finally:
        plugins.log.removeHandler(handler)
        del sys.path[:len(folders)]
        for name in set(sys.modules) - state[4]:
            if name.startswith(("plug_", "texgraph_ripples")):
                del sys.modules[name]
        for target, saved in zip((REGISTRY, plugins._records, plugins._origins,
                                  plugins._modules), state[:4], strict=True):
            target.clear()
            target.update(saved)
        _clear_registry_caches()


@pytest.fixture(scope="module")
def loaded(sites):
    with installed(sites["good"], sites["faulty"]) as logged:
        yield logged


def ripples(x, y, t=0.0, frequency=8.0, harmonics=3, decay=0.5, speed=0.0, center=(0.5, 0.5)):
    """The ripples pattern, from its formula (texgraph_ripples' docstring), in NumPy."""
    r = np.hypot(np.asarray(x, np.float64) - center[0], np.asarray(y, np.float64) - center[1])
    w = decay ** np.arange(harmonics)
    k = np.arange(1, harmonics + 1)
    s = (w * np.cos(2 * np.pi * k * (frequency * r[..., None] - speed * t))).sum(-1)
    return 0.5 + 0.5 * s / w.sum()


def graph(**params) -> dict:
    return {"texgraph": 1, "nodes": {"r": {"type": "ripples", "params": params}},
            "outputs": {"height": "r"}}


def grid_uv(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """u, v of a bake's pixels (texgraph.core.context: v points up, row 0 is the top)."""
    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(height) + 0.5) / height
    return np.meshgrid(u, v)


# ------------------------------------------------------------------------ discovery, API

def test_the_installed_distribution_is_discovered_and_its_node_registered(loaded, sites):
    dist = metadata.distribution("texgraph-ripples")
    assert [(e.name, e.value) for e in dist.entry_points.select(group=plugins.GROUP)] == \
        [("ripples", "texgraph_ripples")]
    import texgraph_ripples

    assert Path(texgraph_ripples.__file__).parent == sites["good"]  # the installed copy
    ok = {p.name: p for p in plugins.loaded()}["ripples"]
    assert (ok.module, ok.distribution, ok.nodes) == ("texgraph_ripples",
                                                      "texgraph-ripples 0.1.0", ["ripples"])
    assert REGISTRY["ripples"].fn is texgraph_ripples.ripples
    assert plugins.origin("ripples") == "ripples" and plugins.origin("perlin") is None
    assert "plugin 'ripples' (module texgraph_ripples, texgraph-ripples 0.1.0): ripples" \
        in plugins.lines()


def test_the_public_declaration_api(loaded):
    from texgraph import InputSpec, NodeSpec, OutputSpec, ParamSpec, register_node
    from texgraph.core import spec

    assert (NodeSpec, InputSpec, OutputSpec, ParamSpec) == (
        spec.NodeSpec, spec.InputSpec, spec.OutputSpec, spec.ParamSpec)
    assert {"NodeSpec", "InputSpec", "OutputSpec", "ParamSpec", "register_node"} <= \
        set(texgraph.__all__)
    again = REGISTRY["ripples"]
    with pytest.raises(ValueError, match=r"'ripples' is already registered \(by the plugin "
                                         r"'ripples'\)"):
        register_node(again)
    with pytest.raises(ValueError, match=r"'perlin' is already registered \(built in\)"):
        register_node(REGISTRY["perlin"])


def test_faulty_plugins_are_reported_by_name_and_leave_nothing_behind(loaded):
    failed = {p.name: p for p in plugins.failures()}
    assert set(failed) == {"broken", "clash", "malformed"}
    assert failed["broken"].module == "plug_broken"
    assert failed["broken"].error == "RuntimeError: the broken plugin breaks"
    assert failed["clash"].error == ("ValueError: node type 'perlin' is already registered "
                                     "(built in)")
    assert "malformed_node" in failed["malformed"].error and "missing" in \
        failed["malformed"].error
    assert failed["clash"].distribution == "plug-clash 0.1"
    # a plugin loads whole or not at all; the built-in it clashed with is untouched
    assert "clash_own" not in REGISTRY and "malformed_node" not in REGISTRY
    assert REGISTRY["perlin"].fn.__module__.startswith("texgraph.")
    assert plugins.origin("perlin") is None
    for name, p in failed.items():  # logged as warnings and in the human lines
        line = f"plugin {name!r} (module {p.module}, plug-{name} 0.1) failed: {p.error}"
        assert line in loaded and line in plugins.lines()
        if name == "clash":  # the example docs/plugins.md shows
            assert f"`{line}`" in (ROOT / "docs" / "plugins.md").read_text()
    assert plugins.report()["failed"] == [p.describe() for p in failed.values()]


def test_TEXGRAPH_PLUGINS_0_disables_loading(loaded, tmp_path, monkeypatch):
    monkeypatch.setenv("TEXGRAPH_PLUGINS", "0")
    assert not plugins.enabled()
    assert plugins.lines() == ["plugins: disabled (TEXGRAPH_PLUGINS=0)"]
    later = distribution(tmp_path, "later", "plug_later", FAULTY["broken"][1])
    with installed(later) as logged:
        assert logged == [] and "later" not in {p.name for p in plugins.plugins()}
    monkeypatch.setenv("TEXGRAPH_PLUGINS", "1")
    assert plugins.enabled()


# --------------------------------------------------------------- evaluation and the cache

def test_a_bake_matches_the_formula(loaded):
    params = dict(frequency=5.0, harmonics=4, decay=0.7, center=(0.3, 0.6, 0.0))
    height = texgraph.bake(graph(**params), 24, 16, engine=Engine())["height"]
    u, v = grid_uv(24, 16)
    want = ripples(u, v, frequency=5.0, harmonics=4, decay=0.7, center=(0.3, 0.6))
    np.testing.assert_allclose(height, want, rtol=1e-5, atol=1e-6)
    assert height.std() > 0.1


def test_evaluations_are_cached_and_speed_animates(loaded):
    eng = Engine()
    static = texgraph.load(graph(frequency=3.0))
    eng.evaluate(static, grid_context(8, 8, 0.0))
    _, stats = eng.evaluate(static, grid_context(8, 8, 0.0))
    assert (stats.nodes_evaluated, stats.nodes_cached) == (0, 1)
    _, stats = eng.evaluate(static, grid_context(8, 8, 2.0))  # speed 0: time-independent
    assert (stats.nodes_evaluated, stats.nodes_cached) == (0, 1)
    moving = texgraph.load(graph(frequency=3.0, speed=2.0))
    assert REGISTRY["ripples"].time_dependent(moving.nodes["r"].params)
    out, stats = eng.evaluate(moving, grid_context(8, 8, 0.25))
    assert stats.nodes_evaluated == 1
    u, v = grid_uv(8, 8)
    np.testing.assert_allclose(out["height"], ripples(u, v, 0.25, 3.0, speed=2.0).ravel(),
                               rtol=1e-5, atol=1e-6)
    _, stats = eng.evaluate(moving, grid_context(8, 8, 0.5))
    assert stats.nodes_evaluated == 1
    _, stats = eng.evaluate(moving, grid_context(8, 8, 0.5))
    assert stats.nodes_cached == 1


class RecordingEngine(Engine):
    """An engine that keeps each evaluation's context and channels."""

    def __init__(self):
        super().__init__()
        self.calls = []

    def evaluate(self, graph, ctx, channels=None):
        out, stats = super().evaluate(graph, ctx, channels)
        self.calls.append((ctx, out))
        return out, stats


def test_a_render_evaluates_the_plugin_on_the_surface(loaded):
    g = {"texgraph": 1, "nodes": {"r": {"type": "ripples", "params": {"frequency": 2.0}}},
         "outputs": {"diffuse": "r", "specular": 0.0}}
    eng = RecordingEngine()
    image = texgraph.render(g, width=32, height=32, engine=eng)
    assert image.shape == (32, 32, 4) and image[..., 3].max() == 1.0
    points = 0
    for ctx, out in eng.calls:
        if "diffuse" in out and ctx.n:
            want = ripples(ctx.p[:, 0], ctx.p[:, 1], frequency=2.0)
            np.testing.assert_allclose(out["diffuse"], np.repeat(want[:, None], 3, 1),
                                       rtol=1e-5, atol=1e-6)
            points += ctx.n
    assert points > 300  # the visible sphere's points
    other = texgraph.render({**g, "nodes": {"r": {"type": "ripples",
                                                  "params": {"frequency": 6.0}}}},
                            width=32, height=32, engine=eng)
    assert np.abs(other - image).max() > 0.05


# ------------------------------------------------------------------ validation and schema

def test_out_of_range_params_are_refused_naming_node_and_param(loaded):
    for param, value, words in (("frequency", 2000.0, "1000"), ("harmonics", 0, "1"),
                                ("decay", 1.5, "1")):
        with pytest.raises(GraphError) as e:
            texgraph.load(graph(**{param: value}))
        (p,) = e.value.problems
        assert (p.node, p.field) == ("r", f"params.{param}") and words in p.message
    g = texgraph.load(graph(harmonics=1, decay=0.9))  # active_if: decay has no effect
    assert [(w.node, w.field) for w in g.warnings] == [("r", "params.decay")]


def test_the_schema_has_the_plugin_node(loaded):
    import jsonschema

    from texgraph.core.schema import graph_json_schema

    schema = graph_json_schema()
    params = schema["$defs"]["RipplesParams"]["properties"]
    assert params["frequency"]["maximum"] == 1000.0 and params["harmonics"]["minimum"] == 1
    jsonschema.validate(graph(frequency=3.0), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(graph(frequency=3000.0), schema)


def test_the_docs_generator_documents_plugin_nodes_on_request(loaded):
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import gen_docs
    finally:
        sys.path.remove(str(ROOT / "tools"))
    builtin = gen_docs.node_reference()
    assert builtin == (ROOT / "docs" / "nodes.md").read_text()  # stable with plugins installed
    assert "ripples" not in builtin
    full = gen_docs.node_reference(True)
    assert "## ripples" in full and "## perlin" in full
    assert "*From the plugin `ripples` (texgraph-ripples 0.1.0).*" in full
    assert "The service caps it at `max_octaves`." in full and "Only when harmonics > 1." in full
    only = gen_docs.node_reference({"ripples"})
    assert "## ripples" in only and "## perlin" not in only
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert gen_docs.main(["--plugins", "ripples"]) == 0
    assert out.getvalue() == only


def test_docs_plugins_md_shows_the_example_plugin_verbatim():
    text = (ROOT / "docs" / "plugins.md").read_text()
    blocks = re.findall(r"```(\w+)\n(.*?)```", text, re.S)
    assert ("toml", (EXAMPLE / "pyproject.toml").read_text()) in blocks
    assert ("python", (EXAMPLE / "texgraph_ripples.py").read_text()) in blocks
    assert "TEXGRAPH_PLUGINS=0" in text and '[project.entry-points."texgraph.nodes"]' in text
    # what adding the node took: these two files, none of texgraph's
    assert {p.name for p in EXAMPLE.iterdir() if p.name != "__pycache__"} == \
        {"pyproject.toml", "texgraph_ripples.py"}


def test_the_warm_up_covers_the_plugin_node(loaded):
    from texgraph.warmup import node_jobs

    labels = {j.label for j in node_jobs(images=[])}
    assert {"ripples defaults", "ripples defaults animated"} <= labels


# ------------------------------------------------------------------------ the service

@pytest.fixture(scope="module")
def client(loaded, tmp_path_factory):
    settings = Settings(examples_dir=tmp_path_factory.mktemp("examples"), warmup=False,
                        max_octaves=8, max_work=20_000)
    with TestClient(base_url=LOOPBACK,
                    app=create_app(settings), raise_server_exceptions=False) as c:
        yield c


def _bake(client, width=8, height=8, **params):
    return client.post("/api/bake", json={"graph": graph(**params), "width": width,
                                          "height": height, "format": "npy"})


def test_the_service_lists_and_describes_the_plugin_node(client):
    nodes = {n["type"]: n for n in client.get("/api/nodes").json()["nodes"]}
    assert not {"clash_own", "malformed_node"} & set(nodes)
    d = nodes["ripples"]
    assert (d["category"], d["cost"], d["time_dependent"]) == ("pattern", 3.0, "animates")
    params = {p["name"]: p for p in d["params"]}
    assert params["harmonics"]["limit"] == "max_octaves"
    assert params["speed"]["animates"] is True and params["center"]["advanced"] is True
    assert params["decay"]["active_if"] and params["frequency"]["max"] == 1000.0
    assert "RipplesNode" in client.get("/api/schema").json()["$defs"]


def test_the_service_bakes_and_renders_the_plugin_node(client):
    r = _bake(client, 16, 8, frequency=4.0, harmonics=2)
    assert r.status_code == 200, r.text
    u, v = grid_uv(16, 8)
    np.testing.assert_allclose(np.load(io.BytesIO(r.content)),
                               ripples(u, v, frequency=4.0, harmonics=2), rtol=1e-5,
                               atol=1e-6)
    r = client.post("/api/render", json={"graph": graph(), "width": 16, "height": 16})
    assert r.status_code == 200 and r.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_service_validates_and_limits_the_plugin_node(client):
    r = _bake(client, frequency=2000.0)
    p = r.json()["problems"][0]
    assert (r.status_code, p["node"], p["field"]) == (422, "r", "params.frequency")
    r = _bake(client, harmonics=9)  # its declared limit, in its unit
    p = r.json()["problems"][0]
    assert (r.status_code, p["node"], p["field"]) == (422, "r", "params.harmonics")
    assert p["message"] == "9 harmonics exceed the limit max_octaves = 8"
    assert _bake(client, 64, 64, harmonics=4).status_code == 200  # 4096 x 4 <= 20000
    r = _bake(client, 64, 64, harmonics=8)  # its cost: 4096 samples x 8 > max_work
    p = r.json()["problems"][0]
    assert (r.status_code, p["field"]) == (422, "work")
    assert p["message"].startswith("estimated work 32768 ") and "max_work = 20000" in \
        p["message"]


def test_health_reports_the_plugins(client):
    report = client.get("/api/health").json()["plugins"]
    assert report["enabled"] is True
    assert [(p["name"], p["nodes"]) for p in report["loaded"]] == [("ripples", ["ripples"])]
    assert {p["name"]: p["module"] for p in report["failed"]} == {
        "broken": "plug_broken", "clash": "plug_clash", "malformed": "plug_malformed"}


def test_a_limit_that_is_no_setting_withdraws_the_plugin_not_the_service(loaded, sites,
                                                                           tmp_path):
    with installed(sites["unlimited"]):
        assert plugins.origin("unlimited_node") == "unlimited"
        with TestClient(base_url=LOOPBACK,
                        app=create_app(Settings(examples_dir=tmp_path, warmup=False))) as c:
            types = {n["type"] for n in c.get("/api/nodes").json()["nodes"]}
            failed = {p["name"]: p for p in c.get("/api/health").json()["plugins"]["failed"]}
            ok = c.post("/api/bake", json={"graph": graph(), "width": 4, "height": 4})
        assert "unlimited_node" not in types and "ripples" in types and ok.status_code == 200
        assert failed["unlimited"]["error"] == (
            "node type 'unlimited_node': param 'n' declares the limit 'max_bananas', which "
            "is not a service limit")
    assert "unlimited" not in {p.name for p in plugins.plugins()}  # restored


# --------------------------------------------------------------- the CLI and `serve`

def _env(sites, *names, **extra) -> dict[str, str]:
    path = os.pathsep.join([str(ROOT), *(str(sites[n]) for n in names)])
    return {**os.environ, "PYTHONPATH": path, **extra}


def _cli(env, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "texgraph.cli", *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_the_cli_lists_the_plugin_node_and_reports_the_faulty_ones(sites, tmp_path):
    env = _env(sites, "good", "faulty")
    r = _cli(env, "nodes", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    types = {n["type"] for n in summary["nodes"]}
    assert "ripples" in types and "perlin" in types and "clash_own" not in types
    assert {p["name"] for p in summary["plugins"]["failed"]} == set(FAULTY)
    assert "RuntimeError: the broken plugin breaks" in r.stderr  # the logged warning
    r = _cli(env, "nodes")
    assert "ripples [pattern, plugin ripples]: Concentric rings" in r.stdout
    assert "plugin 'broken' (module plug_broken, plug-broken 0.1) failed: RuntimeError: " \
           "the broken plugin breaks" in r.stdout
    r = _cli(env, "--version")
    assert r.returncode == 0 and r.stdout.startswith("texgraph ")
    assert "plugin 'ripples' (module texgraph_ripples, texgraph-ripples 0.1.0): ripples" in \
        r.stdout and "plugin 'clash'" in r.stdout
    assert "RipplesNode" in _cli(env, "schema").stdout
    (tmp_path / "g.json").write_text(json.dumps(graph(frequency=4.0)))
    r = _cli(env, "bake", str(tmp_path / "g.json"), "--size", "8", "--npy", "--out",
             str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    u, v = grid_uv(8, 8)
    np.testing.assert_allclose(np.load(tmp_path / "out" / "height.npy"),
                               ripples(u, v, frequency=4.0), rtol=1e-5, atol=1e-6)


def test_a_plugin_imported_before_texgraph_is_still_attributed(sites):
    code = ("import texgraph_ripples\nfrom texgraph import plugins\n"
            "print(plugins.origin('ripples'), plugins.report()['loaded'][0]['nodes'])")
    r = subprocess.run([sys.executable, "-c", code], env=_env(sites, "good"), cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.stdout.split() == ["ripples", "['ripples']"], r.stderr


def test_TEXGRAPH_PLUGINS_0_in_the_cli(sites):
    r = _cli(_env(sites, "good", "faulty", TEXGRAPH_PLUGINS="0"), "nodes", "--json")
    summary = json.loads(r.stdout)
    assert "ripples" not in {n["type"] for n in summary["nodes"]}
    assert summary["plugins"] == {"enabled": False, "loaded": [], "failed": []}
    assert "broken" not in r.stderr


def test_serve_reports_faulty_plugins_at_start_up_and_serves(sites, tmp_path):
    env = _env(sites, "good", "faulty", "unlimited", TEXGRAPH_WARMUP="0")
    server = ServerProcess(cli=True, env=env, log=tmp_path / "serve.log")
    try:
        server.wait_ready(warm=False)
        report = httpx.get(server.url + "/api/health").json()["plugins"]
        assert {p["name"] for p in report["failed"]} == {*FAULTY, "unlimited"}
        assert [p["name"] for p in report["loaded"]] == ["ripples"]
        r = httpx.post(server.url + "/api/bake", json={"graph": graph(), "width": 8,
                                                       "height": 8}, timeout=600)
        assert r.status_code == 200, r.text
        marble = httpx.get(server.url + "/api/examples/marble").json()
        r = httpx.post(server.url + "/api/render", json={"graph": marble, "width": 8,
                                                         "height": 8}, timeout=600)
        assert r.status_code == 200
    finally:
        server.stop()
    log = (tmp_path / "serve.log").read_text()
    assert "plugin 'ripples' (module texgraph_ripples, texgraph-ripples 0.1.0): ripples" in log
    for name in (*FAULTY, "unlimited"):
        assert f"plugin {name!r} (module plug_{name}, plug-{name} 0.1) failed: " in log
