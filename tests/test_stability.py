"""Numerical stability: every hard case in one place, through the public APIs, each asserting
finite output and an error bound against a float64 reference written here.

Large coordinates. The kernels compute each lattice index ``floor(x * lac**i + shift)`` and the
fraction ``x - floor(x)`` in float64 and only then round the fraction (in [0, 1)) to float32,
so single precision does not degrade with |p|: its error is the float32 rounding of the
fade / gradient / lerp arithmetic, bounded here by 2e-6 (one noise) and 4e-6 (fractal sums)
at |p| = 1e3, 1e5 and 1e7 alike, on both signs. The references below do the same float64
split (vectorised transcriptions of Ken Perlin's ImprovedNoise and of the documented 4-D
hash), so they carry the float64 fraction exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import texgraph
from texgraph import noise
from texgraph.core.engine import Engine
from texgraph.core.errors import GraphError
from texgraph.images.imageio import sample
from texgraph.kernels.blend import blend
from texgraph.kernels.gradient_noise import KEN_PERM, OCTAVE_SHIFT
from texgraph.kernels.mipmap import build_pyramid
from texgraph.renderer import load_scene, render_scene

P1 = np.array(KEN_PERM * 2, np.int64)
INV = np.argsort(np.array(KEN_PERM))  # q: the inverse permutation (4-D hash)
T4 = (np.array(KEN_PERM) - KEN_PERM[0]) & 255  # the 4-D slice keys


# --- float64 references -------------------------------------------------------------------

def _fade(t):
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def _grad3(h, x, y, z):
    h = h & 15
    u = np.where(h < 8, x, y)
    v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
    return np.where(h & 1, -u, u) + np.where(h & 2, -v, v)


def _split(x):
    c = np.floor(x)
    return c.astype(np.int64) & 255, x - c


def perlin_ref(x, y, z):
    """Ken Perlin's ImprovedNoise (2002), float64, vectorised."""
    (X, fx), (Y, fy), (Z, fz) = _split(x), _split(y), _split(z)
    out = 0.0
    u, v, w = _fade(fx), _fade(fy), _fade(fz)
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                h = P1[P1[P1[X + i] + Y + j] + Z + k]
                g = _grad3(h, fx - i, fy - j, fz - k)
                out = out + g * np.where(i, u, 1 - u) * np.where(j, v, 1 - v) * np.where(
                    k, w, 1 - w)
    return out


def perlin4_ref(x, y, z, t):
    """The documented 4-D extension: h4 = q[(p[h] + T[W]) & 255], gradient = Perlin's
    (h4 & 15) in xyz plus +1 / -1 in w by bit 4 of h4."""
    (X, fx), (Y, fy), (Z, fz), (W, ft) = _split(x), _split(y), _split(z), _split(t)
    out = 0.0
    f = [_fade(fx), _fade(fy), _fade(fz), _fade(ft)]
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                for m in (0, 1):
                    h = P1[P1[P1[X + i] + Y + j] + Z + k]
                    h4 = INV[(P1[h] + T4[(W + m) & 255]) & 255]
                    g = _grad3(h4, fx - i, fy - j, fz - k) + np.where(h4 & 16, -1.0, 1.0) * (
                        ft - m)
                    wt = 1.0
                    for s, a in zip((i, j, k, m), f, strict=True):
                        wt = wt * np.where(s, a, 1 - a)
                    out = out + g * wt
    return out


def fractal_ref(q, mode="fbm", octaves=5.0, lac=2.0, gain=0.5, offset=1.0, feedback=2.0,
                w=None):
    """The documented fractal sums at point q (N, 3) (and w (N,) for 4-D), no band limit."""
    acc = np.zeros(len(q))
    prev = np.ones(len(q))
    f, amp = 1.0, 1.0
    for o in range(math.ceil(octaves)):
        c = [q[:, k] * f + o * OCTAVE_SHIFT[k] for k in range(3)]
        n = perlin_ref(*c) if w is None else perlin4_ref(*c, w * f)
        a = amp * min(1.0, octaves - o)
        if mode == "fbm":
            acc += a * n
        elif mode == "turbulence":
            acc += a * np.abs(n)
        else:
            wt = np.ones(len(q)) if o == 0 else np.clip(prev * feedback, 0.0, 1.0)
            s = wt * (offset - np.abs(n)) ** 2
            acc += a * s
            prev = s
        f *= lac
        amp *= gain
    return acc


