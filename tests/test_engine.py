"""Engine behaviour: culling, cache counts, incremental edits, conversions, channels,
bake conventions, threads, deep graphs."""

import threading
from pathlib import Path

import numpy as np
import pytest

import texgraph
from texgraph.core.arrays import convert
from texgraph.core.channels import CHANNELS, LUMA
from texgraph.core.context import grid_context
from texgraph.core.engine import Engine, cull
from texgraph.core.spec import REGISTRY, InputSpec, NodeSpec, OutputSpec, ParamSpec, register


def graph(nodes, outputs):
    return texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": outputs})


BASE = {
    "u": {"type": "uv"},
    "a": {"type": "math", "inputs": {"a": "u.u", "b": "u.v"}, "params": {"op": "add"}},
    "b": {"type": "math", "inputs": {"a": "a"}, "params": {"op": "multiply"}},
    "ramp": {"type": "color_ramp", "inputs": {"t": "a"}},
    "unused": {"type": "math", "inputs": {"a": "u.u"}, "params": {"op": "sin"}},
}


def test_bake_grid_convention_and_shapes():
    g = graph({"u": {"type": "uv"}, "c": {"type": "combine", "inputs": {"r": "u.u", "g": "u.v"}}},
              {"diffuse": "c", "height": "u.v"})
    out = texgraph.bake(g, 4, 3)
    assert out["diffuse"].shape == (3, 4, 3) and out["diffuse"].dtype == np.float32
    assert out["height"].shape == (3, 4) and out["height"].dtype == np.float32
    j, i = np.meshgrid(np.arange(4), np.arange(3))
    np.testing.assert_allclose(out["diffuse"][..., 0], (j + 0.5) / 4, atol=1e-7)
    np.testing.assert_allclose(out["height"], 1 - (i + 0.5) / 3, atol=1e-7)  # row 0 is top


def test_only_reachable_nodes_are_evaluated():
    g = graph(BASE, {"diffuse": "ramp"})
    assert cull(g, ["ramp"]) == ["u", "a", "ramp"]
    _, stats = texgraph.evaluate(g, grid_context(8, 8), ["diffuse"], engine=Engine())
    assert sorted(stats.evaluated) == ["a", "ramp", "u"]
    assert stats.nodes_evaluated == 3 and stats.nodes_cached == 0


def test_cache_counts_and_incremental_edit():
    eng = Engine()
    ctx = grid_context(16, 16)
    g = graph(BASE, {"diffuse": "ramp", "height": "b"})
    _, s1 = eng.evaluate(g, ctx)
    assert (s1.nodes_evaluated, s1.nodes_cached) == (4, 0)
    _, s2 = eng.evaluate(g, ctx)
    assert (s2.nodes_evaluated, s2.nodes_cached) == (0, 4)
    edited = dict(BASE, b={"type": "math", "inputs": {"a": "a"}, "params": {"op": "subtract"}})
    _, s3 = eng.evaluate(graph(edited, {"diffuse": "ramp", "height": "b"}), ctx)
    assert s3.evaluated == ["b"] and s3.nodes_cached == 3
    edited2 = dict(BASE, a={"type": "math", "inputs": {"a": "u.u", "b": "u.v"},
                            "params": {"op": "maximum"}})
    _, s4 = eng.evaluate(graph(edited2, {"diffuse": "ramp", "height": "b"}), ctx)
    assert sorted(s4.evaluated) == ["a", "b", "ramp"] and s4.cached == ["u"]


def test_cache_distinguishes_contexts_and_results_match_uncached():
    eng = Engine()
    g = graph(BASE, {"height": "b"})
    a, _ = eng.evaluate(g, grid_context(8, 8))
    b, _ = eng.evaluate(g, grid_context(8, 4))
    assert a["height"].shape == (64,) and b["height"].shape == (32,)
    fresh, _ = Engine().evaluate(g, grid_context(8, 4))
    np.testing.assert_array_equal(b["height"], fresh["height"])


