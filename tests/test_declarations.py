"""Facts about particular nodes live on their declarations, not in the core, the service or the
page (issue 12, part 1).

* The core's evaluation and validation (texgraph/core/engine.py, graph.py), the service
  (server/) and the web page name no node type and no node param: their string literals
  (collected with ``ast``, so comments and docstrings do not count; for the page, quoted
  identifiers) are checked against the names the registry declares, with a short list of
  words that are something else there (each with its reason).
* Each declaration field is in ``/api/nodes`` and does its job: ``advanced``, ``animates``
  (``NodeSpec.time_dependent`` derived from it, or a custom rule), ``file`` params (the
  service confines them whatever their name), ``limit`` and ``cost`` (the service's
  limits), ``differential_step``, and the ``expand`` hook of stack params with their
  ``entry`` fields (a stack of another node validates and evaluates without the core knowing
  it); ``register`` refuses declarations that would leave one of them silently unused.
* Behaviour is unchanged: every example bakes and renders bit-identically to the digests
  stored from the code before the refactoring (tools/example_digests.py).
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient

import texgraph
from server import Settings, create_app
from texgraph.core.context import grid_context
from texgraph.core.engine import Engine
from texgraph.core.errors import GraphError, Problem
from texgraph.core.schema import graph_json_schema
from texgraph.core.spec import (
    PARAM_KINDS,
    REGISTRY,
    SOCKETS,
    AnimatedBy,
    InputSpec,
    NodeSpec,
    OutputSpec,
    ParamSpec,
    register,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROOT = Path(__file__).resolve().parent.parent
CORE = [ROOT / "texgraph" / "core" / "engine.py", ROOT / "texgraph" / "core" / "graph.py",
        *sorted((ROOT / "server").rglob("*.py"))]
WEB = sorted((ROOT / "web").glob("*.js"))

# Words that are node or param names but mean something else in that file.
ALLOWED = {
    ("server/routers/_common.py", "time"): "the answer's time field (the request's time)",
    ("server/routers/render.py", "image"): "the render answer's image field",
    ("server/routers/nodes.py", "min"): "a channel's range in /api/nodes",
    ("server/routers/nodes.py", "max"): "a channel's range in /api/nodes",
    ("server/routers/examples.py", "marble"): "an example graph's name in the OpenAPI docs",
    ("web/controls.js", "input"): "the HTML element and input events",
    ("web/app.js", "input"): "the HTML element and input events",
    ("web/canvas.js", "input"): "litegraph's side a dragged link connects to",
    ("web/editor.js", "input"): "the HTML element (typing in a field)",
    ("web/search.js", "input"): "the HTML element and input events",
    ("web/controls.js", "gradient"): "the CSS class of a colour-ramp bar",
    ("web/scene.js", "direction"): "the scene light's direction field",
    ("web/scene.js", "input"): "input events of the scene controls",
    ("web/filecontrol.js", "input"): "the HTML element (text and file fields)",
    ("web/document.js", "input"): "input events of the JSON panel",
    ("server/routers/assets.py", "kind"): "an uploaded asset's kind (texture or mesh)",
}


def declared_names() -> set[str]:
    """Every node type, param name and stack entry field name in the registry."""
    names = set(REGISTRY)
    for spec in REGISTRY.values():
        for p in spec.params:
            names.add(p.name)
            names.update(f.name for f in p.entry)
    return names


def python_words(path: Path) -> set[str]:
    """The string constants of a module (f-string parts included), plus the part after
    ``params.`` / ``inputs.`` of a field path such as ``"params.octaves"``."""
    words = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            words.add(node.value)
            head, _, rest = node.value.partition(".")
            if head in ("params", "inputs") and rest:
                words.add(re.split(r"[.\[]", rest)[0])
    return words


def js_words(path: Path) -> set[str]:
    return {m.group(2) for m in re.finditer(r"""(["'`])([A-Za-z_]\w*)\1""", path.read_text())}


def test_core_service_and_page_name_no_node_and_no_node_param():
    names = declared_names()
    assert {"octaves", "step", "source", "layers", "mode", "speed", "image"} <= names
    found, used = [], set()
    for path, words, generic in ([(p, python_words(p), set(SOCKETS)) for p in CORE]
                                 + [(p, js_words(p), set(SOCKETS) | set(PARAM_KINDS))
                                    for p in WEB]):
        rel = path.relative_to(ROOT).as_posix()
        for word in sorted((words & names) - generic):
            if (rel, word) in ALLOWED:
                used.add((rel, word))
            else:
                found.append(f"{rel}: {word!r}")
    assert not found, "node or param names outside the declarations: " + ", ".join(found)
    assert used == set(ALLOWED), f"stale allowances: {set(ALLOWED) - used}"


