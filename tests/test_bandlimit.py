"""Band-limited evaluation and supersampling, in bakes and in previews.

References are independent of the code path under test: neighbouring ray hits (footprints),
block averages of a finer render (supersampling), exact disc coverage computed here in
float64 (coverage alpha), and 256-sample-per-pixel point-sampled renders / bakes (16 x 16
stratified sub-samples, antialias off) for "band-limited is closer than point sampling".
Errors are RMSE over pixels fully covered in both images. No wall-clock asserts: the speed
side of the trade-off is reported by bench/accuracy.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import tap_rule

import texgraph
from texgraph import noise
from texgraph.core.context import EvalContext
from texgraph.core.engine import Engine
from texgraph.renderer import load_scene, render_scene

RECEDING_PLANE = {"geometry": "plane", "camera": {"position": [0.0, -1.7, 0.5],
                                                  "target": [0.0, 0.6, 0.0], "fov": 40.0},
                  "lights": [], "background": 0.0}
DISTANT_SPHERE = {"geometry": "sphere", "camera": {"position": [0.0, 0.0, 20.0], "fov": 30.0},
                  "lights": [], "background": 0.0}
PLANE_SIZE, SPHERE_SIZE, BAKE_SIZE, REF_SS = (64, 48), (64, 64), (40, 40), 16

# node type -> params; values land in [0, ~2] so they can drive emission directly
FRACTALS = {"perlin": {"scale": 64.0}, "fbm": {"scale": 8.0, "octaves": 8.0},
            "turbulence": {"scale": 8.0, "octaves": 8.0},
            "ridged": {"scale": 8.0, "octaves": 8.0},
            "marble": {"scale": 8.0, "octaves": 8.0}}
PATTERNS = {"wood": {"scale": 3.0, "rings": 20.0}, "checker": {"scale": 30.0},
            "bricks": {"scale": 20.0}}


def graph(node_type: str, antialias: str, params: dict) -> texgraph.Graph:
    nodes = {"n": {"type": node_type, "params": dict(params, antialias=antialias)}}
    out = "n.mask" if node_type == "bricks" else "n"
    if node_type in ("fbm", "perlin"):  # signed: shift into emission's [0, inf) linearly
        nodes["r"] = {"type": "remap", "inputs": {"value": "n"},
                      "params": {"in_min": -2.0, "in_max": 2.0, "clamp": False}}
        out = "r"
    return texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": {"emission": out}})


def render(g, scene, size, ss=1, output="linear"):
    return texgraph.render(g, scene, *size, supersample=ss, output=output, engine=Engine())


def rmse_covered(img, ref) -> float:
    m = (img[..., 3] >= 1.0) & (ref[..., 3] >= 1.0)
    assert m.sum() > 50
    return float(np.sqrt(np.mean((img[..., :3] - ref[..., :3])[m] ** 2)))


class Recorder:
    """An ``evaluate`` callback that keeps every context and returns a constant emission."""

    def __init__(self):
        self.ctxs = []

    def __call__(self, ctx, channels):
        self.ctxs.append(ctx)
        out = {"emission": np.full((ctx.n, 3), 0.5, np.float32),
               "opacity": np.ones(ctx.n, np.float32)}
        return {c: out[c] for c in channels}, {}


# --- footprints reach the nodes -------------------------------------------------------------

def test_preview_footprint_is_the_distance_to_the_neighbouring_hits():
    """On a plane the ray-differential footprint is exact: the next pixel's hit."""
    scene = load_scene({"geometry": "plane", "lights": [], "camera": {
        "position": [0.0, -0.6, 0.7], "target": [0.0, 0.1, 0.0], "fov": 30.0}})
    w, h = 40, 30
    rec = Recorder()
    render_scene(scene, w, h, rec)
    ctx = rec.ctxs[0]
    assert ctx.grid == (h, w)  # every pixel hits the plane
    p = ctx.p.reshape(h, w, 3)
    dx = np.linalg.norm(p[:-1, 1:] - p[:-1, :-1], axis=2)
    dy = np.linalg.norm(p[1:, :-1] - p[:-1, :-1], axis=2)
    ref = np.maximum(dx, dy)
    got = ctx.dp_width.reshape(h, w)[:-1, :-1].astype(np.float64)
    # forward differences vs derivatives at the pixel: equal up to the second-order term
    np.testing.assert_allclose(got, ref, rtol=0.05)
    assert ref.max() / ref.min() > 2  # the footprint really varies across the image

    rec4 = Recorder()
    render_scene(scene, w, h, rec4, supersample=4)
    sub = rec4.ctxs[0].dp_width.reshape(h * w, 16).astype(np.float64)
    np.testing.assert_allclose(sub.mean(axis=1), ctx.dp_width / 4.0, rtol=0.05)