def test_time_only_invalidates_time_dependent_nodes():
    eng = Engine()
    g = graph({"t": {"type": "time"}, "u": {"type": "uv"},
               "s": {"type": "math", "inputs": {"a": "u.u"}, "params": {"op": "sin"}},
               "m": {"type": "math", "inputs": {"a": "s", "b": "t"}}}, {"height": "m"})
    eng.evaluate(g, grid_context(8, 8, time=0.0))
    out, st = eng.evaluate(g, grid_context(8, 8, time=2.0))
    assert sorted(st.evaluated) == ["m", "t"] and sorted(st.cached) == ["s", "u"]
    u = (np.arange(8) + 0.5) / 8
    np.testing.assert_allclose(out["height"].reshape(8, 8)[0], np.sin(u) + 2.0, rtol=1e-6)


def test_cached_arrays_are_read_only_and_bakes_are_copies():
    eng = Engine()
    g = graph(BASE, {"height": "a"})
    out, _ = eng.evaluate(g, grid_context(4, 4))
    with pytest.raises(ValueError):
        out["height"][:] = 99.0  # shared with the cache: read-only
    baked = texgraph.bake(g, 4, 4, engine=eng)
    baked["height"][:] = 99.0  # the caller's own copy
    again, st = eng.evaluate(g, grid_context(4, 4))
    assert st.nodes_cached == 2 and again["height"].max() < 3


def test_channel_defaults_and_clamping():
    g = graph({"c": {"type": "constant", "params": {"value": 7.0, "color": [2.0, 0.5, 3.0]}}},
              {"diffuse": "c.color", "emission": "c.color", "opacity": "c",
               "reflectivity": -1.0})
    out = texgraph.bake(g, 2, 2, channels=list(CHANNELS))
    np.testing.assert_allclose(out["diffuse"][0, 0], [1.0, 0.5, 1.0])  # k clamped to [0, 1]
    np.testing.assert_allclose(out["emission"][0, 0], [2.0, 0.5, 3.0])  # emission unbounded
    np.testing.assert_allclose(out["ambient"][0, 0], [1.0, 0.5, 1.0])  # ka defaults to kd
    assert out["opacity"][0, 0] == 1.0 and out["reflectivity"][0, 0] == 0.0
    np.testing.assert_allclose(out["specular"][0, 0], [0, 0, 0])
    assert out["shininess"][0, 0] == CHANNELS["shininess"].default
    np.testing.assert_allclose(out["normal"][0, 0], [0, 0, 1])


def test_conversions_float_to_color_and_luminance():
    f = np.array([0.25, 2.0], np.float32)
    np.testing.assert_array_equal(convert(f, "float", "color"), [[0.25] * 3, [2.0] * 3])
    assert convert(f, "float", "vector").dtype == np.float64
    c = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0.5]], np.float32)
    np.testing.assert_allclose(convert(c, "color", "float"), [0.2126, 0.7152, 0.0722, 0.5],
                               rtol=1e-6)
    assert abs(float(LUMA.sum()) - 1.0) < 1e-6
    with pytest.raises(TypeError):
        convert(c, "color", "vector")
    # through a graph: colour into a float input takes luminance
    g = graph({"c": {"type": "constant", "params": {"color": [1.0, 0.0, 0.0]}},
               "m": {"type": "math", "inputs": {"a": "c.color"}}}, {"height": "m"})
    assert abs(texgraph.bake(g, 1, 1)["height"][0, 0] - 0.2126) < 1e-6


def test_deep_chain_of_2000_nodes_does_not_recurse():
    nodes = {"n0": {"type": "uv"}}
    prev = "n0.u"
    for k in range(1, 2000):
        nodes[f"n{k}"] = {"type": "math", "inputs": {"a": prev, "b": 0.001}}
        prev = f"n{k}"
    g = graph(nodes, {"height": prev})
    out = texgraph.bake(g, 4, 4, engine=Engine())
    u = (np.arange(4) + 0.5) / 4
    np.testing.assert_allclose(out["height"][0], u + 1999 * 0.001, rtol=1e-4)