def test_the_scan_sees_the_old_leaks(tmp_path):
    leaky = tmp_path / "leaky.py"
    leaky.write_text('"""A docstring naming octaves is fine."""\n'
                     'step = params.get("step", 0.0)  # so is a comment: layers\n'
                     'raise Limit(f"params.octaves", "params.layers[0].mask")\n')
    assert python_words(leaky) & declared_names() == {"step", "octaves", "layers"}
    page = tmp_path / "page.js"
    page.write_text('const ADVANCED = new Set(["scale_xyz", "rotation"]);\n')
    assert js_words(page) & declared_names() == {"scale_xyz", "rotation"}


# -------------------------------------------------------------------------- /api/nodes

@pytest.fixture(scope="module")
def described(tmp_path_factory) -> dict[str, dict]:
    ex = tmp_path_factory.mktemp("examples")
    with TestClient(base_url=LOOPBACK,
                    app=create_app(Settings(examples_dir=ex, warmup=False))) as c:
        return {n["type"]: n for n in c.get("/api/nodes").json()["nodes"]}


def _param(described, node, name):
    return next(p for p in described[node]["params"] if p["name"] == name)


def test_advanced_params_are_declared_and_described(described):
    advanced = {p["name"] for n in described.values() for p in n["params"] if p.get("advanced")}
    # the list the page used to keep for itself
    assert advanced == {"scale_xyz", "rotation", "offset", "antialias", "period", "direction",
                        "default_color", "default_alpha"}
    assert "advanced" not in _param(described, "fbm", "octaves")


def test_file_params_are_a_kind(described):
    files = {(t, p["name"]) for t, n in described.items() for p in n["params"]
             if p["kind"] == "file"}
    assert files == {("image", "source")}
    assert REGISTRY["image"].cache_token is not None
    schema = graph_json_schema()
    assert schema["$defs"]["ImageParams"]["properties"]["source"]["x-texgraph-kind"] == "file"


def test_limits_costs_and_differential_steps_are_described(described):
    for node in ("fbm", "turbulence", "ridged", "wood", "marble", "domain_warp"):
        assert _param(described, node, "octaves")["limit"] == "max_octaves"
        octaves = _param(described, node, "octaves")["default"]
        assert described[node]["cost"] == max(1.0, octaves)
    assert described["checker"]["cost"] == 1.0
    h2n = described["height_to_normal"]
    assert h2n["differential_inputs"] == ["height"] and h2n["differential_step"] == "step"
    assert "differential_inputs" not in described["fbm"]


def test_stack_entries_are_described(described):
    entry = _param(described, "layers", "layers")["entry"]
    assert [f["name"] for f in entry["inputs"]] == ["input", "mask"]
    assert [f["type"] for f in entry["inputs"]] == ["color", "float"]
    assert entry["inputs"][0]["default"] is None  # required
    mode = next(f for f in entry["params"] if f["name"] == "mode")
    assert mode["choices"] == _param(described, "blend", "mode")["choices"]


def test_animating_params_are_described_and_time_dependence_follows(described):
    animating = {(t, p["name"]) for t, n in described.items() for p in n["params"]
                 if p.get("animates")}
    assert animating == {(t, "speed") for t in ("perlin", "fbm", "turbulence", "ridged",
                                                "wood", "marble", "domain_warp", "time")}
    assert all(n["time_dependent"] == "animates" for n in described.values())
    assert all(isinstance(s.time_dependent, AnimatedBy) for s in REGISTRY.values())


def _satisfying(spec: NodeSpec, p: ParamSpec) -> dict:
    """Default params changed so that p's active_if holds."""
    params = {q.name: q.default for q in spec.params}
    for other, op, value in p.active_if:
        if op == "==":
            params[other] = value
        elif op == "in":
            params[other] = value[0]
    return params


@pytest.mark.parametrize("node", sorted(t for t, s in REGISTRY.items()
                                        if any(p.animates for p in s.params)))
def test_an_animating_param_makes_the_node_change_with_time(node):
    spec = REGISTRY[node]
    for p in (p for p in spec.params if p.animates):
        for value, moves in ((0.5, True), (0.0, False)):
            params = {**_satisfying(spec, p), p.name: value}
            assert spec.time_dependent(params) is moves
            g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": node, "params": params}},
                               "outputs": {}})
            a, _ = Engine().evaluate_node(g, "n", grid_context(32, 32, 0.0))
            b, _ = Engine().evaluate_node(g, "n", grid_context(32, 32, 0.75))
            same = all(np.array_equal(a[k], b[k]) for k in a)
            assert same is not moves, (node, p.name, value)


