"""Normal maps and bump maps against finite-difference / analytic references."""

from __future__ import annotations

import numpy as np
import pytest
from test_render_oracle import FakeEval, ortho_plane, plane_pixels, shade_ref, unit

from texgraph.core.context import DIFFERENTIAL_FRACTION
from texgraph.renderer import load_scene, render_scene

W, H = 40, 32
LIGHT = {"type": "directional", "direction": [0.4, -0.3, -1.0], "intensity": 1.0}


def _plane_ref(N, ks=0.0, n=1.0, model="phong"):
    x, y = plane_pixels(W, H)
    m = len(x)
    P = np.stack([x, y, np.zeros(m)], 1)
    V = np.tile([0.0, 0.0, 1.0], (m, 1))
    return shade_ref(N, V, P, 0.8, ks, n, 0.0, 0.0, [LIGHT], model).reshape(H, W, 3)


def _uv():
    x, y = plane_pixels(W, H)
    return (x + 1) / 2, (y + 1) / 2


@pytest.mark.parametrize("model", ["phong", "blinn-phong"])
def test_normal_map_on_plane(model):
    def nmap(c):
        u, v = c.uv[:, 0], c.uv[:, 1]
        return np.stack([0.4 * np.sin(6 * u), 0.3 * np.cos(5 * v), 0.8 + 0 * u], 1)

    ev = FakeEval(normal=nmap, specular=0.5, shininess=20.0)
    scene = ortho_plane(lights=[LIGHT], model=model)
    img, _ = render_scene(load_scene(scene), W, H, ev, graph_channels=frozenset({"normal"}))
    u, v = _uv()
    N = unit(np.stack([0.4 * np.sin(6 * u), 0.3 * np.cos(5 * v), 0.8 + 0 * u], 1))
    np.testing.assert_allclose(img[..., :3], _plane_ref(N, 0.5, 20.0, model), rtol=1e-4,
                               atol=1e-5)
    # not in graph_channels -> the normal channel is neither requested nor used
    img2, st = render_scene(load_scene(scene), W, H, ev)
    assert "normal" not in st["channels_requested"]
    np.testing.assert_allclose(img2[..., :3], _plane_ref(np.tile([0, 0, 1.0], (W * H, 1)),
                                                         0.5, 20.0, model), rtol=1e-5)


def test_degenerate_normal_map_values():
    scene = load_scene(ortho_plane(lights=[LIGHT]))
    flat = _plane_ref(np.tile([0, 0, 1.0], (W * H, 1)))
    # (0.5, 0.5, 0.5) texels decode to the zero vector; (0, 0, -1) points into the surface
    # and clamps to zero too: both fall back to the geometric normal
    for vec in ((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, 1e-9)):
        img, _ = render_scene(scene, W, H, FakeEval(normal=vec),
                              graph_channels=frozenset({"normal"}))
        np.testing.assert_allclose(img[..., :3], flat, rtol=1e-5)
    # (1, 0, -1): z clamps to 0 -> N = T, tangent to the surface and perpendicular to V;
    # documented fix: bend towards V until N.V = 1e-3
    img, _ = render_scene(scene, W, H, FakeEval(normal=(1.0, 0.0, -1.0)),
                          graph_channels=frozenset({"normal"}))
    bent = unit(np.array([1.0, 0.0, 1e-3]))
    np.testing.assert_allclose(img[..., :3], _plane_ref(np.tile(bent, (W * H, 1))),
                               rtol=1e-4, atol=1e-6)


def _sphere_p(u, v):
    phi, theta = 2 * np.pi * (u - 0.5), np.pi * (1 - v)
    return np.stack([np.sin(theta) * np.sin(phi), np.cos(theta),
                     np.sin(theta) * np.cos(phi)], -1)


def _visible(img):
    a = img[..., 3].reshape(-1)
    return img[..., :3].reshape(-1, 3)[a > 0]


def test_normal_map_on_sphere_uses_the_uv_tangent_frame():
    cam = {"position": [0.0, 0.0, 6.0], "fov": 30.0}
    scene = load_scene({"camera": cam, "lights": [LIGHT], "model": "phong"})
    ts = np.array([0.45, -0.3, 0.84])
    ev = FakeEval(normal=tuple(ts), specular=0.0)
    img, _ = render_scene(scene, 64, 64, ev, graph_channels=frozenset({"normal"}))
    ctx = ev.calls[0][0]
    u, v = ctx.uv[:, 0], ctx.uv[:, 1]
    h = 1e-6  # frame from central finite differences of the documented parameterisation
    T = unit(_sphere_p(u + h, v) - _sphere_p(u - h, v))
    B = unit(_sphere_p(u, v + h) - _sphere_p(u, v - h))
    N = _sphere_p(u, v)
    t = unit(ts)
    Np = unit(t[0] * T + t[1] * B + t[2] * N)
    V = unit(np.array(cam["position"]) - N)
    ok = (np.einsum("ij,ij->i", Np, V) > 0.01) & (np.hypot(N[:, 0], N[:, 2]) > 0.05)
    ref = shade_ref(Np, V, N, 0.8, 0.0, 1.0, 0.0, 0.0, [LIGHT])
    got = _visible(img)
    assert ok.sum() > 0.9 * len(ok)
    np.testing.assert_allclose(got[ok], ref[ok], rtol=2e-4, atol=2e-5)