def test_reference_reproduces_ken_perlins_published_value():
    assert perlin_ref(np.array(3.14), np.array(42.0), np.array(7.0)) == pytest.approx(
        0.13691995878400012, abs=1e-15)


def pts(lim, n=300, seed=0, sign=0):
    p = np.random.default_rng(seed).uniform(-lim, lim, (n, 3))
    return np.abs(p) * sign if sign else p


def evaluate_node(node_type, p, output="value", time=0.0, **params):
    """One node on points p through the engine (point sampling: zero footprints)."""
    g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": node_type, "params": params}},
                       "outputs": {"height": f"n.{output}"}})
    ctx = texgraph.points_context(np.zeros((len(p), 2)), p, time=time)
    out, _ = texgraph.evaluate(g, ctx, ["height"], engine=Engine())
    return out["height"].astype(np.float64)


LIMITS = [1e3, 1e5, 1e7]
SIGNS = [1, -1]


# --- noise and procedural nodes at large and negative coordinates ------------------------

@pytest.mark.parametrize("lim", LIMITS)
@pytest.mark.parametrize("sign", SIGNS)
def test_noise_functions_at_large_coordinates(lim, sign):
    p = pts(lim, sign=sign, seed=int(lim) % 97)
    ref = perlin_ref(p[:, 0], p[:, 1], p[:, 2])
    for prec in ("single", "double"):
        v = noise.perlin3(p, precision=prec)
        assert np.isfinite(v).all()
        assert np.abs(v - ref).max() < (2e-6 if prec == "single" else 1e-12)
    for mode, fn in (("fbm", noise.fbm3), ("turbulence", noise.turbulence3),
                     ("ridged", noise.ridged3)):
        ref = fractal_ref(p, mode, octaves=6.0)
        v = fn(p, octaves=6.0, precision="single")
        assert np.isfinite(v).all() and np.abs(v - ref).max() < 4e-6


def _node_ref(node_type, q):
    """float64 value of each node (default params) at pattern-space points q = p * scale."""
    if node_type == "perlin":
        return perlin_ref(q[:, 0], q[:, 1], q[:, 2])
    if node_type in ("fbm", "turbulence", "ridged"):
        return fractal_ref(q, node_type, octaves=5.0)
    if node_type == "wood":  # rings 8, distortion 0.1, noise_scale 2, octaves 3, grain 0.1/40
        d = fractal_ref(q * 2.0, octaves=3.0)
        grain = fractal_ref(q * np.array([2.0, 40.0, 40.0]), octaves=2.0)
        r = np.hypot(q[:, 1], q[:, 2]) + 0.1 * d
        return np.clip(0.5 - 0.5 * np.cos(2 * np.pi * 8.0 * r) + 0.1 * grain, 0.0, 1.0)
    if node_type == "marble":  # frequency 5 along x, amplitude 4, turbulence of 5 octaves
        return 0.5 + 0.5 * np.sin(5.0 * q[:, 0] + 4.0 * fractal_ref(q, "turbulence"))
    if node_type == "checker":
        return (np.floor(q).sum(axis=1) % 2 == 0).astype(np.float64)
    if node_type == "gradient":  # linear, repeat
        return q[:, 0] - np.floor(q[:, 0])
    if node_type == "bricks":  # 1 x 0.5 bricks, mortar 0.05, rows shifted by half a brick
        u, v = q[:, 0] / 1.0, q[:, 1] / 0.5
        r = np.floor(v)
        fu, fv = (u + 0.5 * r) % 1.0, v - r
        return ((fu >= 0.025) & (fu <= 0.975) & (fv >= 0.05) & (fv <= 0.95)).astype(float)
    raise KeyError(node_type)


