"""The analytic shapes' geometry pass (texgraph/kernels/shapesurface.py, one numba pass per
hit) against a NumPy statement of the same formulas in float64: the exact surface point,
uv, frame, world transforms and ray-differential footprints (texgraph/renderer/geometry.py's
module doc), for every shape, perspective and orthographic, rotated, supersampled."""

from __future__ import annotations

import numpy as np
import pytest

from texgraph.renderer import load_scene
from texgraph.renderer.camera import rotation_matrix, setup_camera
from texgraph.renderer.geometry import _CUBE, MAX_DP, MAX_DUV, _footprint, build_pass
from texgraph.renderer.raycast import CASTERS
from texgraph.renderer.scene import Camera

TWO_PI = 2.0 * np.pi


def _sphere(q):
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z = q.T
    cos_t, sin_t, phi = np.clip(y, -1, 1), np.hypot(x, z), np.arctan2(x, z)
    uv = np.stack([0.5 + phi / TWO_PI, 1.0 - np.arccos(cos_t) / np.pi], 1)
    t = np.stack([np.cos(phi), 0 * x, -np.sin(phi)], 1)
    b = np.stack([-cos_t * np.sin(phi), sin_t, -cos_t * np.cos(phi)], 1)
    return q, uv, q, t, b, TWO_PI * sin_t, np.full_like(x, np.pi)


def shape_frame(g, p, prim, centres):
    """(context p, uv, N, T, B, |dp/du|, |dp/dv|) of analytic shape g at points p."""
    if g.type in ("sphere", "sphere_grid"):
        return _sphere(p - centres[prim])
    if g.type == "plane":
        q = p * [1, 1, 0]
        e = np.eye(3)
        return (q, (q[:, :2] + 1) / 2, *(np.tile(e[k], (len(p), 1)) for k in (2, 0, 1)),
                np.full(len(p), 2.0), np.full(len(p), 2.0))
    if g.type == "cube":
        n, tu, tv = _CUBE[prim, 0], _CUBE[prim, 1], _CUBE[prim, 2]
        a = np.clip((p * tu).sum(1), -1, 1)
        b = np.clip((p * tv).sum(1), -1, 1)
        return (n + a[:, None] * tu + b[:, None] * tv, np.stack([(a + 1) / 2, (b + 1) / 2], 1),
                n, tu, tv, np.full(len(p), 2.0), np.full(len(p), 2.0))
    big, small = g.major_radius, g.minor_radius
    x, y, z = p.T
    phi, psi = np.arctan2(x, z), np.arctan2(y, np.hypot(x, z) - big)
    cp, sp, cs, ss = np.cos(phi), np.sin(phi), np.cos(psi), np.sin(psi)
    ring = big + small * cs
    return (np.stack([ring * sp, small * ss, ring * cp], 1),
            np.stack([0.5 + phi / TWO_PI, 0.5 + psi / TWO_PI], 1),
            np.stack([cs * sp, ss, cs * cp], 1), np.stack([cp, 0 * x, -sp], 1),
            np.stack([-ss * sp, cs, -ss * cp], 1), TWO_PI * ring, np.full_like(x, TWO_PI * small))


def numpy_pass(g, camera, w, h, ss=1):
    cs = setup_camera(camera, g, w, h)
    rot = rotation_matrix(g.rotation)
    ro_w, rd_w = cs.rays(w, h, ss)
    ro, rd = np.ascontiguousarray(ro_w @ rot), np.ascontiguousarray(rd_w @ rot)  # rot.T @ v
    diffs = [rot.T @ v for v in cs.differentials(w, h, ss)]
    prm, centres = np.zeros(3), np.zeros((1, 3))
    if g.type == "torus":
        prm[:2] = g.major_radius, g.minor_radius
    if g.type == "sphere_grid":
        prm[:] = g.rows, g.cols, g.spacing
        r, c = np.meshgrid(np.arange(g.rows), np.arange(g.cols), indexing="ij")
        centres = np.stack([(c.ravel() - (g.cols - 1) / 2) * g.spacing,
                            ((g.rows - 1) / 2 - r.ravel()) * g.spacing, 0 * r.ravel()], 1)
    m = w * h * ss * ss
    t, prim, inside = np.empty(m), np.empty(m, np.int32), np.empty(m, np.int8)
    CASTERS[g.type](0, m, prm, ro, rd, t, prim, inside)
    pix = np.flatnonzero(t > 0)
    o = np.broadcast_to(ro[pix] if len(ro) > 1 else ro, (len(pix), 3))
    d = np.broadcast_to(rd[pix] if len(rd) > 1 else rd, (len(pix), 3))
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    q, uv, n, tu, tv, lu, lv = shape_frame(g, o + t[pix, None] * dn, prim[pix], centres)
    p = q + centres[prim[pix]] if g.type == "sphere_grid" else q
    dpx, dpy = (_footprint(p, n, o, d, diffs[k], diffs[k + 1]) for k in (0, 2))

    def duv(dp):
        return np.clip(np.stack([(dp * tu).sum(1) / np.maximum(lu, 1e-12),
                                 (dp * tv).sum(1) / np.maximum(lv, 1e-12)], 1), -MAX_DUV, MAX_DUV)

    side = np.where(inside[pix] == 1, -1.0, 1.0)
    width = np.maximum(np.linalg.norm(dpx, axis=1), np.linalg.norm(dpy, axis=1))
    return {"uv": uv, "p": q, "duv_dx": duv(dpx), "duv_dy": duv(dpy), "dp_width": width,
            "dpdu": lu[:, None] * tu, "dpdv": lv[:, None] * tv,
            "normal": (n * side[:, None]) @ rot.T, "tangent": tu @ rot.T,
            "bitangent": tv @ rot.T, "view": -dn @ rot.T, "position": p @ rot.T,
            "side": side, "len_u": lu, "len_v": lv, "pix": pix}


CASES = [("sphere", {}), ("plane", {}), ("cube", {}), ("torus", {}),
         ("torus", {"position": [0.3, 2.5, 1.0]}),  # grazing, holes, the inside of the ring
         ("sphere_grid", {}), ("cube", {"projection": "orthographic"}),
         ("sphere", {"position": [0.0, 0.0, 0.5]})]  # from inside the sphere


@pytest.mark.parametrize("shape,camera", CASES)
@pytest.mark.parametrize("ss", [1, 2])
def test_kernel_pass_matches_the_numpy_statement(shape, camera, ss):
    g = load_scene({"geometry": shape}).geometry
    cam = Camera(**camera)
    gp = build_pass(g, cam, 64, 48, ss)
    ref = numpy_pass(g, cam, 64, 48, ss)
    assert gp.n == len(ref["pix"]) > 0
    assert np.array_equal(np.flatnonzero(gp.pix2pt >= 0), ref["pix"])
    for name in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        got = getattr(gp.ctx, name)
        tol = 1e-12 if got.dtype == np.float64 else 2e-6 * max(1.0, np.abs(ref[name]).max())
        np.testing.assert_allclose(got, ref[name], rtol=0, atol=tol, err_msg=name)
    for name in ("normal", "tangent", "bitangent", "view", "position", "side", "len_u",
                 "len_v"):
        got = getattr(gp, name)
        tol = 1e-12 if got.dtype == np.float64 else 2e-6 * max(1.0, np.abs(ref[name]).max())
        np.testing.assert_allclose(got, ref[name], rtol=0, atol=tol, err_msg=name)
    assert np.abs(gp.ctx.duv_dx).max() <= MAX_DUV and gp.ctx.dp_width.max() <= MAX_DP * 1.0001