def test_wide_layers_stack_of_500():
    layers = [{"input": [k / 500, 0.5, 1 - k / 500], "mode": "normal", "opacity": 0.01}
              for k in range(500)]
    g = graph({"s": {"type": "layers", "inputs": {"base": [0.2, 0.2, 0.2]},
                     "params": {"layers": layers}}}, {"diffuse": "s"})
    out = texgraph.bake(g, 4, 4)
    expect = np.array([0.2, 0.2, 0.2])
    for k in range(500):
        expect = expect + 0.01 * (np.array([k / 500, 0.5, 1 - k / 500]) - expect)
    np.testing.assert_allclose(out["diffuse"][0, 0], expect, rtol=1e-4)


def test_threads_evaluating_different_graphs_match_sequential():
    graphs = []
    for k in range(8):
        nodes = dict(BASE)
        nodes["a"] = {"type": "math", "inputs": {"a": "u.u", "b": float(k)},
                      "params": {"op": ["add", "multiply", "power", "sin"][k % 4]}}
        graphs.append(graph(nodes, {"diffuse": "ramp", "height": "b"}))
    ctx = grid_context(256, 256)
    expected = [Engine().evaluate(g, ctx)[0] for g in graphs]
    shared = Engine()
    results: list = [None] * 8
    errors = []

    def work(k):
        try:
            for _ in range(3):
                results[k] = shared.evaluate(graphs[k], ctx)[0]
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for k in range(8):
        for ch in expected[k]:
            np.testing.assert_array_equal(results[k][ch], expected[k][ch])


def test_differential_inputs_get_the_stacked_context():
    seen = {}

    def fn(ctx, inputs, params):
        h = inputs["h"]
        seen["n"] = h.shape[0]
        n = ctx.n
        s = ctx.differential_step(params["delta"])
        return {"slope": ((h[n:2 * n] - h[:n]) / s).astype(np.float32)}

    # the step param has any name: the spec's differential_step says which
    name = "_test_slope"
    register(NodeSpec(name, "test", "test", (InputSpec("h", "float", 0.0, "h"),),
                      (OutputSpec("slope", "float", "dh/du"),),
                      (ParamSpec("delta", "float", 0.0, "step", 0.0, 1.0),), fn,
                      differential_inputs=("h",), differential_step="delta"))
    try:
        g = graph({"u": {"type": "uv"},
                   "sq": {"type": "math", "inputs": {"a": "u.u", "b": 2.0},
                          "params": {"op": "power"}},
                   "d": {"type": name, "inputs": {"h": "sq"}, "params": {"delta": 1e-3}}},
                  {"height": "d"})
        out = texgraph.bake(g, 8, 1, engine=Engine())
        assert seen["n"] == 24
        u = (np.arange(8) + 0.5) / 8
        np.testing.assert_allclose(out["height"][0], 2 * u + 1e-3, atol=1e-3)
    finally:
        del REGISTRY[name]


def test_non_finite_kernel_output_is_sanitized_and_warned():
    name = "_test_nan"
    register(NodeSpec(name, "test", "test", (), (OutputSpec("v", "float", "v"),), (),
                      lambda ctx, i, p: {"v": np.full(ctx.n, np.nan, np.float32)}))
    try:
        g = graph({"x": {"type": name}}, {"height": "x"})
        out, st = texgraph.bake(g, 2, 2, engine=Engine(), return_stats=True)
        assert np.isfinite(out["height"]).all()
        assert any("node 'x'" in w and "non-finite" in w for w in st.warnings)
    finally:
        del REGISTRY[name]


def test_one_by_one_bake_and_unknown_channel_request():
    g = graph(BASE, {"height": "b"})
    assert texgraph.bake(g, 1, 1)["height"].shape == (1, 1)
    with pytest.raises(texgraph.GraphError, match="unknown channel"):
        texgraph.bake(g, 1, 1, channels=["heigth"])