NODE_SCALES = {"perlin": 4.0, "fbm": 4.0, "turbulence": 4.0, "ridged": 4.0, "wood": 1.0,
               "marble": 3.0, "checker": 8.0, "gradient": 1.0, "bricks": 4.0}
NODE_TOL = {"perlin": 2e-6, "fbm": 4e-6, "turbulence": 4e-6, "ridged": 4e-6, "wood": 1e-5,
            "marble": 1e-5, "checker": 0.0, "gradient": 1e-7, "bricks": 0.0}


@pytest.mark.parametrize("node_type", list(NODE_SCALES))
def test_every_procedural_node_at_large_and_negative_coordinates(node_type):
    extra = {"repeat": "repeat"} if node_type == "gradient" else {}
    for lim in LIMITS:
        for sign in SIGNS:
            p = pts(lim, n=200, sign=sign, seed=7)
            v = evaluate_node(node_type, p, "mask" if node_type == "bricks" else "value",
                              **extra)
            ref = _node_ref(node_type, p * NODE_SCALES[node_type])
            assert np.isfinite(v).all()
            err = np.abs(v - ref)
            if node_type in ("checker", "bricks"):  # exact, unless a point sits on an edge
                assert (err > 0).mean() < 0.01, (node_type, lim, sign)
            else:
                assert err.max() <= NODE_TOL[node_type] + 1e-7, (node_type, lim, sign,
                                                                 err.max())


def test_cells_single_precision_keeps_its_distances_at_large_coordinates():
    for lim in LIMITS:
        p = pts(lim, n=300, seed=3)
        f1, f2, cid = noise.cells3(p, precision="single")
        d1, d2, did = noise.cells3(p, precision="double")
        assert all(np.isfinite(a).all() for a in (f1, f2, cid))
        assert np.abs(f1 - d1).max() < 2e-6 and np.abs(f2 - d2).max() < 2e-6
        assert (f1 <= f2 + 1e-6).all() and (cid == did.astype(np.float32)).mean() > 0.99


def test_exact_lattice_integers_give_zero_noise():
    rng = np.random.default_rng(1)
    for lim in (10, 1e3, 1e7):
        p = np.round(rng.uniform(-lim, lim, (200, 3)))
        for prec in ("single", "double"):
            assert np.abs(noise.perlin3(p, precision=prec)).max() == 0.0
        near = noise.perlin3(p + 1e-9, precision="double")  # continuous through the lattice
        assert np.abs(near).max() < 1e-8
        ref = fractal_ref(p, octaves=5.0)  # higher octaves are shifted off the lattice
        assert np.abs(noise.fbm3(p, octaves=5.0, precision="single") - ref).max() < 4e-6


def test_time_1e6_animation_stays_smooth_and_precise():
    """w = time * speed at time 1e6: small, bounded frame-to-frame change and no jumps."""
    p = pts(3.0, n=100, seed=5)
    speed, dt = 0.5, 1.0 / 240.0
    ts = 1e6 + dt * np.arange(9)
    vals = np.stack([evaluate_node("fbm", p, time=t, speed=speed, scale=1.0) for t in ts])
    ref = fractal_ref(p, octaves=5.0, w=np.full(len(p), ts[0] * speed))
    assert np.isfinite(vals).all() and np.abs(vals[0] - ref).max() < 4e-6
    # |d fbm / dw| <= sum_i (gain * lac)**i * max|dn/dw|; max|dn/dw| < 4 for this noise
    d1 = np.abs(np.diff(vals, axis=0))
    assert d1.max() <= 5 * 4.0 * speed * dt
    assert (d1 > 0).mean() > 0.9  # it still moves: w kept its fraction at 5e5
    d2 = np.abs(np.diff(vals, 2, axis=0))
    assert d2.max() < 0.1 * d1.max() + 1e-6  # smooth: second differences are tiny


# --- octave counts and lacunarity ----------------------------------------------------------