# ------------------------------------------------------- declarations the core only reads

def _temp(spec: NodeSpec):
    """Register ``spec`` for one test (unregistered by the caller's finally)."""
    register(spec)
    return spec.type


def _file_token(params):
    return params["picture"]


def _weighted(ctx, inputs, params):
    out = np.zeros(ctx.n, np.float32)
    for k, tap in enumerate(params["taps"]):
        out += tap["weight"] * inputs[f"taps[{k}].src"]
    return {"value": out}


def _expand_taps(node_id, params, resolve, problems):
    """A stack of (src, weight) taps: a structured param the core has never heard of."""
    taps, refs = [], {}
    for k, tap in enumerate(params.get("taps", [])):
        if not isinstance(tap, dict) or "src" not in tap:
            problems.append(Problem(node_id, f"params.taps[{k}]", "a tap needs a src"))
            continue
        r = resolve(tap["src"], "float", f"params.taps[{k}].src")
        if r is not None:
            refs[f"taps[{k}].src"] = (r, "float")
        taps.append({"weight": float(tap.get("weight", 1.0))})
    return dict(params, taps=taps), refs


TAP = (InputSpec(name="src", socket="float", default=None, doc="tap source"),
       ParamSpec(name="weight", kind="float", default=1.0, doc="tap weight"))


def _decl_node(name: str) -> NodeSpec:
    """A node whose file param, limited param, cost, stack and time rule have names nothing
    else uses."""
    return NodeSpec(
        type=name, doc="test", category="test", inputs=(),
        outputs=(OutputSpec(name="value", socket="float", doc="v"),),
        params=(ParamSpec(name="picture", kind="file", default="", doc="a file"),
                ParamSpec(name="depth", kind="float", default=0.0, doc="levels", min=0.0,
                          max=100.0, unit="levels", limit="max_octaves"),
                ParamSpec(name="taps", kind="stack", default=[], doc="taps", entry=TAP)),
        fn=_weighted, cost=lambda params: 1.0 + 1000.0 * params["depth"],
        cache_token=_file_token, expand=_expand_taps,
        time_dependent=lambda params: params["depth"] > 50.0)


def test_a_stack_of_another_node_validates_and_evaluates():
    name = _temp(_decl_node("_test_taps"))
    try:
        g = texgraph.load({"texgraph": 1, "nodes": {
            "u": {"type": "uv"},
            "n": {"type": name, "params": {"taps": [{"src": "u.u", "weight": 2.0},
                                                    {"src": 0.25, "weight": -1.0}]}}},
            "outputs": {"height": "n"}})
        assert g.nodes["n"].sockets == {"taps[0].src": "float", "taps[1].src": "float"}
        out = texgraph.bake(g, 4, 1, engine=Engine())["height"][0]
        np.testing.assert_allclose(out, 2 * (np.arange(4) + 0.5) / 4 - 0.25, rtol=1e-6)
        with pytest.raises(GraphError) as e:
            texgraph.load({"texgraph": 1, "nodes": {"n": {"type": name, "params": {
                "taps": [{"weight": 1.0}, {"src": "nope"}]}}}, "outputs": {}})
        assert {p.field for p in e.value.problems} == {"params.taps[0]", "params.taps[1].src"}
        assert REGISTRY[name].describe()["time_dependent"] == "custom"
        assert REGISTRY[name].describe()["cost"] == 1.0
    finally:
        del REGISTRY[name]


def test_a_custom_time_rule_is_what_the_engine_caches_by():
    name = _temp(_decl_node("_test_clock"))
    try:
        eng = Engine()
        for depth, hit in ((0.0, True), (60.0, False)):
            g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": name, "params": {
                "depth": depth}}}, "outputs": {"height": "n"}})
            eng.evaluate(g, grid_context(4, 4, 0.0))
            _, stats = eng.evaluate(g, grid_context(4, 4, 1.0))
            assert (stats.nodes_cached == 1) is hit  # a time-dependent node is re-evaluated
    finally:
        del REGISTRY[name]


@pytest.fixture()
def decl_client(tmp_path):
    name = _temp(_decl_node("_test_service"))
    settings = Settings(examples_dir=tmp_path, warmup=False, max_octaves=8, max_work=10**5)
    try:
        with TestClient(base_url=LOOPBACK,
                        app=create_app(settings), raise_server_exceptions=False) as c:
            yield c, name
    finally:
        del REGISTRY[name]