def test_supersampled_bake_averages_stratified_samples():
    g = graph({"u": {"type": "uv"},
               "sq": {"type": "math", "inputs": {"a": "u.u", "b": 2.0}, "params": {"op": "power"}}},
              {"height": "sq"})
    w = 4
    out = texgraph.bake(g, w, 2, supersample=8, engine=Engine())["height"]
    # the exact box-filtered value of u^2 over pixel j: ((j+1)^3 - j^3) / (3 w^3) * w
    j = np.arange(w)
    exact = ((j + 1) ** 3 - j ** 3) / (3.0 * w ** 2)
    np.testing.assert_allclose(out[0], exact, atol=5e-3)  # ~3 sigma of 64 jittered
    point = texgraph.bake(g, w, 2, engine=Engine())["height"][0]
    assert np.abs(out[0] - exact).max() < np.abs(point - exact).max()


def test_overwritten_image_file_invalidates_the_cache(tmp_path):
    from texgraph.images import imageio

    path = tmp_path / "tex.png"
    imageio.save_png(path, np.full((4, 4, 3), 0.25, np.float32), bits=8, srgb=False)
    doc = {"texgraph": 1, "nodes": {"i": {"type": "image", "params": {
        "source": "tex.png", "colorspace": "linear", "filter": "nearest"}}},
        "outputs": {"diffuse": "i"}}
    (tmp_path / "g.json").write_text(__import__("json").dumps(doc))
    eng = Engine()
    first = texgraph.bake(texgraph.load(tmp_path / "g.json"), 2, 2, engine=eng)["diffuse"]
    assert abs(first[0, 0, 0] - 64 / 255) < 1e-6
    import os
    imageio.save_png(path, np.full((4, 4, 3), 0.75, np.float32), bits=8, srgb=False)
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10_000_000))
    again = texgraph.bake(texgraph.load(tmp_path / "g.json"), 2, 2, engine=eng)["diffuse"]
    assert abs(again[0, 0, 0] - 191 / 255) < 1e-6


def test_intermediate_results_are_released_after_their_last_consumer():
    import gc
    import weakref

    nodes = {"n0": {"type": "uv"}}
    for k in range(1, 40):
        nodes[f"n{k}"] = {"type": "math", "inputs": {"a": f"n{k - 1}" if k > 1 else "n0.u",
                                                     "b": 1.0}}
    g = graph(nodes, {"height": "n39"})
    eng = Engine(cache_bytes=0)  # nothing cached: only the evaluation holds results
    refs = []
    orig = eng._eval_node

    def spy(*a, **kw):
        out = orig(*a, **kw)
        refs.append(weakref.ref(out["value"] if "value" in out else out["u"]))
        return out

    eng._eval_node = spy
    results = eng._run(g, grid_context(64, 64), ["n39"], texgraph.Stats())
    gc.collect()
    assert list(results) == ["n39"]
    alive = sum(r() is not None for r in refs)
    assert alive <= 2, alive  # the root (and at most one in flight), not all 40


# --- evaluation errors name the node and, where it is theirs, the param or input -------------

def test_evaluation_error_names_node_and_param():
    g = graph({"tex": {"type": "image", "params": {"source": "missing.png"}}},
              {"diffuse": "tex"})
    with pytest.raises(texgraph.EvaluationError) as err:
        texgraph.bake(g, 2, 2, engine=Engine())
    e = err.value
    assert (e.node, e.node_type, e.field) == ("tex", "image", "params.source")
    assert str(e).startswith("node 'tex' (image): params.source: image source 'missing.png'")
    assert e.problem().to_dict()["field"] == "params.source"
    g = graph({"tex": {"type": "image"}}, {"diffuse": "tex"})  # no source at all
    with pytest.raises(texgraph.EvaluationError, match=r"\(image\): params.source: the image "
                                                       r"node needs a 'source'"):
        texgraph.bake(g, 2, 2, engine=Engine())