def test_band_limited_octaves_fade_smoothly_with_the_footprint():
    """No pops while zooming: fbm changes by a small step for a small footprint change."""
    p = np.random.default_rng(3).uniform(-20, 20, (64, 3))
    steps = {}
    for k in (400, 800):
        fws = np.geomspace(1e-4, 4.0, k)
        vals = np.stack([noise.fbm3(p, octaves=12.0, footprint=f, precision="double")
                         for f in fws])
        assert np.isfinite(vals).all()
        # everything faded at a footprint of 4 cells (lattice frequency 1 at f d = 2**2)
        assert np.abs(vals[-1]).max() < 1e-12
        steps[k] = np.abs(np.diff(vals, axis=0)).max()
        # octave i's weight has slope <= 1.5 in log2(1 / footprint) (measured max 0.9),
        # |noise| <= 1
        dlog = np.log2(fws[1] / fws[0])
        assert steps[k] <= 1.5 * dlog * sum(0.5 ** i for i in range(12))
    assert steps[800] < 0.6 * steps[400]  # continuous: refining the zoom halves the steps


# --- supersampled previews ------------------------------------------------------------------

def test_supersampled_preview_is_the_block_average_of_a_finer_render():
    """A checker whose cells are exactly 2 sub-pixels wide is constant inside every jitter
    stratum, so n x n jittered sub-samples must give the n x n block mean of an (n W, n H)
    render: exact up to float rounding."""
    w, n = 12, 3
    g = texgraph.load({"texgraph": 1, "nodes": {
        "c": {"type": "checker", "params": {"scale": w * n / 4.0, "antialias": "off",
                                            "offset": [0.0, 0.0, 0.5]}},
        "col": {"type": "mix", "inputs": {"factor": "c"},
                "params": {}}}, "outputs": {"diffuse": "col"}})
    scene = {"geometry": "plane", "camera": {"projection": "orthographic"},
             "lights": [{"type": "ambient", "intensity": 0.2},
                        {"type": "directional", "direction": [0.3, -0.2, -1.0]}]}
    fine = render(g, scene, (w * n, w * n))
    ref = fine.reshape(w, n, w, n, 4).mean(axis=(1, 3))
    got = render(g, scene, (w, w), ss=n)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert got[..., :3].std() > 0.03  # the pattern is resolved, not a flat average

    srgb = render(g, scene, (w, w), ss=n, output="srgb8")  # tone map after the average
    x = np.clip(got[..., :3].astype(np.float64), 0.0, 1.0)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    assert np.abs(srgb[..., :3] - np.floor(255 * enc + 0.5)).max() <= 1
    assert (srgb[..., 3] == 255).all()