def test_zero_fractional_and_maximum_octaves():
    p = pts(50.0, n=200, seed=2)
    for fn, mode in ((noise.fbm3, "fbm"), (noise.turbulence3, "turbulence"),
                     (noise.ridged3, "ridged")):
        assert np.abs(fn(p, octaves=0.0, precision="single")).max() == 0.0
        for octv in (0.25, 2.5, 7.75, float(noise.MAX_OCTAVES)):
            v = fn(p, octaves=octv, precision="single")
            ref = fractal_ref(p, mode, octaves=octv)
            assert np.isfinite(v).all() and np.abs(v - ref).max() < 1e-5, (mode, octv)
        with pytest.raises(ValueError):
            fn(p, octaves=noise.MAX_OCTAVES + 0.5)
    assert np.abs(evaluate_node("fbm", p, octaves=0.0)).max() == 0.0
    v = evaluate_node("ridged", p, octaves=float(noise.MAX_OCTAVES))
    assert np.abs(v - fractal_ref(p * 4.0, "ridged", octaves=16.0)).max() < 4e-5
    with pytest.raises(GraphError):
        evaluate_node("fbm", p, octaves=noise.MAX_OCTAVES + 1.0)


@pytest.mark.parametrize("lac", [1.0, 1.001, 1.01])
def test_lacunarity_near_one(lac):
    p = pts(10.0, n=200, seed=4)
    for fw in (None, 1e-3, 0.3):
        v = noise.fbm3(p, octaves=8.0, lacunarity=lac, footprint=fw, precision="single")
        assert np.isfinite(v).all() and np.abs(v).max() < 8.0
    ref = fractal_ref(p, octaves=8.0, lac=lac)
    v = noise.fbm3(p, octaves=8.0, lacunarity=lac, precision="single")
    assert np.abs(v - ref).max() < 1e-5
    if lac >= 1.01:  # the node's lower bound
        v = evaluate_node("fbm", p, lacunarity=lac, octaves=8.0, scale=1.0)
        assert np.abs(v - ref).max() < 1e-5


# --- shading -------------------------------------------------------------------------------

def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def blinn_ref(N, V, L, kd, ks, n, ia=0.0, ke=0.0, idl=1.0, att=1.0, model="blinn-phong"):
    """Ie + Ia ka + att (Id kd max(N.L, 0) + Is ks S) per docs/scene.md (ka = kd); S = 0 where
    N.L <= 0 or (Blinn) |L + V| ~ 0; 0^0 = 1. N is bent towards V where N.V < 1e-3."""
    N, V, L = unit(N), unit(V), unit(L)
    ndv = N @ V
    if ndv < 1e-3:
        N = unit(N + (1e-3 - ndv) * V)
    ndl = N @ L
    if ndl <= 0:
        return ke + ia * kd
    if model == "phong":
        x = max((2 * ndl * N - L) @ V, 0.0)
    else:
        h = L + V
        x = 0.0 if np.linalg.norm(h) < 1e-6 else max(N @ unit(h), 0.0)
    s = 1.0 if n == 0 else (x ** n if x > 0 else 0.0)
    return ke + ia * kd + att * idl * (kd * ndl + ks * s)


class Const:
    """evaluate callback: constant channels (overrides per call), optional normal array."""

    def __init__(self, **ch):
        self.ch = {"diffuse": 0.6, "specular": 0.4, "shininess": 20.0, "emission": 0.0,
                   "opacity": 1.0, "ambient": 0.6, **ch}

    def __call__(self, ctx, channels):
        out = {}
        for c in channels:
            v = self.ch.get(c, 0.0)
            if callable(v):
                out[c] = v(ctx)
            elif c in ("shininess", "opacity", "height", "reflectivity"):
                out[c] = np.full(ctx.n, v, np.float32)
            else:
                out[c] = np.tile(np.broadcast_to(np.asarray(v, np.float32), (3,)), (ctx.n, 1))
        return out, {}