def _bake(client, name, **params):
    graph = {"texgraph": 1, "nodes": {"n": {"type": name, "params": params}},
             "outputs": {"height": "n"}}
    r = client.post("/api/bake", json={"graph": graph, "width": 8, "height": 8})
    return r.status_code, (r.json().get("problems") or [{}])[0]


def test_the_service_reads_file_params_limits_and_costs_from_declarations(decl_client):
    client, name = decl_client
    assert _bake(client, name)[0] == 200
    status, p = _bake(client, name, picture="../secret.png")  # a file param of any name
    assert (status, p["node"], p["field"]) == (422, "n", "params.picture")
    assert "texture folder" in p["message"]
    status, p = _bake(client, name, depth=9.0)  # its declared limit, its unit
    assert (status, p["node"], p["field"]) == (422, "n", "params.depth")
    assert p["message"] == "9 levels exceed the limit max_octaves = 8"
    status, p = _bake(client, name, depth=2.0)  # cost 2001 x 64 samples > max_work 1e5
    assert (status, p["field"]) == (422, "work") and "max_work" in p["message"]


def test_a_limit_that_is_no_setting_stops_the_service(tmp_path):
    bad = NodeSpec(type="_test_bad_limit", doc="test", category="test", inputs=(),
                   outputs=(OutputSpec(name="v", socket="float", doc="v"),),
                   params=(ParamSpec(name="n", kind="int", default=1, doc="n",
                                     limit="max_bananas"),),
                   fn=lambda ctx, inputs, params: {"v": np.zeros(ctx.n, np.float32)})
    register(bad)
    try:
        with pytest.raises(ValueError, match="'_test_bad_limit'.*'n'.*max_bananas"):
            create_app(Settings(examples_dir=tmp_path, warmup=False))
    finally:
        del REGISTRY[bad.type]


def _spec(**kw) -> NodeSpec:
    base = dict(type="_test_refused", doc="test", category="test",
                inputs=(InputSpec(name="h", socket="float", default=0.0, doc="h"),),
                outputs=(OutputSpec(name="v", socket="float", doc="v"),), params=(),
                fn=lambda ctx, inputs, params: {})
    return NodeSpec(**{**base, **kw})


@pytest.mark.parametrize("kw, words", [
    (dict(params=(ParamSpec(name="f", kind="file", default="", doc="f"),)), "cache_token"),
    (dict(params=(ParamSpec(name="s", kind="stack", default=[], doc="s", entry=TAP),)),
     "expand"),
    (dict(expand=_expand_taps), "expand"),
    (dict(differential_inputs=("h",), differential_step="nope"), "differential_step"),
    (dict(differential_step="k", params=(ParamSpec(name="k", kind="float", default=0.0,
                                                   doc="k"),)), "differential_step"),
])
def test_register_refuses_a_declaration_that_would_do_nothing(kw, words):
    with pytest.raises(ValueError, match=words):
        register(_spec(**kw))
    assert "_test_refused" not in REGISTRY


@pytest.mark.parametrize("kw", [
    dict(kind="enum", default="a", choices=("a",), animates=True),
    dict(kind="string", default="", limit="max_octaves"),
    dict(kind="float", default=0.0, limit="not a name"),
    dict(kind="stack", default=[]),
    dict(kind="float", default=0.0, entry=TAP),
])
def test_param_declarations_are_checked(kw):
    with pytest.raises(ValueError):
        ParamSpec(name="x", doc="x", **kw)


def test_the_page_reads_the_declarations():
    controls = (ROOT / "web" / "controls.js").read_text()
    app = (ROOT / "web" / "app.js").read_text()
    assert "p.advanced" in controls and "p.entry" in controls and '"file"' in controls
    assert "p.animates" in app and 'spec.time_dependent === "custom"' in app
    assert "ADVANCED" not in controls and "speed|" not in app and "blendModes" not in app


# ------------------------------------------------------------------------ bit-identical

def test_examples_bake_and_render_bit_identically_to_the_stored_digests():
    import importlib.util

    path = ROOT / "tools" / "example_digests.py"
    spec = importlib.util.spec_from_file_location("example_digests", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    stored = json.loads(tool.DIGESTS.read_text())
    now = tool.compute()
    assert set(now) == set(stored) == {p.stem for p in (ROOT / "examples").glob("*.json")}
    for name in stored:
        assert now[name] == stored[name], name