def _height_uv(c):
    u, v = c.uv[:, 0], c.uv[:, 1]
    return 0.05 * np.sin(2 * np.pi * 2 * u) * np.sin(2 * np.pi * 3 * v)


@pytest.mark.parametrize("step", [1e-3, 0.0])
def test_bump_on_plane_matches_finite_differences(step):
    scene = load_scene(ortho_plane(lights=[LIGHT], bump_strength=1.5, bump_step=step))
    ev = FakeEval(height=_height_uv)
    img, st = render_scene(scene, W, H, ev, graph_channels=frozenset({"height"}))
    stack = [c for c, ch in ev.calls if ch == ("height",)]
    assert len(stack) == 1 and stack[0].n == 3 * W * H
    u, v = _uv()
    d = step if step > 0 else max(1.0 / W, 1.0 / H) * DIFFERENTIAL_FRACTION  # of the footprint

    def hf(uu, vv):
        return 0.05 * np.sin(2 * np.pi * 2 * uu) * np.sin(2 * np.pi * 3 * vv)

    # p = (2u - 1, 2v - 1, 0): |dp/du| = |dp/dv| = 2
    gt = (hf(u + d, v) - hf(u, v)) / (2 * d)
    gb = (hf(u, v + d) - hf(u, v)) / (2 * d)
    N = unit(np.stack([-1.5 * gt, -1.5 * gb, np.ones_like(u)], 1))
    np.testing.assert_allclose(img[..., :3], _plane_ref(N), rtol=1e-3, atol=1e-4)
    # and, for the small step, close to the analytic derivative
    if step:
        ga = 0.05 * 2 * np.pi * 2 * np.cos(4 * np.pi * u) * np.sin(6 * np.pi * v) / 2
        gba = 0.05 * 2 * np.pi * 3 * np.sin(4 * np.pi * u) * np.cos(6 * np.pi * v) / 2
        Na = unit(np.stack([-1.5 * ga, -1.5 * gba, np.ones_like(u)], 1))
        np.testing.assert_allclose(img[..., :3], _plane_ref(Na), atol=5e-3)


def test_solid_bump_on_sphere_is_the_surface_gradient():
    grad = np.array([0.1, 0.2, -0.05])
    cam = {"position": [0.0, 0.0, 6.0]}
    scene = load_scene({"camera": cam, "lights": [LIGHT], "model": "phong",
                        "bump_strength": 2.0, "bump_step": 1e-3})
    ev = FakeEval(height=lambda c: c.p @ grad, specular=0.0)
    img, _ = render_scene(scene, 64, 64, ev, graph_channels=frozenset({"height"}))
    N = ev.calls[0][0].p
    g_surf = grad - (N @ grad)[:, None] * N
    Np = unit(N - 2.0 * g_surf)
    V = unit(np.array(cam["position"]) - N)
    ok = (np.einsum("ij,ij->i", Np, V) > 0.01) & (np.hypot(N[:, 0], N[:, 2]) > 0.02)
    ref = shade_ref(Np, V, N, 0.8, 0.0, 1.0, 0.0, 0.0, [LIGHT])
    np.testing.assert_allclose(_visible(img)[ok], ref[ok], rtol=1e-3, atol=1e-4)


def test_back_side_of_plane_and_bump():
    # seen from behind, the plane's normal faces the viewer (two-sided); a raised bump on the
    # front is a dent from behind (the surface gradient keeps its world direction)
    cam = {"projection": "orthographic", "position": [0.0, 0.0, -3.0]}
    light = {"type": "directional", "direction": [0.3, 0.2, 1.0]}
    scene = load_scene(ortho_plane(lights=[light], camera=cam, bump_strength=1.0,
                                   bump_step=1e-3))
    ev = FakeEval(height=lambda c: 0.3 * c.p[:, 0], specular=0.0)
    img, _ = render_scene(scene, 16, 16, ev, graph_channels=frozenset({"height"}))
    Nf = unit(np.array([-0.3, 0.0, 1.0]))  # front normal of h = 0.3 x
    ref = 0.8 * max(float(-Nf @ unit(-np.array(light["direction"]))), 0.0)
    np.testing.assert_allclose(img[..., 0], ref, rtol=1e-4)