def shade_centre(scene, ev, size=5, gc=frozenset(), output="linear", **kw):
    """Linear RGB of the centre pixel of an odd-sized render (p = (0, 0, 0) on the plane)."""
    img, _ = render_scene(load_scene(scene), size, size, ev, graph_channels=gc,
                          output=output, **kw)
    assert np.isfinite(img.astype(np.float64)).all()
    return img[size // 2, size // 2, :3].astype(np.float64)


ORTHO = {"geometry": "plane", "camera": {"projection": "orthographic"}}
V0 = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_grazing_light(model):
    for eps in (1e-3, 1e-6, 0.0):
        d = [1.0, 0.0, -eps]  # travelling almost along the surface
        scene = dict(ORTHO, model=model, lights=[{"type": "directional", "direction": d}])
        got = shade_centre(scene, Const())
        ref = blinn_ref(V0, V0, -np.array(d), 0.6, 0.4, 20.0, model=model)
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_grazing_view(model):
    """Camera almost in the plane: N.V ~ 0.01 (plain formula) and ~1e-4 (normal bent)."""
    for z in (0.05, 5e-4):
        cam = {"position": [0.0, -5.0, z], "target": [0.0, 0.0, 0.0], "fov": 1.0}
        light = {"type": "directional", "direction": [0.0, 1.0, -1.0]}
        scene = {"geometry": "plane", "camera": cam, "model": model, "lights": [light]}
        w = 9
        img, _ = render_scene(load_scene(scene), w, w, Const())
        assert np.isfinite(img).all()
        if img[w // 2, w // 2, 3] < 1.0:
            continue  # the centre ray skimmed past the square; finiteness is what matters
        V = unit(np.array(cam["position"]))
        ref = blinn_ref(V0, V, -np.array(light["direction"]), 0.6, 0.4, 20.0, model=model)
        np.testing.assert_allclose(img[w // 2, w // 2, :3], ref, rtol=2e-3, atol=1e-5)


@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_light_opposite_the_view_direction(model):
    """L = -V: the light is behind the surface for this viewer: only ambient + emission."""
    scene = dict(ORTHO, model=model, lights=[{"type": "ambient", "intensity": 0.1},
                                             {"type": "directional", "direction": [0, 0, 1]}])
    got = shade_centre(scene, Const(emission=0.05))
    np.testing.assert_allclose(got, blinn_ref(V0, V0, -V0, 0.6, 0.4, 20.0, 0.1, 0.05),
                               atol=1e-7)


def test_shininess_zero_and_1e4():
    for n in (0.0, 1e4):
        for d in ([0.0, 0.0, -1.0], [0.02, 0.0, -1.0], [0.3, 0.2, -1.0]):
            for model in ("phong", "blinn-phong"):
                scene = dict(ORTHO, model=model, lights=[{"type": "directional",
                                                          "direction": d}])
                got = shade_centre(scene, Const(shininess=n))
                ref = blinn_ref(V0, V0, -np.array(d), 0.6, 0.4, n, model=model)
                np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("decay", ["none", "inverse-linear", "inverse-square"])
def test_point_light_at_the_shaded_point(decay):
    """d = 0: L = N, the spot factor is 1, the decay distance is clamped to 1e-4."""
    coef = {"none": (1, 0, 0), "inverse-linear": (0, 1, 0), "inverse-square": (0, 0, 1)}[decay]
    att = 1.0 / (coef[0] + coef[1] * 1e-4 + coef[2] * 1e-8)
    for light in ({"type": "point", "position": [0, 0, 0], "decay": decay},
                  {"type": "spot", "position": [0, 0, 0], "direction": [1, 0, 0],
                   "decay": decay}):
        scene = dict(ORTHO, lights=[light])
        got = shade_centre(scene, Const())
        np.testing.assert_allclose(got, blinn_ref(V0, V0, V0, 0.6, 0.4, 20.0, att=att),
                                   rtol=1e-6)


@pytest.mark.parametrize("bad", ["zero", "nan", "inf", "tiny"])
def test_zero_and_non_finite_normals_from_maps_keep_the_geometric_normal(bad):
    vec = {"zero": (0.0, 0.0, 0.0), "nan": (np.nan, 0.2, 1.0), "inf": (np.inf, 0.0, 1.0),
           "tiny": (1e-30, 0.0, 0.0)}[bad]
    scene = dict(ORTHO, lights=[{"type": "directional", "direction": [0.3, -0.2, -1.0]}])
    ev = Const(normal=lambda c: np.tile(np.asarray(vec, np.float32), (c.n, 1)))
    got = shade_centre(scene, ev, gc=frozenset({"normal"}))
    ref = blinn_ref(V0, V0, -unit([0.3, -0.2, -1.0]), 0.6, 0.4, 20.0)
    np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_intensity_1e8_with_exposure_minus_20_ev():
    d = [0.3, -0.2, -1.0]
    scene = dict(ORTHO, exposure=-20.0, lights=[{"type": "directional", "direction": d,
                                                 "intensity": 1e8}])
    got = shade_centre(scene, Const())
    ref = 2.0 ** -20 * blinn_ref(V0, V0, -unit(d), 0.6, 0.4, 20.0, idl=1e8)
    np.testing.assert_allclose(got, ref, rtol=1e-5)
    for tm in ("reinhard", "aces-fitted", "none"):
        s = dict(scene, tonemap=tm)
        img, _ = render_scene(load_scene(s), 5, 5, Const(), output="srgb8")
        assert img.dtype == np.uint8 and img[2, 2, 3] == 255
    big = dict(ORTHO, lights=[{"type": "directional", "direction": d, "intensity": 1e30}])
    assert (shade_centre(big, Const()) <= np.finfo(np.float32).max).all()  # saturates


# --- blends --------------------------------------------------------------------------------

def dodge_ref(cb, cs):
    return np.where(cb == 0, 0.0, np.where(cs >= 1, 1.0, np.minimum(
        1.0, cb / np.where(cs >= 1, 1.0, 1.0 - cs))))


def burn_ref(cb, cs):
    return np.where(cb == 1, 1.0, np.where(cs <= 0, 0.0, 1.0 - np.minimum(
        1.0, (1.0 - cb) / np.where(cs <= 0, 1.0, cs))))


def soft_ref(cb, cs):
    d = np.where(cb <= 0.25, ((16 * cb - 12) * cb + 4) * cb, np.sqrt(cb))
    return np.where(cs <= 0.5, cb - (1 - 2 * cs) * cb * (1 - cb), cb + (2 * cs - 1) * (d - cb))


BOUNDED_REF = {"color_dodge": dodge_ref, "color_burn": burn_ref, "soft_light": soft_ref}


def _blend64(mode, cb, cs, opacity=1.0):
    """(1 - t) Cb + t B(clamp(Cb), clamp(Cs)) with B clamped, t = opacity (bounded modes)."""
    cb = np.asarray(cb, np.float32).astype(np.float64)
    cs = np.asarray(cs, np.float32).astype(np.float64)
    b = np.clip(BOUNDED_REF[mode](np.clip(cb, 0, 1), np.clip(cs, 0, 1)), 0, 1)
    return (1 - opacity) * cb + opacity * b


EDGE = np.array([0.0, 1e-7, 1e-4, 0.25 - 1e-7, 0.25, 0.25 + 1e-7, 0.5, 1 - 1e-4, 1 - 1e-7,
                 1.0, -1e-7, 1 + 1e-7, -0.5, 1.5], np.float32)


@pytest.mark.parametrize("mode", list(BOUNDED_REF))
@pytest.mark.parametrize("opacity", [1.0, 0.3])
def test_blend_division_edges_quarter_and_just_outside_the_unit_range(mode, opacity):
    cb, cs = (a.ravel() for a in np.meshgrid(EDGE, EDGE, indexing="ij"))
    base = np.stack([cb, cb, cb], 1)
    layer = np.stack([cs, cs, cs], 1)
    got = blend(base, layer, None, mode, opacity).astype(np.float64)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got[:, 0], _blend64(mode, cb, cs, opacity), atol=2e-6)


def test_soft_light_is_continuous_at_a_quarter():
    cb = np.float32(0.25) + np.array([-1e-6, 0.0, 1e-6], np.float32)
    got = blend(np.stack([cb] * 3, 1), np.full((3, 3), 0.9, np.float32), None, "soft_light",
                1.0)[:, 0]
    assert np.ptp(got) < 1e-5
    np.testing.assert_allclose(got, _blend64("soft_light", cb, 0.9), atol=1e-6)


def test_unbounded_modes_just_outside_the_unit_range():
    cb = EDGE.astype(np.float64)
    for mode, fn in (("multiply", np.multiply), ("add", np.add), ("subtract", np.subtract),
                     ("darken", np.minimum), ("lighten", np.maximum),
                     ("difference", lambda a, b: np.abs(a - b))):
        got = blend(np.stack([EDGE] * 3, 1), np.stack([EDGE[::-1]] * 3, 1), None, mode, 1.0)
        np.testing.assert_allclose(got[:, 0], fn(cb, cb[::-1]), atol=1e-7)


# --- image sampling ------------------------------------------------------------------------

def _image(h, w, seed=0):
    rng = np.random.default_rng(seed)
    img = rng.random((h, w, 4)).astype(np.float32)
    img[..., 3] = 1.0
    return img


def bilinear_ref(img, u, v, wrap="repeat"):
    """float64 bilinear with the documented texel convention (lower-left uv origin)."""
    h, w = img.shape[:2]
    if wrap == "repeat":
        u, v = u - np.floor(u), v - np.floor(v)
    else:
        u, v = np.clip(u, 0, 1), np.clip(v, 0, 1)
    x, y = u * w - 0.5, (1 - v) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]

    def tex(i, n):
        i = i.astype(np.int64)
        return i % n if wrap == "repeat" else np.clip(i, 0, n - 1)

    a = img.astype(np.float64)
    xi0, xi1, yi0, yi1 = tex(x0, w), tex(x0 + 1, w), tex(y0, h), tex(y0 + 1, h)
    return ((1 - fx) * (1 - fy) * a[yi0, xi0] + fx * (1 - fy) * a[yi0, xi1]
            + (1 - fx) * fy * a[yi1, xi0] + fx * fy * a[yi1, xi1])


def test_uv_at_plus_minus_1e6_samples_like_its_fraction():
    img = _image(16, 16)
    pyr = build_pyramid(img)
    f = np.random.default_rng(2).random((100, 2))
    for shift in (1e6, -1e6):
        got = sample(pyr, f + shift, filter="bilinear")
        assert np.isfinite(got).all()
        np.testing.assert_allclose(got, bilinear_ref(img, f[:, 0], f[:, 1]), atol=1e-5)
    got = sample(pyr, f + 1e6, filter="bilinear", wrap="clamp")  # far outside: the edge
    np.testing.assert_allclose(got, bilinear_ref(img, f[:, 0] * 0 + 1, f[:, 1] * 0 + 1,
                                                 "clamp"), atol=1e-6)


def test_uv_exactly_one_and_zero():
    img = _image(8, 8)
    pyr = build_pyramid(img)
    uv = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 0.5], [0.5, 1.0]])
    for wrap in ("repeat", "clamp"):
        got = sample(pyr, uv, filter="bilinear", wrap=wrap)
        np.testing.assert_allclose(got, bilinear_ref(img, uv[:, 0], uv[:, 1], wrap),
                                   atol=1e-6)
    near = sample(pyr, uv, filter="nearest", wrap="clamp")
    a = img.astype(np.float64)
    np.testing.assert_allclose(near[0], a[0, 7])  # u = v = 1: the top-right texel
    np.testing.assert_allclose(near[1], a[7, 0])  # u = v = 0: the bottom-left texel
    rep = sample(pyr, uv[:2], filter="nearest", wrap="repeat")
    # 1.0 wraps to 0.0; texel rows are half-open [j, j + 1) in (1 - v) H, so v = 0 (= 1 of
    # the next tile) falls in row H, which repeats as row 0: the same texel as v = 1
    np.testing.assert_allclose(rep[0], a[0, 0])
    np.testing.assert_allclose(rep[1], a[0, 0])