def test_evaluation_error_names_inputs_and_outputs_and_stays_plain_otherwise():
    from texgraph.core.errors import FieldError

    def fn(ctx, inputs, params):
        if params["mode"] == "input":
            raise FieldError("inputs.h", "h must be positive")
        if params["mode"] == "plain":
            raise ValueError("something else")
        return {"v": np.zeros(ctx.n + 1, np.float32)}  # the wrong shape

    name = "_test_fails"
    register(NodeSpec(name, "test", "test", (InputSpec("h", "float", 0.0, "h"),),
                      (OutputSpec("v", "float", "v"),),
                      (ParamSpec("mode", "enum", "input", "m",
                                 choices=("input", "plain", "shape")),), fn))
    try:
        for mode, field, text in (
                ("input", "inputs.h", "node 'x' (_test_fails): inputs.h: h must be positive"),
                ("plain", None, "node 'x' (_test_fails): something else"),
                ("shape", "outputs.v", "node 'x' (_test_fails): outputs.v: shape (5,), "
                                       "expected (4,)")):
            g = graph({"x": {"type": name, "params": {"mode": mode}}}, {"height": "x"})
            with pytest.raises(texgraph.EvaluationError) as err:
                texgraph.bake(g, 2, 2, engine=Engine())
            assert (err.value.node, err.value.field, str(err.value)) == ("x", field, text)
    finally:
        del REGISTRY[name]


def test_a_failing_input_conversion_names_the_input(monkeypatch):
    import texgraph.core.engine as engine_mod

    def broken(value, src, dst):
        raise ValueError(f"cannot convert {src} to {dst}")

    monkeypatch.setattr(engine_mod, "convert", broken)  # conversions of linked inputs fail
    g = graph({"u": {"type": "uv"}, "m": {"type": "math", "inputs": {"a": "u.u"}}},
              {"height": "m"})
    with pytest.raises(texgraph.EvaluationError) as err:
        Engine().evaluate(g, grid_context(2, 2))
    assert (err.value.node, err.value.field) == ("m", "inputs.a")
    assert str(err.value) == "node 'm' (math): inputs.a: cannot convert float to float"


def _mesh_like_context(n=3000, seed=0):
    """Per-sample (not broadcast) footprints and tangents, as a render's visible points."""
    from texgraph.core.context import points_context

    rng = np.random.default_rng(seed)
    uv = rng.random((n, 2))
    return points_context(uv, np.column_stack([uv * 3.0, rng.random(n)]),
                          duv_dx=np.full((n, 2), [1e-3, 0.0]), duv_dy=np.full((n, 2), [0.0, 1e-3]),
                          dp_width=np.full(n, 3e-3), dpdu=np.tile([3.0, 0, 0], (n, 1)),
                          dpdv=np.tile([0, 3.0, 0], (n, 1)), key=f"pts{seed}")


def test_differential_stack_reuses_the_head_and_equals_a_fresh_evaluation(monkeypatch):
    """A bump render evaluates the base points first and the 3N stack after: nodes already
    known on the base points are evaluated on the 2N shifted samples only, and the stacked
    result is bit for bit what a fresh engine computes on all 3N."""
    g = graph({"w": {"type": "wood"}, "f": {"type": "fbm", "params": {"octaves": 5.0}},
               "c": {"type": "color_ramp", "inputs": {"t": "w"}},
               "h": {"type": "math", "params": {"op": "multiply"}, "inputs": {"a": "w", "b": "f"}}},
              {"diffuse": "c.color", "height": "h"})
    ctx = _mesh_like_context()
    stack = ctx.differential_stack(0.0)
    assert stack.head is ctx and stack.tail.n == 2 * ctx.n
    eng = Engine()
    eng.evaluate(g, ctx, ["diffuse"])  # w is now known on the head, f and h are not
    import texgraph.nodes.pattern_nodes as pn

    ring_calls, run = [], pn.run

    def counting_run(kernel, n, *args):
        if kernel is pn.kpw.wood_rings:
            ring_calls.append(n)
        run(kernel, n, *args)

    monkeypatch.setattr(pn, "run", counting_run)
    reused, st = eng.evaluate(g, stack, ["height"])
    monkeypatch.setattr(pn, "run", run)
    assert ring_calls == [2 * ctx.n]  # wood's rings ran on the tail only
    fresh, _ = Engine().evaluate(g, stack, ["height"])
    assert np.array_equal(reused["height"], fresh["height"])
    # w ran on the tail (2N), f and h on the whole stack (3N): one evaluation each
    assert sorted(st.evaluated) == ["f", "h", "w"]
    hashes = eng.node_hashes(g, cull(g, ["h", "c"]), 0.0)
    assert eng.cache.get((hashes["w"], stack.key)) is not None
    # the tail's rows of a head-hit node are cached only as part of the whole stack
    assert eng.cache.get((hashes["w"], stack.tail.key)) is None
    assert eng.cache.get((hashes["f"], stack.tail.key)) is None
    again, st = eng.evaluate(g, stack.with_time(0.0), ["height"])  # with_time keeps the parts
    assert st.nodes_evaluated == 0 and np.array_equal(again["height"], fresh["height"])
    assert stack.with_time(1.0).tail.time == 1.0


