"""The row kernels of the analytic shapes' geometry pass (texgraph/kernels/primary.py,
shapesurface.surface_rows): rays generated in the kernel from the camera frame against the
ray arrays camera.py defines, the whole pass against the NumPy statement of
tests/test_geometry_kernel.py on hard cameras, and the torus intersection (sphere tracing
finished by Newton's method) against a dense-sampling root finder of the torus quartic."""

from __future__ import annotations

import numpy as np
import pytest
from test_geometry_kernel import numpy_pass

from texgraph.kernels import primary
from texgraph.renderer import load_scene
from texgraph.renderer.camera import rotation_matrix, setup_camera
from texgraph.renderer.geometry import MAX_DP, MAX_DUV, _shape_params, build_pass, object_frame
from texgraph.renderer.raycast import CASTERS
from texgraph.renderer.scene import Camera, SceneError

SHAPES = ["sphere", "plane", "cube", "torus", "sphere_grid"]


def _cast_both(shape: str, camera: dict, w: int, h: int):
    """(t, prim, inside) of pixel-centre rays generated in the kernel and of the same rays
    as arrays (camera.py's world rays turned to object space)."""
    g = load_scene({"geometry": shape}).geometry
    cs = setup_camera(Camera(**camera), g, w, h)
    rot = rotation_matrix(g.rotation)
    prm, _ = _shape_params(g)
    m = w * h
    got = np.empty(m), np.empty(m, np.int32), np.empty(m, np.int8)
    none = np.empty((0, 3))
    primary.cast_rows(0, h, primary.KINDS[shape], prm, np.ascontiguousarray(
        object_frame(cs, rot.T)), cs.ortho, w, h, none, none, *got, np.empty(h, np.int64))
    ro, rd = cs.rays(w, h)
    ref = np.empty(m), np.empty(m, np.int32), np.empty(m, np.int8)
    CASTERS[shape](0, m, prm, ro @ rot, rd @ rot, *ref)
    return got, ref


CAMERAS = [{}, {"projection": "orthographic"}, {"fov": 0.6}, {"fov": 169.0},
           {"position": [0.0, 6.0, 1e-3]},  # looking down, nearly along up
           {"position": [0.2, -0.3, 0.1]},  # inside the closed shapes
           {"position": [0.5, 0.4, -3.0]}]  # the back (of the plane)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("camera", CAMERAS)
def test_kernel_rays_hit_what_the_ray_arrays_hit(shape, camera):
    got, ref = _cast_both(shape, camera, 61, 37)
    assert np.array_equal(got[0] > 0, ref[0] > 0)
    np.testing.assert_allclose(got[0], ref[0], rtol=1e-12, atol=1e-12)
    assert np.array_equal(got[1], ref[1]) and np.array_equal(got[2], ref[2])


HARD = [("sphere", {"fov": 0.6}), ("cube", {"fov": 169.0}), ("torus", {"fov": 169.0}),
        ("plane", {"position": [0.5, 0.4, -3.0]}),  # its back: normal flipped to the viewer
        ("cube", {"position": [0.2, -0.3, 0.1]}), ("torus", {"position": [0.0, 0.0, 1.0]}),
        ("sphere_grid", {"position": [0.0, 9.0, 1e-3]}),  # looking down, up nearly parallel
        ("torus", {"position": [0.0, 0.3, 4.0], "projection": "orthographic"}),
        ("sphere", {"position": [0.0, 0.0, 1.0 + 1e-9]})]  # just outside, every ray grazing