@pytest.mark.parametrize("filt", ["nearest", "bilinear", "trilinear", "anisotropic"])
def test_nan_uv_gives_the_border(filt):
    pyr = build_pyramid(_image(8, 8))
    uv = np.array([[np.nan, 0.5], [0.5, np.nan], [np.inf, 0.1], [-np.inf, np.nan]])
    dx = np.full((4, 2), 0.1)
    got = sample(pyr, uv, dx, dx, filt, border=(0.1, 0.2, 0.3, 0.4))
    np.testing.assert_allclose(got, np.tile([0.1, 0.2, 0.3, 0.4], (4, 1)), atol=1e-7)


@pytest.mark.parametrize("shape", [(1, 1), (1, 13), (13, 1), (1, 64), (5, 1)])
def test_mipmaps_of_one_by_one_and_one_by_n_images(shape):
    img = _image(*shape, seed=3)
    pyr = build_pyramid(img)
    assert pyr.level(pyr.levels - 1).shape == (1, 1, 4)
    mean = img.astype(np.float64).reshape(-1, 4).mean(axis=0)  # area averages keep the mean
    np.testing.assert_allclose(pyr.level(pyr.levels - 1)[0, 0], mean, atol=1e-6)
    uv = np.random.default_rng(0).random((50, 2))
    big = np.full((50, 2), 1e3)
    for filt in ("trilinear", "anisotropic"):
        got = sample(pyr, uv, big, big, filt)
        assert np.isfinite(got).all()
        np.testing.assert_allclose(got, np.tile(mean, (50, 1)), atol=1e-6)
    got = sample(pyr, uv, filter="bilinear")
    np.testing.assert_allclose(got, bilinear_ref(img, uv[:, 0], uv[:, 1]), atol=1e-6)