def test_supersampled_alpha_is_the_pixel_coverage():
    """Orthographic unit sphere: alpha against the exact disc area in each pixel (float64,
    64 x 64 points per pixel), much closer than one sample per pixel."""
    w = 24
    scene = {"geometry": "sphere", "camera": {"projection": "orthographic",
                                              "extent": [1.1, 1.1]}, "lights": []}
    g = texgraph.load({"texgraph": 1, "nodes": {}, "outputs": {"emission": [1.0, 1.0, 1.0]}})
    k = 64
    t = (np.arange(w * k) + 0.5) / (w * k)
    x = -1.1 + 2.2 * t
    inside = (x[None, :] ** 2 + x[::-1, None] ** 2) < 1.0
    exact = inside.reshape(w, k, w, k).mean(axis=(1, 3))
    errs = {}
    for n in (1, 4):
        a = render(g, scene, (w, w), ss=n)[..., 3].astype(np.float64)
        errs[n] = np.abs(a - exact)
    assert errs[4].max() < 0.2 and errs[4].mean() < 0.25 * errs[1].mean()
    a8 = render(g, scene, (w, w), ss=8)[..., 3].astype(np.float64)
    assert abs(a8.sum() - exact.sum()) < 2e-3 * exact.sum()


@pytest.mark.parametrize("bad", [0, 17, 2.5, True])
def test_supersample_argument_is_checked(bad):
    with pytest.raises(ValueError, match="supersample"):
        render_scene(load_scene(None), 8, 8, Recorder(), supersample=bad)


def test_supersample_ray_budget_is_enforced():
    with pytest.raises(ValueError, match="rays"):
        render_scene(load_scene(None), 4096, 4096, Recorder(), supersample=2)


# --- band-limited evaluation is closer to the 256 spp reference than point sampling --------

def _closer(node_type, params, where):
    off, auto = graph(node_type, "off", params), graph(node_type, "auto", params)
    if where == "bake":
        ref = texgraph.bake(off, *BAKE_SIZE, supersample=REF_SS, engine=Engine())["emission"]
        e_off, e_auto = (float(np.sqrt(np.mean(
            (texgraph.bake(gr, *BAKE_SIZE, engine=Engine())["emission"] - ref) ** 2)))
            for gr in (off, auto))
    else:
        scene, size = ((RECEDING_PLANE, PLANE_SIZE) if where == "plane"
                       else (DISTANT_SPHERE, SPHERE_SIZE))
        ref = render(off, scene, size, REF_SS)
        e_off, e_auto = (rmse_covered(render(gr, scene, size), ref) for gr in (off, auto))
    assert e_auto < e_off, (node_type, where, e_auto, e_off)


CASES = [pytest.param(t, p, where, id=f"{t}-{where}")
         for where in ("sphere", "plane", "bake")
         for t, p in {**FRACTALS, **PATTERNS}.items()]


@pytest.mark.parametrize("node_type,params,where", CASES)
def test_band_limited_is_closer_to_the_256spp_reference(node_type, params, where):
    _closer(node_type, params, where)


# --- marble's vein filter against its formula ------------------------------------------------

def _fade(x):
    """texgraph/kernels/octave_fade.py's octave weight at x = log2(f d), written out: the
    RMS a box of side d keeps of an octave, 1 / sqrt(1 + (f d / 0.837)^2), taken to 1 below
    x = -3 and to 0 at x = 2 by smoothsteps one unit wide."""
    def sm(t):
        t = np.clip(t, 0.0, 1.0)
        return t * t * (3 - 2 * t)
    rms = 1.0 / np.sqrt(1.0 + (2.0 ** np.minimum(x, 60.0) / 0.837) ** 2)
    return (1.0 - (1.0 - rms) * sm(x + 3.0)) * sm(2.0 - x)


def _marble_reference(ctx, s):
    """tap_rule.marble on the context's geometry (scale s, direction x), and the samples it
    covers (blocks without taps)."""
    mx = np.eye(3) * s
    L, S, a2, b2 = tap_rule.axes64(mx, *(np.asarray(a, np.float64) for a in (
        ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)), ctx.dp_width.astype(np.float64), s)
    return tap_rule.marble(np.asarray(ctx.p, np.float64) * s, L, S, a2, b2, 8.0)