def test_a_ramp_edit_in_a_bumped_preview_re_runs_only_the_ramp():
    """Issue 17: a colour-ramp edit downstream of an expensive noise must not re-run the
    noise, on the base points nor on the bump's differential stack."""
    from texgraph.renderer import load_scene

    def g(stop):
        return graph({"n": {"type": "fbm", "params": {"octaves": 8.0}},
                      "c": {"type": "color_ramp", "inputs": {"t": "n"}, "params": {
                          "stops": [[0.0, [0.1, 0.1, 0.1]], [stop, [0.9, 0.5, 0.2]]]}},
                      "h": {"type": "math", "params": {"op": "multiply"},
                            "inputs": {"a": "n", "b": 0.05}}},
                     {"diffuse": "c.color", "height": "h"})

    eng, scene = Engine(), load_scene(None)
    first, st = texgraph.render(g(1.0), scene, 48, 48, engine=eng, return_stats=True)
    assert sorted(st.evaluated) == ["c", "h", "n"]
    edited, st = texgraph.render(g(0.7), scene, 48, 48, engine=eng, return_stats=True)
    assert st.evaluated == ["c"] and "n" in st.cached
    fresh = texgraph.render(g(0.7), scene, 48, 48, engine=Engine())
    assert np.array_equal(edited, fresh) and not np.array_equal(edited, first)


def test_a_lineage_keeps_its_last_versions_only():
    from texgraph.core.cache import ResultCache

    c = ResultCache(max_bytes=1 << 20, versions=2)
    arr = lambda: {"v": np.zeros(100, np.float32)}  # noqa: E731
    for k in ("a", "b", "c"):
        c.put((k, "ctx"), arr(), ("g", "n", "fbm", "ctx"))
    c.put(("x", "ctx"), arr(), ("g", "other", "fbm", "ctx"))
    c.put(("y", "ctx"), arr())  # no lineage: only the byte bound applies
    assert c.get(("a", "ctx")) is None
    assert all(c.get((k, "ctx")) is not None for k in ("b", "c", "x", "y"))
    assert len(c) == 4 and c.bytes == 4 * 400
    c.put(("b", "ctx"), arr(), ("g", "n", "fbm", "ctx"))  # a re-put is the newest again
    c.put(("d", "ctx"), arr(), ("g", "n", "fbm", "ctx"))
    assert c.get(("c", "ctx")) is None and c.get(("b", "ctx")) is not None


def test_a_slider_drag_keeps_a_few_versions_of_the_edited_nodes():
    """Every step of a drag is a new version of the edited node and its downstream; the
    cache frees superseded versions (Engine's default: 4 per node and context) instead of
    filling its whole byte budget with them, and the last versions still hit."""
    base = {"f": {"type": "fbm", "params": {"octaves": 3.0}},
            "c": {"type": "color_ramp", "inputs": {"t": "f"}}}
    ctx = grid_context(32, 32)
    eng = Engine()
    for k in range(10):
        nodes = {**base, "f": {**base["f"], "params": {"octaves": 3.0, "gain": 0.4 + 0.01 * k}}}
        eng.evaluate(graph(nodes, {"diffuse": "c.color"}), ctx, ["diffuse"])
    # per step: f, c and the assembled channel; 4 versions of each are kept
    assert len(eng.cache) == 3 * eng.cache.versions
    nodes = {**base, "f": {**base["f"], "params": {"octaves": 3.0, "gain": 0.4 + 0.01 * 7}}}
    _, st = eng.evaluate(graph(nodes, {"diffuse": "c.color"}), ctx, ["diffuse"])
    assert st.nodes_evaluated == 0  # a recent version still hits