# --- graphs --------------------------------------------------------------------------------

def test_2000_node_chain_evaluates_iteratively_and_stays_accurate():
    nodes = {"n0": {"type": "constant", "params": {"value": 0.25}}}
    for k in range(1, 2000):
        nodes[f"n{k}"] = {"type": "math", "inputs": {"a": f"n{k - 1}", "b": 0.001}}
    g = texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": {"height": "n1999"}})
    out = texgraph.bake(g, 3, 2, engine=Engine())["height"]
    ref = 0.25 + 1999 * 0.001  # float32 steps: each add rounds once
    assert np.isfinite(out).all() and np.abs(out - ref).max() < 2000 * 6e-8 * 2.25
    img = texgraph.render(texgraph.load({"texgraph": 1, "nodes": nodes,
                                         "outputs": {"emission": "n1999"}}),
                          dict(ORTHO, lights=[]), 3, 3, engine=Engine())
    np.testing.assert_allclose(img[..., :3], ref, rtol=1e-4)


def test_500_input_layers_stack_with_linked_inputs_and_masks():
    nodes = {"u": {"type": "uv"}}
    layers = []
    for k in range(500):
        nodes[f"c{k}"] = {"type": "constant", "params": {"color": [k / 499, 0.5, 1 - k / 499],
                                                         "value": (k % 7) / 6}}
        layers.append({"input": f"c{k}.color", "mode": ["normal", "multiply", "screen",
                                                        "overlay"][k % 4],
                       "opacity": 0.02 + 0.9 * (k % 3) / 2, "mask": f"c{k}.value"})
    nodes["s"] = {"type": "layers", "inputs": {"base": [0.3, 0.3, 0.3]},
                  "params": {"layers": layers}}
    g = texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": {"diffuse": "s"}})
    out = texgraph.bake(g, 2, 2, engine=Engine())["diffuse"]
    acc = np.array([0.3, 0.3, 0.3])
    funcs = {"normal": lambda b, s: s, "multiply": lambda b, s: b * s,
             "screen": lambda b, s: b + s - b * s,
             "overlay": lambda b, s: np.where(b <= 0.5, 2 * b * s, 1 - 2 * (1 - b) * (1 - s))}
    for k, e in enumerate(layers):
        s = np.array([k / 499, 0.5, 1 - k / 499])
        t = e["opacity"] * ((k % 7) / 6)
        acc = (1 - t) * acc + t * funcs[e["mode"]](acc, s)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[0, 0], acc, atol=2e-5)