@pytest.mark.parametrize("shape,camera", HARD)
def test_pass_on_hard_cameras_matches_the_numpy_statement(shape, camera):
    g = load_scene({"geometry": shape}).geometry
    cam = Camera(**camera)
    gp = build_pass(g, cam, 97, 61)  # odd sizes: rows split unevenly over the threads
    ref = numpy_pass(g, cam, 97, 61)
    assert gp.n == len(ref["pix"]) > 0
    assert np.array_equal(np.flatnonzero(gp.pix2pt >= 0), ref["pix"])
    assert np.array_equal(gp.pix2pt[ref["pix"]], np.arange(gp.n))
    for name in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        got = getattr(gp.ctx, name)
        tol = 1e-12 if got.dtype == np.float64 else 2e-6 * max(1.0, np.abs(ref[name]).max())
        np.testing.assert_allclose(got, ref[name], rtol=0, atol=tol, err_msg=name)
    for name in ("normal", "tangent", "bitangent", "view", "position", "side"):
        got = getattr(gp, name)
        tol = 1e-12 if got.dtype == np.float64 else 2e-6 * max(1.0, np.abs(ref[name]).max())
        np.testing.assert_allclose(got, ref[name], rtol=0, atol=tol, err_msg=name)
    assert np.all(np.isfinite(gp.ctx.duv_dx)) and np.all(np.isfinite(gp.normal))
    assert np.abs(gp.ctx.duv_dy).max() <= MAX_DUV and gp.ctx.dp_width.max() <= MAX_DP * 1.0001
    if shape == "plane":  # seen from behind: every normal faces the viewer
        assert np.all(np.einsum("ij,ij->i", gp.normal, gp.view) > 0) and np.all(gp.side < 0)


def test_view_along_up_is_a_clear_error():
    g = load_scene({"geometry": "sphere"}).geometry
    with pytest.raises(SceneError, match="up"):
        build_pass(g, Camera(position=[0.0, 5.0, 0.0]), 16, 16)


def _quartic_first_root(o, d, big, small, t_far):
    """First root of the torus quartic along o + t d by dense sampling and bisection, and
    the smallest |quartic| seen on the way (for telling grazing rays apart); NumPy only."""
    def f(t):
        p = o[None, :] + t[:, None] * d[None, :]
        s = (p * p).sum(1) + big * big - small * small
        return s * s - 4.0 * big * big * (p[:, 0] ** 2 + p[:, 2] ** 2)

    ts = np.linspace(1e-6, t_far, 40001)
    v = f(ts)
    change = np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))
    if len(change) == 0:
        return -1.0, np.abs(v).min()
    a, b = ts[change[0]], ts[change[0] + 1]
    fa = f(np.array([a]))[0]
    for _ in range(200):
        mid = 0.5 * (a + b)
        fm = f(np.array([mid]))[0]
        if np.sign(fm) == np.sign(fa):
            a, fa = mid, fm
        else:
            b = mid
    return 0.5 * (a + b), 0.0


@pytest.mark.parametrize("big,small", [(1.0, 0.4), (0.45, 0.4), (1.0, 0.05)])
def test_torus_hits_the_first_root_of_the_quartic(big, small):
    rng = np.random.default_rng(7)
    n = 600
    # origins around the torus (some inside the tube), aimed at points near its surface
    ang = rng.uniform(0, 2 * np.pi, n)
    aim = np.stack([np.sin(ang) * (big + rng.uniform(-1.3, 1.3, n) * small),
                    rng.uniform(-1.3, 1.3, n) * small,
                    np.cos(ang) * (big + rng.uniform(-1.3, 1.3, n) * small)], 1)
    ro = rng.normal(size=(n, 3)) * 3.0
    ro[: n // 10] = aim[: n // 10] * 0.999  # near or in the tube
    rd = aim - ro
    rd[: n // 10] = rng.normal(size=(n // 10, 3))
    t, prim, inside = np.empty(n), np.empty(n, np.int32), np.empty(n, np.int8)
    CASTERS["torus"](0, n, np.array([big, small, 0.0]), ro, rd, t, prim, inside)
    checked, exact, hits = 0, 0, 0
    for i in range(n):
        d = rd[i] / np.linalg.norm(rd[i])
        t_far = np.linalg.norm(ro[i]) + big + small
        ref, closest = _quartic_first_root(ro[i], d, big, small, t_far)
        if ref < 0 and closest < 1e-6:
            continue  # grazes within sampling error: either answer is right
        checked += 1
        assert (t[i] > 0) == (ref > 0), (i, t[i], ref)
        if ref > 0:  # sphere tracing alone stops within 1e-7 (R + r) of the surface
            assert abs(t[i] - ref) <= 1e-5, (i, t[i], ref)
            hits += 1
            exact += abs(t[i] - ref) <= 1e-10 * max(1.0, ref)  # Newton's root
    assert checked > 0.95 * n and hits > n // 3  # the rays really hit, often
    assert exact > 0.8 * hits