def test_marble_filter_is_its_formula_in_previews_bakes_and_bare_points():
    """Where a block has no taps (kernels/fractal_taps.py), marble is its one-sine formula
    (tests/tap_rule.py); the blocks with taps are checked against supersampled renders
    (test_band_limited_is_closer_to_the_256spp_reference, tests/test_filtering.py)."""
    g = graph("marble", "auto", FRACTALS["marble"])
    rec = Recorder()
    render_scene(load_scene(RECEDING_PLANE), 64, 48, rec)
    c = rec.ctxs[0]  # its footprints / 16: the top octaves near the pixel frequency
    fine = EvalContext(c.uv, c.p, c.duv_dx / 16, c.duv_dy / 16, c.dp_width / 16, c.dpdu, c.dpdv,
                       c.time, None, c.key + "/16")
    ctxs = {"preview": fine, "bake": texgraph.core.context.grid_context(384, 384)}
    rng = np.random.default_rng(4)
    pts = rng.uniform(-3, 3, (500, 3))
    # a footprint without tangents, as wide as the top octave's pixel frequency
    ctxs["points"] = texgraph.core.context.points_context(pts[:, :2], pts, dp_width=np.full(
        500, 2.0e-3))
    for name, ctx in ctxs.items():
        got = texgraph.evaluate(g, ctx, ["emission"], engine=Engine())[0]["emission"][:, 0]
        ref, covered = _marble_reference(ctx, 8.0)
        assert covered.sum() >= 0.25 * ctx.n, name
        assert np.abs(got - ref)[covered].max() < 2e-5, name
        point = texgraph.evaluate(graph("marble", "off", FRACTALS["marble"]), ctx,
                                  ["emission"], engine=Engine())[0]["emission"][:, 0]
        assert np.abs(got - point)[covered].max() > 1e-3, name  # the filter did something


def test_marble_bake_equals_the_same_samples_as_plain_points():
    """The bake path computes one filter factor for its broadcast footprint; the per-sample
    path must agree on the same samples."""
    g = graph("marble", "auto", FRACTALS["marble"])
    ctx = texgraph.core.context.grid_context(24, 20)
    flat = texgraph.core.context.points_context(
        ctx.uv, ctx.p, duv_dx=np.array(ctx.duv_dx), duv_dy=np.array(ctx.duv_dy),
        dp_width=np.array(ctx.dp_width), dpdu=np.array(ctx.dpdu), dpdv=np.array(ctx.dpdv))
    a, b = (texgraph.evaluate(g, c, ["emission"], engine=Engine())[0]["emission"]
            for c in (ctx, flat))
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_marble_beyond_the_fast_sine_range_uses_libm():
    """Phases past fastmath.SIN_LIMIT (huge coordinates) take np.sin: still the formula."""
    from texgraph.kernels.fastmath import SIN_LIMIT

    p = np.array([[1e8, 2.5e7, -3e6], [-7e7, 1.0, 2.0], [0.3, 0.2, 0.1]])
    ctx = texgraph.core.context.points_context(p[:, :2], p)
    g = graph("marble", "off", FRACTALS["marble"])
    got = texgraph.evaluate(g, ctx, ["emission"], engine=Engine())[0]["emission"][:, 0]
    q = p * 8.0
    phase = 5.0 * q[:, 0] + 4.0 * noise.turbulence3(q, octaves=8.0, precision="double")
    assert (np.abs(phase[:2]) > SIN_LIMIT).all()
    np.testing.assert_allclose(got, 0.5 + 0.5 * np.sin(phase), atol=2e-5)


def test_marble_renders_without_scipy():
    """numba's matrix products need scipy's BLAS (a dev-only dependency): kernels must not use
    them. A process with scipy hidden renders band-limited marble, scaled and anisotropic."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['scipy'] = None\n"
            "import texgraph\n"
            "for xyz in ([1.0, 1.0, 1.0], [1.0, 2.5, 0.5]):\n"
            "    g = texgraph.load({'texgraph': 1, 'nodes': {'m': {'type': 'marble', 'params': "
            "{'scale_xyz': xyz, 'rotation': [10.0, 20.0, 30.0]}}}, 'outputs': {'diffuse': 'm'}})\n"
            "    texgraph.render(g, None, 48, 48)\n"
            "    texgraph.bake(g, 16, 16)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]
