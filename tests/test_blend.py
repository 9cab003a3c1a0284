"""Blend kernels and nodes against an independent float64 pure-Python transcription of
W3C Compositing and Blending Level 1 ("Blending" section), plus the module's documented handling of
values outside [0, 1]."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

import texgraph.nodes.blend_nodes  # noqa: F401  (registers the nodes)
from texgraph.core.context import grid_context
from texgraph.core.spec import REGISTRY
from texgraph.kernels.blend import BLEND_MODES, blend

UNBOUNDED = {"normal", "multiply", "darken", "lighten", "difference", "add", "subtract"}


# ---- oracle: the spec's pseudo-code, one colour at a time, float64 --------------------------

def hard_light(cb, cs):
    return cb * 2 * cs if cs <= 0.5 else screen(cb, 2 * cs - 1)


def screen(cb, cs):
    return cb + cs - cb * cs


def soft_light(cb, cs):
    if cs <= 0.5:
        return cb - (1 - 2 * cs) * cb * (1 - cb)
    d = ((16 * cb - 12) * cb + 4) * cb if cb <= 0.25 else math.sqrt(cb)
    return cb + (2 * cs - 1) * (d - cb)


def dodge(cb, cs):
    if cb == 0:
        return 0.0
    if cs == 1:
        return 1.0
    return min(1.0, cb / (1 - cs))


def burn(cb, cs):
    if cb == 1:
        return 1.0
    if cs == 0:
        return 0.0
    return 1 - min(1.0, (1 - cb) / cs)


SEPARABLE = {
    "normal": lambda cb, cs: cs,
    "multiply": lambda cb, cs: cb * cs,
    "screen": screen,
    "overlay": lambda cb, cs: hard_light(cs, cb),
    "darken": min,
    "lighten": max,
    "color_dodge": dodge,
    "color_burn": burn,
    "hard_light": hard_light,
    "soft_light": soft_light,
    "difference": lambda cb, cs: abs(cb - cs),
    "exclusion": lambda cb, cs: cb + cs - 2 * cb * cs,
    "add": lambda cb, cs: cb + cs,
    "subtract": lambda cb, cs: cb - cs,
}


def lum(c):
    return 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2]


def clip_color(c):
    l, n, x = lum(c), min(c), max(c)
    if n < 0:
        c = [l + (ch - l) * l / (l - n) for ch in c]
    if x > 1:
        c = [l + (ch - l) * (1 - l) / (x - l) for ch in c]
    return c


def set_lum(c, l):
    d = l - lum(c)
    return clip_color([ch + d for ch in c])


def sat(c):
    return max(c) - min(c)


def set_sat(c, s):
    order = sorted(range(3), key=lambda k: c[k])  # min, mid, max channel indices
    lo, mid, hi = order
    out = [0.0, 0.0, 0.0]
    if c[hi] > c[lo]:
        out[mid] = (c[mid] - c[lo]) * s / (c[hi] - c[lo])
        out[hi] = s
    return out


NON_SEPARABLE = {
    "hue": lambda cb, cs: set_lum(set_sat(cs, sat(cb)), lum(cb)),
    "saturation": lambda cb, cs: set_lum(set_sat(cb, sat(cs)), lum(cb)),
    "color": lambda cb, cs: set_lum(cs, lum(cb)),
    "luminosity": lambda cb, cs: set_lum(cb, lum(cs)),
}


def oracle(base, layer, mask, mode, opacity):
    """Documented contract: bounded modes see inputs clamped to [0, 1]; t = opacity*clamp(mask)."""
    base = np.asarray(base, np.float64)
    layer = np.asarray(layer, np.float64)
    mask = np.broadcast_to(np.asarray(mask, np.float64), (base.shape[0],))
    out = np.empty_like(base)
    for i in range(base.shape[0]):
        cb, cs = list(base[i]), list(layer[i])
        if mode not in UNBOUNDED:
            cb = [min(max(v, 0.0), 1.0) for v in cb]
            cs = [min(max(v, 0.0), 1.0) for v in cs]
        if mode in NON_SEPARABLE:
            b = NON_SEPARABLE[mode](cb, cs)
        else:
            b = [SEPARABLE[mode](cb[k], cs[k]) for k in range(3)]
        t = opacity * min(max(mask[i], 0.0), 1.0)
        out[i] = base[i] + t * (np.array(b) - base[i])
    return out


# ---- fixtures ------------------------------------------------------------------------------

def special_colours(rng, n):
    """Random colours with a share of exact special values (0, 0.25, 0.5, 1, greys)."""
    c = rng.random((n, 3)).astype(np.float32)
    specials = np.array([0.0, 0.25, 0.5, 1.0, 0.75], np.float32)
    pick = rng.random((n, 3)) < 0.15
    c[pick] = rng.choice(specials, size=int(pick.sum()))
    grey = rng.random(n) < 0.05
    c[grey] = c[grey][:, :1]
    return c


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(1234)
    ctx = grid_context(40, 25)
    n = ctx.n
    return ctx, special_colours(rng, n), special_colours(rng, n), \
        rng.random(n).astype(np.float32)


def adapter(name):
    return REGISTRY[name].fn


# ---- blend vs oracle -----------------------------------------------------------------------

@pytest.mark.parametrize("mode", BLEND_MODES)
def test_every_mode_matches_spec_oracle(samples, mode):
    ctx, base, layer, mask = samples
    got = adapter("blend")(ctx, {"base": base, "layer": layer, "mask": np.ones(ctx.n, np.float32)},
                           {"mode": mode, "opacity": 1.0})["color"]
    assert got.dtype == np.float32 and got.shape == (ctx.n, 3)
    np.testing.assert_allclose(got, oracle(base, layer, 1.0, mode, 1.0), rtol=0, atol=2e-6)


@pytest.mark.parametrize("mode", BLEND_MODES)
def test_opacity_and_mask_interpolate(samples, mode):
    ctx, base, layer, mask = samples
    got = blend(base, layer, mask, mode, 0.5)
    np.testing.assert_allclose(got, oracle(base, layer, mask, mode, 0.5), rtol=0, atol=2e-6)
    full = blend(base, layer, None, mode, 1.0)
    np.testing.assert_allclose(got, base + 0.5 * mask[:, None] * (full - base), atol=2e-6)


@pytest.mark.parametrize("mode", BLEND_MODES)
def test_mask_zero_and_opacity_zero_leave_base_unchanged(mode):
    base = np.array([[0.2, 0.5, 0.9], [5.0, -1e-7, 1.0 + 1e-6], [0.0, 1.0, 0.3]], np.float32)
    layer = np.array([[1.0, 0.0, 0.7], [0.3, 2.0, -0.5], [1.0, 1.0, 0.0]], np.float32)
    np.testing.assert_array_equal(blend(base, layer, np.zeros(3, np.float32), mode, 1.0), base)
    np.testing.assert_array_equal(blend(base, layer, np.full(3, -0.5, np.float32), mode, 1.0),
                                  base)  # mask clamps to [0, 1]
    np.testing.assert_array_equal(blend(base, layer, None, mode, 0.0), base)


def test_mask_above_one_clamps():
    base = np.full((2, 3), 0.2, np.float32)
    layer = np.full((2, 3), 0.6, np.float32)
    got = blend(base, layer, np.array([1.0, 3.0], np.float32), "normal", 1.0)
    np.testing.assert_array_equal(got, layer)


# ---- spec edge cases, with values worked out by hand ---------------------------------------

def one(mode, cb, cs):
    return blend(np.array([cb], np.float32), np.array([cs], np.float32), None, mode, 1.0)[0]


def test_color_dodge_edges():
    np.testing.assert_array_equal(one("color_dodge", [0, 0, 0.5], [1, 0.7, 1]), [0, 0, 1])
    np.testing.assert_allclose(one("color_dodge", [0.25, 0.6, 1], [0.5, 0.5, 0]),
                               [0.5, 1.0, 1.0], atol=1e-7)


def test_color_burn_edges():
    np.testing.assert_array_equal(one("color_burn", [1, 1, 0.5], [0, 0.3, 0]), [1, 1, 0])
    np.testing.assert_allclose(one("color_burn", [0.75, 0.2, 0], [0.5, 0.5, 1]),
                               [0.5, 0.0, 0.0], atol=1e-7)


def test_soft_light_switches_at_quarter():
    below = np.nextafter(np.float32(0.25), np.float32(0))
    above = np.nextafter(np.float32(0.25), np.float32(1))
    base = np.array([[0.25, below, above], [0.25, 0.0625, 0.64]], np.float32)
    layer = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]], np.float32)
    got = blend(base, layer, None, "soft_light", 1.0)
    np.testing.assert_allclose(got, oracle(base, layer, 1.0, "soft_light", 1.0), atol=1e-6)
    # Cs = 1: B = D(Cb). D(0.25) = 0.5 on both branches, D(1/16) = 53/256, D(0.64) = 0.8.
    np.testing.assert_allclose(got[1], [0.5, 53 / 256, 0.8], atol=1e-7)
    np.testing.assert_allclose(got[0], 0.5, atol=1e-6)  # continuous across the switch
    # Cs <= 0.5 branch: Cb - (1 - 2Cs) Cb (1 - Cb); Cb = 0.5, Cs = 0 -> 0.25.
    np.testing.assert_allclose(one("soft_light", [0.5, 0.5, 0.5], [0, 0.5, 0.25]),
                               [0.25, 0.5, 0.375], atol=1e-7)


def test_non_separable_known_values():
    # luminosity of grey 0.5 onto pure red: SetLum(red, 0.5) -> ClipColor([1.2, .2, .2]).
    got = one("luminosity", [1, 0, 0], [0.5, 0.5, 0.5])
    l, x = 0.5, 1.2
    want = [l + (c - l) * (1 - l) / (x - l) for c in (1.2, 0.2, 0.2)]
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(0.3 * got[0] + 0.59 * got[1] + 0.11 * got[2], 0.5, atol=1e-6)
    # saturation of a grey layer over any base yields a grey with the base's luminance.
    got = one("saturation", [0.9, 0.2, 0.4], [0.3, 0.3, 0.3])
    np.testing.assert_allclose(got, 0.3 * 0.9 + 0.59 * 0.2 + 0.11 * 0.4, atol=1e-6)
    # hue over a grey base: SetSat(Cs, 0) = 0 then SetLum gives the base grey back.
    np.testing.assert_allclose(one("hue", [0.4, 0.4, 0.4], [1, 0, 0.5]), 0.4, atol=1e-6)


# ---- values just outside [0, 1] ------------------------------------------------------------

@pytest.mark.parametrize("mode", BLEND_MODES)
def test_out_of_range_inputs_finite_and_documented(mode):
    rng = np.random.default_rng(7)
    vals = np.array([-1e-7, -0.5, 0.0, 1.0, 1.0 + 1e-6, 1.5, 5.0, 0.25, 0.5], np.float32)
    base = rng.choice(vals, size=(400, 3)).astype(np.float32)
    layer = rng.choice(vals, size=(400, 3)).astype(np.float32)
    got = blend(base, layer, None, mode, 1.0)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, oracle(base, layer, 1.0, mode, 1.0), rtol=1e-6, atol=2e-6)
    if mode not in UNBOUNDED:
        assert got.min() >= 0.0 and got.max() <= 1.0


def test_unbounded_modes_pass_emission_through():
    assert one("multiply", [5, 2, -1e-7], [0.5, 0.5, 0.5]).tolist() == pytest.approx(
        [2.5, 1.0, -5e-8])
    assert one("add", [5, 0.5, 0], [1, 0.7, 0]).tolist() == pytest.approx([6, 1.2, 0])
    assert one("subtract", [0.2, 1, 5], [0.5, 0.5, 1]).tolist() == pytest.approx([-0.3, 0.5, 4])
    assert one("lighten", [5, 0, 0], [1, 0, 0]).tolist() == pytest.approx([5, 0, 0])
    assert one("normal", [0, 0, 0], [7, -1e-7, 0]).tolist() == pytest.approx([7, -1e-7, 0])
    # bounded modes see clamped inputs: screen(5 -> 1, 0.5) = 1.
    assert one("screen", [5, 5, 5], [0.5, 0.5, 0.5]).tolist() == [1, 1, 1]


def test_huge_values_saturate_instead_of_overflowing():
    big = np.full((1, 3), 3e38, np.float32)
    for mode in ("add", "multiply", "subtract"):
        got = blend(big, -big if mode == "subtract" else big, None, mode, 1.0)
        assert np.isfinite(got).all()


def test_rejects_bad_arguments():
    base = np.zeros((4, 3), np.float32)
    with pytest.raises(ValueError, match="unknown blend mode"):
        blend(base, base, None, "linear_light", 1.0)
    with pytest.raises(ValueError, match="opacity"):
        blend(base, base, None, "normal", 1.5)
    with pytest.raises(ValueError, match="opacity"):
        blend(base, base, None, "normal", float("nan"))
    with pytest.raises(ValueError, match="shape"):
        blend(base, np.zeros((3, 3), np.float32), None, "normal", 1.0)


# ---- layers node ---------------------------------------------------------------------------

def make_stack(rng, n, count):
    inputs, entries = {}, []
    for i in range(count):
        inputs[f"layers[{i}].input"] = (rng.random((n, 3)) * 1.2 - 0.05).astype(np.float32)
        inputs[f"layers[{i}].mask"] = rng.random(n).astype(np.float32)
        entries.append({"mode": BLEND_MODES[int(rng.integers(len(BLEND_MODES)))],
                        "opacity": float(rng.random())})
    return inputs, entries


def successive(base, inputs, entries):
    acc = base
    for i, e in enumerate(entries):
        acc = blend(acc, inputs[f"layers[{i}].input"], inputs[f"layers[{i}].mask"], e["mode"],
                    e["opacity"])
    return acc


def test_layers_equals_successive_blends_and_oracle():
    rng = np.random.default_rng(99)
    ctx = grid_context(16, 12)
    base = rng.random((ctx.n, 3)).astype(np.float32)
    inputs, entries = make_stack(rng, ctx.n, 2 * len(BLEND_MODES))
    for i, mode in enumerate(BLEND_MODES):  # every mode appears
        entries[i]["mode"] = mode
    base_copy = base.copy()
    got = adapter("layers")(ctx, {"base": base, **inputs}, {"layers": entries})["color"]
    np.testing.assert_array_equal(base, base_copy)  # the input is not modified
    np.testing.assert_array_equal(got, successive(base, inputs, entries))
    ref = base.astype(np.float64)
    for i, e in enumerate(entries):
        ref = oracle(ref.astype(np.float32), inputs[f"layers[{i}].input"],
                     inputs[f"layers[{i}].mask"], e["mode"], e["opacity"])
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_layers_empty_stack_returns_base_copy():
    ctx = grid_context(4, 4)
    base = np.full((ctx.n, 3), 0.3, np.float32)
    got = adapter("layers")(ctx, {"base": base}, {"layers": []})["color"]
    np.testing.assert_array_equal(got, base)
    assert got is not base


def test_layers_500_deep_is_finite():
    rng = np.random.default_rng(5)
    ctx = grid_context(32, 32)
    base = (rng.random((ctx.n, 3)) * 3 - 0.5).astype(np.float32)
    inputs, entries = make_stack(rng, ctx.n, 500)
    got = adapter("layers")(ctx, {"base": base, **inputs}, {"layers": entries})["color"]
    assert got.shape == (ctx.n, 3) and np.isfinite(got).all()
    np.testing.assert_array_equal(got[:64], successive(base[:64], {
        k: v[:64] for k, v in inputs.items()}, entries))


# ---- concurrency ---------------------------------------------------------------------------

def test_concurrent_calls_equal_sequential():
    rng = np.random.default_rng(3)
    ctx = grid_context(160, 128)  # above the parallel chunk threshold
    base = special_colours(rng, ctx.n)
    inputs, entries = make_stack(rng, ctx.n, 6)
    jobs = [("blend", {"base": base, "layer": inputs["layers[0].input"],
                       "mask": inputs["layers[0].mask"]}, {"mode": m, "opacity": 0.7})
            for m in ("soft_light", "hue", "color_dodge", "luminosity")]
    jobs += [("layers", {"base": base, **inputs}, {"layers": entries})] * 4
    expected = [adapter(t)(ctx, i, p)["color"] for t, i, p in jobs]
    results = [None] * len(jobs)
    barrier = threading.Barrier(len(jobs))

    def work(k):
        barrier.wait()
        t, i, p = jobs[k]
        results[k] = adapter(t)(ctx, i, p)["color"]

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(jobs))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for got, want in zip(results, expected, strict=True):
        np.testing.assert_array_equal(got, want)


def test_node_declarations():
    spec = REGISTRY["blend"]
    assert spec.param("mode").choices == BLEND_MODES and spec.param("mode").default == "normal"
    assert (spec.param("opacity").min, spec.param("opacity").max) == (0.0, 1.0)
    assert [i.name for i in spec.inputs] == ["base", "layer", "mask"]
    stack = REGISTRY["layers"].param("layers")
    assert stack.kind == "stack" and stack.default == []
    assert REGISTRY["layers"].outputs[0].name == "color"


def test_clip_color_grey_degenerate_cases_are_finite():
    # ClipColor divides by (l - n) / (x - l), zero for a grey outside [0, 1]. An exact grey gets
    # what the spec's step gives a minimum channel (0) / maximum channel (1).
    from texgraph.kernels.blend import _clip_color, _lum

    for v, want in ((-1e-9, 0.0), (1.5, 1.0)):
        assert _lum(v, v, v) == v  # the divisor really is zero here
        assert _clip_color(v, v, v) == (want, want, want)
    near = _clip_color(-1e-9, -1e-9 + 1e-12, 1.0 + 1e-9)
    assert all(math.isfinite(c) for c in near)