def test_unchanged_upstream_nodes_are_not_re_run_on_a_stack_tail(monkeypatch):
    """A bumped render after an edit: the edited node's downstream is known on the head, so
    only the tail runs; an unchanged node it reads there (wood below) comes from the cache,
    from its tail rows or from its rows of the whole stack, never evaluated again."""
    def g(gain):
        return graph({"w": {"type": "wood"},
                      "f": {"type": "fbm", "params": {"octaves": 3.0, "gain": gain}},
                      "h": {"type": "math", "params": {"op": "multiply"},
                            "inputs": {"a": "w", "b": "f"}}}, {"height": "h"})
    ctx = _mesh_like_context()
    stack = ctx.differential_stack(0.0)
    eng = Engine()
    for k, gain in enumerate((0.5, 0.45, 0.4)):
        eng.evaluate(g(gain), ctx, ["height"])  # h known on the head
        _, st = eng.evaluate(g(gain), stack, ["height"])
        assert sorted(st.evaluated) == (["f", "h", "w"] if k == 0 else ["f", "h"])
    # the whole stack's rows serve a tail too: w on the stack is cached, its tail rows not
    eng2 = Engine()
    eng2.evaluate(g(0.5), stack, ["height"])  # w, f, h on the whole stack, nothing on a tail
    hashes = eng2.node_hashes(g(0.5), cull(g(0.5), ["h"]), 0.0)
    assert eng2.cache.get((hashes["w"], stack.tail.key)) is None
    eng2.evaluate(g(0.45), ctx, ["height"])
    _, st = eng2.evaluate(g(0.45), stack, ["height"])
    assert "w" not in st.evaluated and "w" in st.cached


def test_literal_channels_reuse_one_clamped_array_across_contexts():
    """A literal channel is the first n rows of one read-only array per (channel, value),
    clamped like any channel; a new context of no more samples (a camera move) reuses it,
    a larger one gets a new array, and the values are always the clamped literal."""
    graph = texgraph.load({"texgraph": 1, "nodes": {}, "outputs": {"diffuse": [2.0, 0.25, -1.0],
                                                                   "shininess": 40.0}})
    engine = Engine()
    got = {}
    for w, h in ((10, 10), (5, 10), (30, 10), (7, 3)):
        out, _ = engine.evaluate(graph, grid_context(w, h), ["diffuse", "shininess",
                                                              "specular"])
        got[w * h] = out
        n = w * h
        np.testing.assert_array_equal(out["diffuse"], np.tile([1.0, 0.25, 0.0], (n, 1)))
        np.testing.assert_array_equal(out["shininess"], np.full(n, 40.0, np.float32))
        for a in out.values():
            assert a.dtype == np.float32 and a.flags.c_contiguous and not a.flags.writeable
            assert a.shape[0] == n
    assert np.shares_memory(got[50]["diffuse"], got[100]["diffuse"])  # reused
    assert not np.shares_memory(got[300]["diffuse"], got[100]["diffuse"])  # grown
    assert np.shares_memory(got[21]["diffuse"], got[300]["diffuse"])


@pytest.mark.parametrize("kw", [{}, {"supersample": 2}, {"node": "veins"}])
def test_baked_maps_are_the_callers_own(kw):
    """bake hands out writable arrays that share nothing with the engine's cache: writing
    into them changes no later bake (the channels are copied by threads, a supersampled
    mean or a node's output is fresh already)."""
    graph = texgraph.load(Path(__file__).resolve().parent.parent / "examples" / "marble.json")
    engine = Engine()
    first = texgraph.bake(graph, 12, 10, engine=engine, **kw)
    want = {k: a.copy() for k, a in first.items()}
    for a in first.values():
        assert a.flags.writeable and a.flags.c_contiguous
        a[...] = -7.0
    again = texgraph.bake(graph, 12, 10, engine=engine, **kw)
    assert sorted(again) == sorted(want)
    for k, a in again.items():
        np.testing.assert_array_equal(a, want[k])
