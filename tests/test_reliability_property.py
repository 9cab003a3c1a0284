"""Bad input, generated: random valid DAGs evaluate; random invalid requests are refused.

* Valid DAGs are drawn from the node registry itself (texgraph.core.spec.REGISTRY): random node
  types, every param drawn inside its declared range/choices, inputs linked to earlier nodes
  only where ``texgraph.core.graph.convertible`` allows the socket conversion (or given a literal),
  layer stacks and colour-ramp stops built as declared, image nodes fed a random embedded PNG.
  Each one must bake and render with finite values only, and evaluating it again with a fresh
  engine (and again from the cache) must give bit-identical arrays.
* Invalid requests (bad types, missing fields, cycles, huge numbers, NaN, unicode ids, deep
  nesting, duplicate keys, truncated JSON, wrong link types...) go through the FastAPI app
  (TestClient on server.main.create_app with small test limits). Each generator also says
  what the answer must be: the status class, and a fragment that names the problem (the
  offending node id / field / the word for the problem). A 500 is always a failure.
* A free-form fuzz of arbitrary JSON values as graph bodies: never a 500, and every 4xx
  carries at least one problem.
* The corpus tests/data/bad/ (one file per nasty input, expectations in expected.json) runs
  through the API; refusals marked ``before_work`` must not reach the work pool.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import LOOPBACK
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from server import Settings, create_app
from texgraph import api
from texgraph.core.channels import CHANNELS
from texgraph.core.engine import Engine
from texgraph.core.graph import ID_PATTERN, convertible
from texgraph.core.spec import REGISTRY
from texgraph.images.imageio import encode_data_uri
from texgraph.kernels.blend import BLEND_MODES

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning",
                                        "ignore::RuntimeWarning")

ROOT = Path(__file__).resolve().parent.parent
BAD = ROOT / "tests" / "data" / "bad"
TYPES = sorted(REGISTRY)
SIDE = 6  # bake / render size of the generated graphs (small: the property is about values)
HYP = dict(deadline=None, database=None, derandomize=True,
           suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                  HealthCheck.filter_too_much])


# -- valid graphs from the registry ------------------------------------------------------
def _number(lo: float | None, hi: float | None, integer: bool = False):
    lo = -1e6 if lo is None else lo
    hi = 1e6 if hi is None else hi
    if integer:
        return st.integers(int(math.ceil(lo)), int(math.floor(hi)))
    # hypothesis' floats() already favours the bounds; add moderate values explicitly so
    # that huge ranges (+-1e9) do not only produce huge values.
    mid = st.floats(max(lo, -10.0), min(hi, 10.0)) if max(lo, -10.0) <= min(hi, 10.0) \
        else st.nothing()
    return st.one_of(st.floats(lo, hi, allow_nan=False, allow_infinity=False), mid)


@st.composite
def png_uri(draw) -> str:
    h, w = draw(st.integers(1, 5)), draw(st.integers(1, 5))
    mode = draw(st.sampled_from(["L", "LA", "RGB", "RGBA"]))
    n = len(mode)
    data = draw(st.binary(min_size=h * w * n, max_size=h * w * n))
    arr = np.frombuffer(data, np.uint8).reshape(h, w, n)
    import io

    buf = io.BytesIO()
    Image.fromarray(arr[:, :, 0] if n == 1 else arr, mode).save(buf, "PNG")
    return encode_data_uri(buf.getvalue())


def _sources(outputs: list[tuple[str, str, str]], socket: str) -> list[str]:
    """Links ("id.output") to earlier outputs that convert to ``socket``."""
    return [f"{nid}.{out}" for nid, out, src in outputs if convertible(src, socket)]


def _literal(socket: str):
    value = st.floats(-1e3, 1e3, allow_nan=False)
    if socket == "float":
        return value
    return st.one_of(value, st.lists(value, min_size=3, max_size=3))


def _param(draw, p, outputs):
    if p.kind == "float":
        return draw(_number(p.min, p.max))
    if p.kind in ("int", "seed"):
        return draw(_number(p.min if p.min is not None else 0,
                            p.max if p.max is not None else 2**31 - 1, integer=True))
    if p.kind == "bool":
        return draw(st.booleans())
    if p.kind == "enum":
        return draw(st.sampled_from(p.choices))
    if p.kind in ("color", "vector"):
        lo = p.min if p.min is not None else -1e6
        hi = p.max if p.max is not None else 1e6
        return draw(st.lists(_number(lo, hi), min_size=3, max_size=3))
    if p.kind == "stops":
        stop = st.tuples(st.floats(0, 1), st.lists(st.floats(0, 4), min_size=3, max_size=3))
        return [list(s) for s in draw(st.lists(stop, min_size=1, max_size=5))]
    if p.kind == "file":  # the image source
        return draw(png_uri())
    if p.kind == "stack":
        layers = []
        for _ in range(draw(st.integers(0, 3))):
            links = _sources(outputs, "color")
            entry = {"input": draw(st.sampled_from(links)) if links and draw(st.booleans())
                     else draw(_literal("color")),
                     "mode": draw(st.sampled_from(BLEND_MODES)),
                     "opacity": draw(st.floats(0, 1))}
            masks = _sources(outputs, "float")
            if masks and draw(st.booleans()):
                entry["mask"] = draw(st.sampled_from(masks))
            layers.append(entry)
        return layers
    raise AssertionError(f"no generator for param kind {p.kind}")


@st.composite
def valid_graphs(draw, max_nodes: int = 6) -> dict:
    nodes: dict[str, dict] = {}
    outputs: list[tuple[str, str, str]] = []  # (node id, output name, socket) so far
    for k in range(draw(st.integers(1, max_nodes))):
        spec = REGISTRY[draw(st.sampled_from(TYPES))]
        node: dict = {"type": spec.type}
        params = {}
        for p in spec.params:
            required = p.kind == "file"  # an image needs a source
            if required or draw(st.booleans()):
                params[p.name] = _param(draw, p, outputs)
        inputs = {}
        for i in spec.inputs:
            how = draw(st.sampled_from(["default", "link", "link", "literal"]))
            links = _sources(outputs, i.socket)
            if how == "link" and links:
                inputs[i.name] = draw(st.sampled_from(links))
            elif how == "literal":
                inputs[i.name] = draw(_literal(i.socket))
        if params:
            node["params"] = params
        if inputs:
            node["inputs"] = inputs
        nid = f"n{k}"
        nodes[nid] = node
        outputs += [(nid, o.name, o.socket) for o in spec.outputs]
    graph_out = {}
    for ch in draw(st.lists(st.sampled_from(list(CHANNELS)), min_size=1, max_size=5,
                            unique=True)):
        links = _sources(outputs, CHANNELS[ch].socket)
        graph_out[ch] = draw(st.sampled_from(links)) if links and draw(st.integers(0, 4)) \
            else draw(_literal(CHANNELS[ch].socket))
    return {"texgraph": 1, "name": "generated", "nodes": nodes, "outputs": graph_out}


def _bake(graph, engine):
    return api.bake(graph, SIDE, SIDE, 0.25, engine=engine)


def _render(graph, engine):
    return api.render(graph, None, SIDE, SIDE, 0.25, engine=engine)


@settings(max_examples=150, **HYP)
@given(valid_graphs(max_nodes=8))
def test_random_valid_graphs_evaluate_finite_and_deterministic(data):
    graph = api.load(data)
    assert set(graph.nodes) == set(data["nodes"])
    first = _bake(graph, Engine())
    assert set(first) == set(data["outputs"])
    for ch, arr in first.items():
        assert arr.dtype == np.float32 and np.isfinite(arr).all(), ch
        lo, hi = CHANNELS[ch].lo, CHANNELS[ch].hi
        assert lo is None or arr.min() >= lo
        assert hi is None or arr.max() <= hi
    engine = Engine()
    again = _bake(api.load(json.loads(json.dumps(data))), engine)  # re-parsed, fresh engine
    cached = _bake(graph, engine)  # second time through the same engine: from the cache
    for ch in first:
        assert first[ch].tobytes() == again[ch].tobytes(), ch
        assert first[ch].tobytes() == cached[ch].tobytes(), ch
    image = _render(graph, Engine())
    assert image.shape == (SIDE, SIDE, 4) and np.isfinite(image).all()
    assert image.tobytes() == _render(graph, engine).tobytes()


# -- invalid requests through the API -----------------------------------------------------
LIMITS = dict(warmup=False, max_side=64, max_pixels=64 * 64, max_nodes=32, max_depth=12,
              max_octaves=8, max_work=64 * 64 * 64, max_image_bytes=64 << 10,
              max_image_pixels=256 * 256, max_body_bytes=256 << 10, timeout_s=20.0)


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    examples = tmp_path_factory.mktemp("examples")
    with TestClient(base_url=LOOPBACK, app=create_app(Settings(examples_dir=examples, **LIMITS)),
                    raise_server_exceptions=False) as c:
        yield c


def body_of(graph, **extra) -> bytes:
    return json.dumps({"graph": graph, "width": 8, "height": 8, **extra}).encode()


BASE = {"texgraph": 1, "name": "base",
        "nodes": {"n": {"type": "fbm", "params": {"octaves": 3, "scale": 2.0}},
                  "r": {"type": "color_ramp", "inputs": {"t": "n"}}},
        "outputs": {"diffuse": "r", "height": "n"}}


def _copy(obj):
    return json.loads(json.dumps(obj))


# Each strategy gives (body bytes, allowed statuses, regex the error text must match).
# The error text is the error summary plus every problem's "text" (node, field, message).
def _case(body, statuses, pattern):
    return body, set(statuses), pattern


unknown_type = st.one_of(st.text(min_size=1, max_size=12), st.integers(), st.none(),
                         st.lists(st.integers(), max_size=2), st.booleans()).filter(
    lambda t: not (isinstance(t, str) and t in REGISTRY))


@st.composite
def bad_type(draw):
    g = _copy(BASE)
    g["nodes"]["n"]["type"] = draw(unknown_type)
    return _case(body_of(g), {422}, r"node 'n': type: (unknown node type|missing or not)")


@st.composite
def missing_field(draw):
    which = draw(st.sampled_from(["texgraph", "graph", "node type", "layer input"]))
    g = _copy(BASE)
    if which == "texgraph":
        del g["texgraph"]
        return _case(body_of(g), {422}, r"graph\.texgraph: missing format version")
    if which == "graph":
        return _case(json.dumps({"width": 8}).encode(), {422}, r"graph: Field required")
    if which == "node type":
        del g["nodes"]["r"]["type"]
        return _case(body_of(g), {422}, r"node 'r': type: missing")
    g["nodes"]["s"] = {"type": "layers", "params": {"layers": [{"mode": "multiply"}]}}
    return _case(body_of(g), {422}, r"node 's': params\.layers\[0\]\.input: missing")


@st.composite
def cycle(draw):
    k = draw(st.integers(1, 20))
    ids = [f"c{i}" for i in range(k)]
    g = {"texgraph": 1, "nodes": {}, "outputs": {"height": ids[0]}}
    for i, nid in enumerate(ids):
        kind = draw(st.sampled_from([("math", "a"), ("clamp", "value"), ("remap", "value"),
                                     ("invert", "value"), ("mix", "factor")]))
        g["nodes"][nid] = {"type": kind[0], "inputs": {kind[1]: ids[(i + 1) % k]}}
    return _case(body_of(g), {422}, r"inputs: cycle: c\d+ -> .*c\d+")


@st.composite
def huge_number(draw):
    where = draw(st.sampled_from(["literal", "digits", "param", "width", "time", "input"]))
    if where == "literal":  # a literal beyond float range parses to inf: refused, located
        exp = draw(st.integers(309, 100000))
        body = body_of(BASE).decode().replace('"scale": 2.0', f'"scale": 1e{exp}')
        return _case(body.encode(), {422}, r"node 'n': params\.scale: number out of range")
    if where == "digits":  # an integer literal too long for Python to read
        digits = draw(st.integers(4400, 20000))
        body = body_of(BASE).decode().replace('"octaves": 3', '"octaves": 9' + "9" * digits)
        return _case(body.encode(), {400}, r"malformed JSON.*(digits|integer)")
    if where == "param":
        g = _copy(BASE)
        g["nodes"]["n"]["params"]["octaves"] = draw(st.floats(17, 1e300) | st.integers(17))
        return _case(body_of(g), {422}, r"node 'n': params\.octaves: .* above the maximum")
    if where == "width":
        w = draw(st.integers(16385, 10**30))
        return _case(body_of(BASE, width=w), {422}, r"width: .*less than or equal")
    if where == "time":
        t = draw(st.floats(1e6 + 1, 1e300))
        return _case(body_of(BASE, time=t), {422}, r"time: .*less than or equal")
    g = _copy(BASE)
    g["nodes"]["r"]["inputs"]["t"] = draw(st.integers(2**1030, 2**4000))
    return _case(body_of(g), {422}, r"node 'r': inputs\.t: .*too large")


@st.composite
def nan_token(draw):
    token = draw(st.sampled_from(["NaN", "Infinity", "-Infinity"]))
    spot = draw(st.sampled_from(['"scale": 2.0', '"octaves": 3', '"width": 8']))
    body = body_of(BASE).decode().replace(spot, spot.split(":")[0] + ": " + token)
    return _case(body.encode(), {400}, re.escape(token.lstrip("-")) + " is not allowed")


@st.composite
def bad_id(draw):
    nasty = st.sampled_from(["\ud800", "\udfff", "\x00", ".", " ", "\u202e", "\ufeff", "1",
                             "-", "\n", "a"])
    nid = draw((st.text(nasty, max_size=8) | st.text(max_size=70)).filter(
        lambda s: not ID_PATTERN.match(s)))
    g = {"texgraph": 1, "nodes": {nid: {"type": "uv"}}, "outputs": {}}
    return _case(body_of(g), {422}, r"invalid node id")


@st.composite
def unicode_id_ok(draw):
    """Ids the format allows (letters of any script) are accepted, not just refused."""
    nid = draw(st.from_regex(ID_PATTERN, fullmatch=True).filter(lambda s: "\n" not in s))
    g = {"texgraph": 1, "nodes": {nid: {"type": "uv"}}, "outputs": {"height": f"{nid}.u"}}
    return _case(body_of(g), {200}, r"")


@st.composite
def deep_nesting(draw):
    depth = draw(st.integers(50, 20000))
    opener, closer = draw(st.sampled_from([("[", "]"), ('{"a":', "}")]))
    inner = opener * depth + ("1" if opener != "[" else "") + closer * depth
    spot = draw(st.sampled_from(["name", "param", "scene", "doc"]))
    if spot == "name":
        body = '{"width": 8, "height": 8, "graph": {"texgraph": 1, "name": ' + inner + '}}'
        field = r"graph\.name"
    elif spot == "param":
        body = body_of(BASE).decode().replace('"scale": 2.0', '"scale": ' + inner)
        field = r"node 'n': params\.scale"
    elif spot == "doc":
        body = body_of(BASE).decode().replace('"type": "fbm"', '"type": "fbm", "doc": ' + inner)
        field = r"node 'n': doc"
    else:
        body = body_of(BASE).decode()[:-1] + ', "scene": ' + inner + "}"
        field = r"scene"
    return _case(body.encode(), {400, 422}, rf"(nested too deeply|{field})")


@st.composite
def duplicate_key(draw):
    spot = draw(st.sampled_from(['"octaves": 3', '"type": "fbm"', '"width": 8',
                                 '"diffuse": "r"']))
    key = spot.split(":")[0]
    body = body_of(BASE).decode().replace(spot, spot + ", " + spot)
    return _case(body.encode(), {400}, "duplicate key " + re.escape(repr(key.strip('"'))))


@st.composite
def truncated(draw):
    full = body_of(BASE)
    cut = draw(st.integers(1, len(full) - 1))
    return _case(full[:cut], {400}, r"malformed JSON")


@st.composite
def garbage(draw):
    data = draw(st.binary(min_size=1, max_size=64).filter(lambda b: b.strip()))
    try:
        json.loads(data)
        return _case(b"{]", {400}, r"malformed JSON")  # valid JSON by chance: use a broken one
    except ValueError:
        return _case(data, {400}, r"malformed JSON")


@st.composite
def wrong_request_type(draw):
    field = draw(st.sampled_from(["width", "height", "time", "channels", "format"]))
    value = draw(st.sampled_from(["8", False, True, 8.5, None, [8], {"a": 1}, "png!"]))
    if field in ("width", "height") and value is None:
        value = "eight"
    if field == "channels" and value is None:  # null channels is allowed
        value = ["nope"]
    if field == "time" and isinstance(value, float):
        value = "0"
    return _case(body_of(BASE, **{field: value}), {422}, rf"{field}")


@st.composite
def bad_link(draw):
    g = _copy(BASE)
    kind = draw(st.sampled_from(["missing node", "missing output", "mismatch"]))
    if kind == "missing node":
        target = draw(st.from_regex(r"[a-z]{1,8}", fullmatch=True).filter(
            lambda s: s not in g["nodes"]))
        g["nodes"]["r"]["inputs"]["t"] = target
        return _case(body_of(g), {422}, rf"node 'r': inputs\.t: link to '{target}': no node")
    if kind == "missing output":
        g["nodes"]["r"]["inputs"]["t"] = "n.nope"
        return _case(body_of(g), {422}, r"node 'r': inputs\.t: .*has no output 'nope'")
    g["nodes"]["p"] = {"type": "position"}
    g["nodes"]["r"]["inputs"]["t"] = "p.p"  # vector -> float: no conversion
    return _case(body_of(g), {422}, r"node 'r': inputs\.t: type mismatch")


@st.composite
def limits_hit(draw):
    kind = draw(st.sampled_from(["nodes", "depth", "octaves", "size"]))
    if kind == "nodes":
        n = draw(st.integers(33, 400))
        g = {"texgraph": 1, "nodes": {f"u{i}": {"type": "uv"} for i in range(n)}}
        return _case(body_of(g), {422}, r"graph\.nodes: .*max_nodes")
    if kind == "depth":
        n = draw(st.integers(13, 30))
        nodes = {"c0": {"type": "uv"}}
        for i in range(1, n):
            nodes[f"c{i}"] = {"type": "invert", "inputs": {"value": f"c{i - 1}.u" if i == 1
                                                          else f"c{i - 1}"}}
        g = {"texgraph": 1, "nodes": nodes, "outputs": {"height": f"c{n - 1}"}}
        return _case(body_of(g), {422}, r"max_depth")
    if kind == "octaves":
        g = _copy(BASE)
        g["nodes"]["n"]["params"]["octaves"] = draw(st.floats(8.01, 16))
        return _case(body_of(g), {422}, r"node 'n': params\.octaves: .*max_octaves")
    w = draw(st.integers(65, 16384))
    return _case(body_of(BASE, width=w), {422}, r"width: .*max_side")


# Picked uniformly (one_of would favour the first strategies when derandomized).
INVALID = st.sampled_from([bad_type, missing_field, cycle, huge_number, nan_token, bad_id,
                           unicode_id_ok, deep_nesting, duplicate_key, truncated, garbage,
                           wrong_request_type, bad_link, limits_hit]).flatmap(lambda f: f())


def error_text(r) -> str:
    body = r.json()
    assert set(body) == {"error", "problems"}, body
    assert isinstance(body["error"], str) and body["error"]
    return "\n".join([body["error"]] + [p["text"] for p in body["problems"]])


@settings(max_examples=300, **HYP)
@given(case=INVALID, endpoint=st.sampled_from(["/api/bake", "/api/render"]))
def test_invalid_requests_get_4xx_naming_the_problem(client, case, endpoint):
    body, statuses, pattern = case
    r = client.post(endpoint, content=body, headers={"content-type": "application/json"})
    assert r.status_code != 500, r.text
    assert r.status_code in statuses, (r.status_code, r.text[:500])
    if r.status_code >= 400:
        text = error_text(r)
        assert r.json()["problems"], text
        assert re.search(pattern, text, re.S), (pattern, text[:500])


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
    | st.text(max_size=8) | st.sampled_from(["\ud800x", "data:image/png;base64,", "../x.png"]),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=4),
    max_leaves=20)


@st.composite
def mutated(draw):
    """BASE with one random value replaced (at any depth) by an arbitrary JSON value."""
    g = _copy(BASE)
    paths = []
    stack = [(g, ())]
    while stack:
        obj, path = stack.pop()
        items = obj.items() if isinstance(obj, dict) else enumerate(obj)
        for k, v in items:
            paths.append((*path, k))
            if isinstance(v, (dict, list)):
                stack.append((v, (*path, k)))
    path = draw(st.sampled_from(sorted(paths, key=str)))
    target = g
    for k in path[:-1]:
        target = target[k]
    target[path[-1]] = draw(json_values)
    return g


@settings(max_examples=150, **HYP)
@given(graph=mutated() | json_values, scene=st.none() | json_values,
       endpoint=st.sampled_from(["/api/bake", "/api/render"]))
def test_arbitrary_json_never_500(client, graph, scene, endpoint):
    extra = {"scene": scene} if endpoint == "/api/render" and scene is not None else {}
    r = client.post(endpoint, content=body_of(graph, **extra),
                    headers={"content-type": "application/json"})
    assert r.status_code != 500, r.text
    assert r.status_code in (200, 400, 413, 422), (r.status_code, r.text[:300])
    if r.status_code != 200:
        assert r.json()["problems"], r.text


# -- the corpus ---------------------------------------------------------------------------
MANIFEST = json.loads((BAD / "expected.json").read_text())


@pytest.fixture(scope="module")
def corpus_client(tmp_path_factory, textures):
    """Production limits (the defaults), plus conftest's texture folder (one small image and
    a secret next to it), so path traversal is checked against a real folder."""
    examples = tmp_path_factory.mktemp("corpus_examples")
    app = create_app(Settings(warmup=False, textures=textures, examples_dir=examples))
    svc = app.state.service
    calls = []
    run = svc.pool.run

    def counting_run(fn, *args, **kw):
        calls.append(fn)
        return run(fn, *args, **kw)

    svc.pool.run = counting_run  # type: ignore[method-assign]
    with TestClient(base_url=LOOPBACK, app=app, raise_server_exceptions=False) as c:
        yield c, calls


def test_corpus_manifest_covers_every_file():
    files = {p.name for p in BAD.iterdir() if p.name != "expected.json"}
    assert files == set(MANIFEST), files ^ set(MANIFEST)
    for name, exp in MANIFEST.items():
        assert exp["doc"] and exp["endpoint"] in ("/api/bake", "/api/render"), name
        assert 400 <= exp["status"] < 500, name


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_corpus_file_is_refused_as_expected(corpus_client, name):
    client, calls = corpus_client
    exp = MANIFEST[name]
    body = (BAD / name).read_bytes()
    before = len(calls)
    r = client.post(exp["endpoint"], content=body, headers={"content-type": "application/json"})
    assert r.status_code == exp["status"], (r.status_code, r.text[:500])
    text = error_text(r)
    assert exp["contains"] in text, text[:500]
    problems = r.json()["problems"]
    if "node" in exp:
        assert any(p["node"] == exp["node"] for p in problems), problems
    if "field" in exp:
        assert any(p["field"] == exp["field"] for p in problems), problems
    if exp.get("before_work", True):
        assert len(calls) == before, "refused only after handing the job to a worker"
