"""A param or input that is set but has no effect is never silent (issue 11, section 3).

Node declarations say when a param or input has an effect (``active_if``, conditions on the
node's other params, texgraph.core.conditions); loading a graph that sets one whose conditions fail
gives ``Graph.warnings``, and every evaluation reports them. The registry walk below is what
keeps the declarations honest: for every declared condition it makes the condition fail, sets
the param (or input) to other values, and checks by evaluation that the node's outputs do not
change at all, on a 16 x 16 bake grid, a 3 x 3 one (coarse footprints, where band limiting
fades whole octaves) and scattered 3-D points with per-sample footprints, at time 0 and 1.
Outputs are compared with ``np.array_equal``: equal values, +0 and -0 counting as one (at
strength 0, normal_map's convention and height_to_normal's step change only the sign of the
zero x / y components, -(slope * 0); every other declaration gives identical bytes). With
every condition holding, the same values must change the outputs (a declaration that never
changes anything would be vacuous). A 16 x 16 bake alone is not enough: fBm's lacunarity at
octaves 1 looks inert there but moves values by up to 0.18 at coarse footprints, which is why
it is not declared.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

import texgraph
from texgraph.core.conditions import OPS, show
from texgraph.core.context import grid_context, points_context
from texgraph.core.engine import Engine
from texgraph.core.spec import REGISTRY, InputSpec, NodeSpec, OutputSpec, ParamSpec, register
from texgraph.images import imageio

RNG = np.random.default_rng(11)
TIMES = (0.0, 1.0)

# Varying sources for a node's float / colour inputs (a constant input hides most effects).
FEEDS = {
    "uv": {"type": "uv"},
    "fsrc": {"type": "perlin", "params": {"scale": 3.0}},
    "gsrc": {"type": "fbm", "params": {"scale": 5.0, "seed": 3}},
    "csrc": {"type": "combine", "inputs": {"r": "fsrc", "g": "uv.u", "b": "gsrc"}},
    "dsrc": {"type": "combine", "inputs": {"r": "gsrc", "g": "fsrc", "b": "uv.v"}},
}
SOURCES = {"float": ("fsrc", "gsrc"), "color": ("csrc", "dsrc")}  # vector: the context's
LITERALS = {"float": 0.7, "color": [0.2, 0.6, 0.9]}


@functools.lru_cache(maxsize=1)
def _image_uri() -> str:
    return imageio.encode_data_uri(np.random.default_rng(3).random((8, 8, 4)), bits=16,
                                   srgb=False)


def base_params(node_type: str) -> dict:
    """Params every graph of this node type starts from: what the node needs to show its
    effects (an image; uv that leaves [0, 1] so clip meets the border; ramps that repeat)."""
    if node_type == "image":
        return {"source": _image_uri(), "scale_u": 1.5, "offset_u": 0.3, "offset_v": -0.2}
    if node_type == "gradient":
        return {"scale": 3.0}
    return {}


@functools.lru_cache(maxsize=1)
def contexts():
    n = 64
    uv = RNG.uniform(-0.5, 1.5, (n, 2))
    p = RNG.uniform(-2.0, 2.0, (n, 3))
    duv = RNG.uniform(-0.3, 0.3, (n, 2)) * RNG.choice([1e-3, 0.1, 1.0], (n, 1))
    duv2 = RNG.uniform(-0.3, 0.3, (n, 2)) * RNG.choice([1e-3, 0.1, 1.0], (n, 1))
    width = np.exp(RNG.uniform(np.log(1e-3), np.log(2.0), n))
    tan_u, tan_v = RNG.normal(size=(n, 3)), RNG.normal(size=(n, 3))

    def scattered(t):
        return points_context(uv, p, duv_dx=duv, duv_dy=duv2, dp_width=width, dpdu=tan_u,
                              dpdv=tan_v, time=t, key="scattered")

    return {"bake16": lambda t: grid_context(16, 16, t),
            "bake3": lambda t: grid_context(3, 3, t), "scattered": scattered}


def graph(node_type: str, params: dict, inputs: dict | None = None) -> texgraph.Graph:
    """Node ``n`` of ``node_type`` with ``params`` over base_params, its float / colour
    inputs fed by FEEDS unless ``inputs`` names them (``None`` leaves one unset)."""
    spec = REGISTRY[node_type]
    ins: dict = {}
    used = {"float": 0, "color": 0}
    for i in spec.inputs:
        if i.socket in SOURCES:
            ins[i.name] = SOURCES[i.socket][used[i.socket] % 2]
            used[i.socket] += 1
    ins.update(inputs or {})
    ins = {k: v for k, v in ins.items() if v is not None}
    node = {"type": node_type, "params": {**base_params(node_type), **params}, "inputs": ins}
    return texgraph.load({"texgraph": 1, "nodes": {**FEEDS, "n": node}, "outputs": {}})


def outputs(g: texgraph.Graph) -> list[tuple[str, float, dict[str, np.ndarray]]]:
    eng = Engine(cache_bytes=0)
    return [(name, t, eng.evaluate_node(g, "n", make(t))[0])
            for name, make in contexts().items() for t in TIMES]


def same(a, b) -> bool:
    return all(set(x) == set(y) and all(np.array_equal(x[k], y[k]) for k in x)
               for (_, _, x), (_, _, y) in zip(a, b, strict=True))


# --- values to try -----------------------------------------------------------------------

def _in_range(p: ParamSpec, v) -> bool:
    return (p.min is None or v >= p.min) and (p.max is None or v <= p.max)


def alternatives(p: ParamSpec) -> list:
    """Values of param p other than its default within its range: every other choice of an
    enum, two numbers (integers for int and seed kinds), one triple."""
    if p.kind == "enum":
        return [c for c in p.choices if c != p.default]
    if p.kind == "bool":
        return [not p.default]
    if p.kind == "seed":
        return [v for v in (7, 12345) if v != p.default]
    if p.kind in ("float", "int"):
        top = p.soft_max if p.soft_max is not None else (p.max if p.max is not None else 10.0)
        top = min(top, 1e3)
        lo = p.min if p.min is not None else -top
        vals = [lo + 0.62 * (top - lo), lo + 0.23 * (top - lo), p.default + 1.0]
        if p.kind == "int":
            vals = [int(round(v)) for v in vals] + [1, 3]
        out = [v for v in dict.fromkeys(vals) if v != p.default and _in_range(p, v)]
        return out[:2]
    if p.kind in ("vector", "color"):
        step = (0.9, 0.2, 0.55) if p.kind == "color" else (0.35, -0.6, 0.8)
        scale = 40.0 if p.unit == "degrees" else 1.0
        v = [min(max(d + scale * s, p.min), p.max) for d, s in zip(p.default, step, strict=True)]
        return [v]
    raise AssertionError(f"{p.name}: no alternatives for kind {p.kind} (declare none, or add "
                         "them here)")


def condition_values(p: ParamSpec, cond, hold: bool) -> list:
    """Values of param p (the one a condition names) for which ``cond`` holds / fails."""
    _, op, value = cond
    pool = list(p.choices) if p.kind == "enum" else [*alternatives(p), p.default]
    if p.kind in ("float", "int", "seed"):
        for v in (value if op == "in" else (value,)):
            pool += [v, v - 1, v + 1, v + 0.5, p.min, p.max]
    pool = [v for v in dict.fromkeys(v for v in pool if v is not None)
            if p.kind not in ("float", "int", "seed") or _in_range(p, v)]
    return [v for v in pool if bool(OPS[op](v, value)) == hold]


def declarations():
    """(node type, "params" / "inputs", name) of every declaration, and its conditions."""
    out = []
    for t in sorted(REGISTRY):
        if t.startswith("_"):
            continue
        spec = REGISTRY[t]
        out += [(t, "params", p.name, p.active_if) for p in spec.params if p.active_if]
        out += [(t, "inputs", i.name, i.active_if) for i in spec.inputs if i.active_if]
    return out


DECLARED = declarations()
CASES = [(t, group, name, k) for t, group, name, conds in DECLARED for k in range(len(conds))]


def _target_values(spec: NodeSpec, group: str, name: str) -> list[tuple[dict, dict]]:
    """(params, inputs) that set the declared param / input to values other than the
    default: every alternative of a param; a literal and a link for an input."""
    if group == "params":
        return [({name: v}, {}) for v in alternatives(spec.param(name))]
    socket = spec.input(name).socket
    return [({}, {name: LITERALS[socket]}), ({}, {name: SOURCES[socket][1]})]


def test_every_public_node_type_was_walked():
    """The walk covers the node types the issue names (a declaration on a new node type is
    walked automatically)."""
    walked = {t for t, *_ in DECLARED}
    assert {"perlin", "fbm", "turbulence", "ridged", "wood", "marble", "domain_warp", "image",
            "blend", "math", "normal_map", "height_to_normal", "gradient"} <= walked
    assert ("perlin", "params", "speed", (("dims", "==", "4d"),)) in DECLARED


@pytest.mark.parametrize("node_type,group,name,k", CASES,
                         ids=[f"{t}.{n}[{k}]" for t, _, n, k in CASES])
def test_failing_condition_means_no_effect_and_a_warning(node_type, group, name, k):
    spec = REGISTRY[node_type]
    decl = spec.param(name) if group == "params" else spec.input(name)
    other, op, value = cond = decl.active_if[k]
    fails = condition_values(spec.param(other), cond, hold=False)
    assert fails, f"no value of {other} makes {cond} fail"
    for fv in fails[:4]:
        unset = {name: None} if group == "inputs" else {}
        base = graph(node_type, {other: fv}, unset)
        assert not [w for w in base.warnings if w.node == "n" and w.field == f"{group}.{name}"]
        expected = outputs(base)
        for params, inputs in _target_values(spec, group, name):
            g = graph(node_type, {other: fv, **params}, inputs)
            hits = [w for w in g.warnings if (w.node, w.field) == ("n", f"{group}.{name}")]
            assert len(hits) == 1, (fv, params, inputs, g.warnings)
            assert f"{other} is {show(fv)}" in hits[0].message and name in hits[0].message
            assert same(outputs(g), expected), (
                f"{node_type}.{name} changes the output although {other} = {fv!r} "
                f"fails {cond}: the declaration is wrong")


@pytest.mark.parametrize("node_type,group,name,conds", DECLARED,
                         ids=[f"{t}.{n}" for t, _, n, _ in DECLARED])
def test_holding_conditions_let_the_value_change_the_output(node_type, group, name, conds):
    spec = REGISTRY[node_type]
    setting: dict = {}
    for cond in conds:
        p = spec.param(cond[0])
        current = setting.get(p.name, p.default)
        if not OPS[cond[1]](current, cond[2]):
            setting[p.name] = condition_values(p, cond, hold=True)[0]
    unset = {name: None} if group == "inputs" else {}
    expected = outputs(graph(node_type, setting, unset))
    changed = []
    for params, inputs in _target_values(spec, group, name):
        g = graph(node_type, {**setting, **params}, inputs)
        assert not [w for w in g.warnings if w.node == "n"], g.warnings
        changed.append(not same(outputs(g), expected))
    assert any(changed), f"{node_type}.{name} never changes the output, conditions holding"


# --- the perlin speed case, warnings in stats ----------------------------------------------

def perlin(**params) -> dict:
    return {"texgraph": 1, "nodes": {"p": {"type": "perlin", "params": params}},
            "outputs": {"height": "p"}}


def test_perlin_speed_without_4d_warns_naming_node_params_and_values():
    g = texgraph.load(perlin(speed=1))
    (w,) = g.warnings
    assert (w.node, w.field) == ("p", "params.speed")
    assert str(w) == ("node 'p': params.speed: speed = 1 has no effect unless dims is '4d' "
                      "(dims is '3d')")
    (w,) = texgraph.load(perlin(speed=0.5, dims="2d")).warnings
    assert "speed = 0.5" in w.message and "(dims is '2d')" in w.message


def test_no_warning_at_the_default_or_when_the_condition_holds():
    assert texgraph.load(perlin()).warnings == []
    assert texgraph.load(perlin(speed=0, dims="2d")).warnings == []  # 0 is the default
    assert texgraph.load(perlin(speed=1, dims="4d")).warnings == []
    ok = {"texgraph": 1, "nodes": {"m": {"type": "math", "params": {"op": "sin"},
                                         "inputs": {"a": 1.0, "b": 0.0}}}}
    assert texgraph.load(ok).warnings == []  # a literal equal to the default is no setting


def test_unary_math_ignores_b_and_says_so():
    g = texgraph.load({"texgraph": 1, "nodes": {
        "u": {"type": "uv"},
        "m": {"type": "math", "params": {"op": "sqrt"}, "inputs": {"a": "u.u", "b": "u.v"}}}})
    (w,) = g.warnings
    assert (w.node, w.field) == ("m", "inputs.b")
    assert "b = 'u.v' has no effect unless op is one of 'add'" in w.message
    assert w.message.endswith("(op is 'sqrt')")


def test_warnings_are_reported_by_bake_and_render_stats_once():
    g = texgraph.load(perlin(speed=1))
    text = str(g.warnings[0])
    eng = Engine()
    for _ in range(2):  # the second bake is answered from the cache: still reported
        _, stats = texgraph.bake(g, 8, 8, time=1.0, engine=eng, return_stats=True)
        assert stats.warnings.count(text) == 1
        assert stats.to_dict()["warnings"].count(text) == 1
    _, stats = texgraph.render(g, width=16, height=16, engine=eng, return_stats=True)
    assert stats.warnings.count(text) == 1
    _, stats = eng.evaluate_node(g, "p", grid_context(4, 4))
    assert stats.warnings == [text]
    _, stats = texgraph.bake(texgraph.load(perlin(speed=1, dims="4d")), 4, 4,
                             return_stats=True)
    assert stats.warnings == []


def test_the_declarations_are_published():
    """/api/nodes and `texgraph nodes` show NodeSpec.describe(): active_if as JSON."""
    d = REGISTRY["perlin"].describe()
    speed = next(p for p in d["params"] if p["name"] == "speed")
    assert speed["active_if"] == [{"param": "dims", "op": "==", "value": "4d"}]
    b = next(i for i in REGISTRY["math"].describe()["inputs"] if i["name"] == "b")
    assert b["active_if"][0]["op"] == "in" and "add" in b["active_if"][0]["value"]
    json.dumps([s.describe() for s in REGISTRY.values()])  # JSON-able throughout


# --- declarations are checked when a node type registers ------------------------------------

@pytest.mark.parametrize("active_if,needle", [
    ((("nope", "==", 1.0),), "no param 'nope'"),
    ((("mode", "~", "a"),), "unknown op '~'"),
    ((("mode", "==", "c"),), "'c' is not a choice of 'mode'"),
    ((("mode", ">", "a"),), "needs a numeric param"),
    ((("amount", "==", "x"),), "is not a number"),
    ((("amount", "in", ()),), "non-empty tuple"),
    ((("x", "==", 1.0),), "cannot depend on itself"),
    (("mode",), "not a (param, op, value) triple"),
    ([("mode", "==", "a")], "must be a tuple"),
])
def test_register_refuses_malformed_conditions(active_if, needle):
    params = (ParamSpec("mode", "enum", "a", "m", choices=("a", "b")),
              ParamSpec("amount", "float", 0.0, "a"),
              ParamSpec("x", "float", 0.0, "x", active_if=active_if))
    spec = NodeSpec("_bad_active_if", "test", "test", (), (OutputSpec("v", "float", "v"),),
                    params, lambda ctx, i, p: {"v": np.zeros(ctx.n, np.float32)})
    with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        register(spec)
    assert "_bad_active_if" not in REGISTRY


def test_register_checks_input_conditions_too():
    spec = NodeSpec("_bad_input_if", "test", "test",
                    (InputSpec("a", "float", 0.0, "a", active_if=(("nope", "==", 1.0),)),),
                    (OutputSpec("v", "float", "v"),), (),
                    lambda ctx, i, p: {"v": np.zeros(ctx.n, np.float32)})
    with pytest.raises(ValueError, match="no param 'nope'"):
        register(spec)
    assert "_bad_input_if" not in REGISTRY
