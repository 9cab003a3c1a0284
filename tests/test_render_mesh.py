"""User meshes in the preview renderer: BVH casts, the mesh geometry pass, framing, caching.

The meshes are built here from numpy (MeshData directly, injected with ``with_mesh``) with
analytic uv, normals and tangents, so each one can be compared with the analytic shape it
approximates: a finely tessellated sphere with the sphere's lat-long uv, the quad [-1, 1]^2
with the plane's uv, the cube with one [0, 1]^2 uv square per face (uv seams at every edge).
Tolerances were measured on these meshes (values in the comments) and set with a margin.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
from test_render_oracle import FakeEval

from texgraph import load, render
from texgraph.kernels.bvh import PARALLEL_MIN, build_bvh
from texgraph.renderer import load_scene, render_scene
from texgraph.renderer.camera import setup_camera
from texgraph.renderer.geometry import _CUBE, CACHE, _footprint, build_pass, geometry_key
from texgraph.renderer.meshdata import MeshData
from texgraph.renderer.meshpass import with_mesh
from texgraph.renderer.scene import Camera, Mesh, Scene, SceneError

ROOT = Path(__file__).resolve().parent.parent
CHECKER = {"texgraph": 1, "nodes": {"uv": {"type": "uv"}, "chk": {
    "type": "checker", "inputs": {"p": "uv.uv"}, "params": {"scale": 8.0}}},
    "outputs": {"diffuse": "chk", "specular": [0.3, 0.3, 0.3], "shininess": 40}}
TILTED = {"texgraph": 1, "nodes": {}, "outputs": {
    "diffuse": [0.7, 0.6, 0.5], "normal": [0.35, -0.25, 0.9], "specular": [0.4, 0.4, 0.4],
    "shininess": 30}}
LIGHTS = [{"type": "ambient", "intensity": 0.05},
          {"type": "directional", "direction": [1, -1, -1]},
          {"type": "point", "position": [-2, 1, 3], "intensity": 0.5}]


def _mesh(name, positions, faces, uv=None, normals=None, tangents=None) -> MeshData:
    h = hashlib.sha256()
    for a in (positions, faces, uv, normals, tangents):
        h.update(b"-" if a is None else np.ascontiguousarray(a).tobytes())
    return MeshData(name, h.hexdigest(), np.asarray(positions, np.float64),
                    np.asarray(faces, np.int32), uv, normals, tangents)


def uv_sphere(nu=512, nv=256, tangents=True) -> MeshData:
    """Unit sphere, vertices on the lat-long grid u = i / nu, v = j / nv (seam duplicated),
    p(u, v) and uv as texgraph's sphere (geometry._sphere_frame), outward winding."""
    u, v = np.meshgrid(np.arange(nu + 1) / nu, np.arange(nv + 1) / nv)
    phi, theta = 2 * np.pi * (u - 0.5), np.pi * (1 - v)
    p = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)],
                 -1).reshape(-1, 3)
    idx = np.arange(p.shape[0]).reshape(nv + 1, nu + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1)[1:].reshape(-1, 3),  # no pole slivers
                            np.stack([a, c, d], -1)[:-1].reshape(-1, 3)])
    t = np.stack([np.cos(phi), 0 * phi, -np.sin(phi)], -1).reshape(-1, 3)
    tan = np.hstack([t, np.ones((len(t), 1))]) if tangents else None
    return _mesh(f"sphere{nu}", p, faces, np.stack([u, v], -1).reshape(-1, 2), p.copy(), tan)


def quad(tangents=True, mirror=False) -> MeshData:
    """[-1, 1]^2 at z = 0 facing +z with the plane's uv (u mirrored with ``mirror``)."""
    p = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
    uv = (p[:, :2] + 1) / 2
    if mirror:
        uv[:, 0] = 1 - uv[:, 0]
    tan = np.tile([-1.0 if mirror else 1.0, 0, 0, -1.0 if mirror else 1.0], (4, 1))
    return _mesh(f"quad{mirror}", p, [[0, 1, 2], [0, 2, 3]], uv, np.tile([0.0, 0, 1], (4, 1)),
                 tan if tangents else None)


def cube() -> MeshData:
    """[-1, 1]^3, 4 vertices per face: the analytic cube's per-face uv (geometry._CUBE),
    flat normals, no tangents (the renderer takes dp/du)."""
    p, uv, n, faces = [], [], [], []
    for k, (nrm, tu, tv) in enumerate(_CUBE):
        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p.append(nrm + a * tu + b * tv)
            uv.append(((a + 1) / 2, (b + 1) / 2))
            n.append(nrm)
        faces += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    return _mesh("cube", np.array(p), faces, np.array(uv), np.array(n))


def mesh_scene(md, normalize=True, **kw) -> Scene:
    g = with_mesh(Mesh(source=f"test:{md.name}", normalize=normalize,
                       rotation=kw.pop("rotation", (0.0, 0.0, 0.0))), md)
    return load_scene({**kw, "lights": kw.get("lights", LIGHTS)}).model_copy(
        update={"geometry": g})


def _covered(img):
    return img[..., 3] > 0


def _finite_ctx(gp):
    for f in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        assert np.isfinite(getattr(gp.ctx, f)).all(), f
    for a in (gp.normal, gp.tangent, gp.bitangent, gp.view, gp.position, gp.len_u, gp.len_v):
        assert np.isfinite(a).all()


# --------------------------------------------------------------------------- BVH


def _brute(tris, o, d):
    """Closest two-sided hit per ray by testing every triangle (float64 numpy)."""
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    out = []
    for oi, di in zip(o, d / np.linalg.norm(d, axis=1, keepdims=True), strict=True):
        p = np.cross(di, e2)
        det = np.einsum("ij,ij->i", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = oi - v0
            u = np.einsum("ij,ij->i", s, p) / det
            q = np.cross(s, e1)
            v = q @ di / det
            t = np.einsum("ij,ij->i", e2, q) / det
        ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        if ok.any():
            j = np.flatnonzero(ok)[np.argmin(t[ok])]
            out.append((t[j], j, u[j], v[j]))
        else:
            out.append((-1.0, -1, 0.0, 0.0))
    return out


@pytest.mark.parametrize("n_tri", [300, PARALLEL_MIN + 5000])
def test_bvh_matches_brute_force(n_tri):
    rng = np.random.default_rng(n_tri)
    centre = rng.uniform(-1, 1, (n_tri, 1, 3))
    tris = centre + rng.normal(0, 0.08, (n_tri, 3, 3))
    tris[:20] = tris[20]  # identical triangles (identical centroids)
    faces = np.arange(3 * n_tri, dtype=np.int32).reshape(-1, 3)
    bvh = build_bvh(tris.reshape(-1, 3), faces)
    assert (bvh.count > 0).sum() >= n_tri / 8 and np.array_equal(np.sort(bvh.order),
                                                                np.arange(n_tri))
    m = 400
    o = rng.uniform(-2, 2, (m, 3))
    aim = tris[rng.integers(0, n_tri, m)].mean(axis=1) + rng.normal(0, 0.02, (m, 3))
    d = (aim - o) * rng.uniform(0.1, 3, (m, 1))  # not normalised
    t, tri, u, v = np.empty(m), np.empty(m, np.int32), np.empty(m), np.empty(m)
    bvh.cast(o, d, t, tri, u, v)
    ref = _brute(tris, o, d)
    assert sum(r[1] >= 0 for r in ref) > m / 2
    for i, (rt, rj, ru, rv) in enumerate(ref):
        assert tri[i] == rj or abs(t[i] - rt) < 1e-6  # a tie (coincident triangles)
        if rj >= 0:
            assert abs(t[i] - rt) < 1e-6 * max(1.0, rt)
            if tri[i] == rj:
                assert abs(u[i] - ru) < 1e-5 and abs(v[i] - rv) < 1e-5


def test_bvh_no_leaks_between_shared_edges():
    # a fine grid of quads seen along its diagonals: every ray hits (no gap on the edges)
    md = quad()
    n = 64
    x, y = np.meshgrid(np.linspace(-1, 1, n + 1), np.linspace(-1, 1, n + 1))
    p = np.stack([x, y, 0 * x], -1).reshape(-1, 3)
    idx = np.arange(p.shape[0]).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)]).astype(np.int32)
    del md
    bvh = build_bvh(p, faces)
    s = np.linspace(-0.999, 0.999, 4001)  # crosses every edge and diagonal exactly
    o = np.stack([s, s, np.full_like(s, 2.0)], 1)
    m = len(s)
    t, tri, u, v = np.empty(m), np.empty(m, np.int32), np.empty(m), np.empty(m)
    bvh.cast(o, np.array([[0.0, 0.0, -1.0]]), t, tri, u, v)
    assert (tri >= 0).all() and np.allclose(t, 2.0)


# --------------------------------------------------------------------------- sphere


@pytest.fixture(scope="module")
def sphere_mesh():
    return uv_sphere()


def test_sphere_mesh_renders_like_the_analytic_sphere(sphere_mesh):
    graph = load(ROOT / "examples" / "marble.json")
    w = 256
    ref, st_ref = render(graph, load_scene({"lights": LIGHTS}), w, w, return_stats=True)
    img, st = render(graph, mesh_scene(sphere_mesh), w, w, return_stats=True)
    a, b = _covered(ref), _covered(img)
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.995  # measured 1.0 (261k triangles)
    rmse = float(np.sqrt(np.mean((img[..., :3] - ref[..., :3]) ** 2)))
    assert rmse < 1e-3  # measured 2.9e-4 (linear RGB); max |difference| 0.02 at the rim
    assert st.points_shaded == b.sum() and st_ref.points_shaded == a.sum()


def test_sphere_mesh_pass_matches_the_analytic_frame(sphere_mesh):
    cam = Camera()
    gs = build_pass(load_scene(None).geometry, cam, 128, 128)
    gm = build_pass(mesh_scene(sphere_mesh).geometry, cam, 128, 128)
    _finite_ctx(gm)
    assert np.array_equal(gs.pix2pt >= 0, gm.pix2pt >= 0)
    ia, ib = gs.pix2pt[gs.pix2pt >= 0], gm.pix2pt[gs.pix2pt >= 0]
    for name, a, b, tol in (("p", gs.ctx.p, gm.ctx.p, 2e-3), ("N", gs.normal, gm.normal, 2e-3),
                            ("T", gs.tangent, gm.tangent, 3e-3),
                            ("B", gs.bitangent, gm.bitangent, 3e-3)):
        assert np.abs(a[ia] - b[ib]).max() < tol, name  # measured 1.5e-3 (rim), 1.8e-3
    du = gs.ctx.uv[ia] - gm.ctx.uv[ib]
    du[:, 0] = (du[:, 0] + 0.5) % 1.0 - 0.5  # the seam at the back is not visible anyway
    assert np.abs(du).max() < 1e-3
    for f in ("duv_dx", "duv_dy"):  # footprints: same to 3 % for 99 % of the points
        a, b = getattr(gs.ctx, f)[ia], getattr(gm.ctx, f)[ib]
        rel = np.abs(a - b).max(1) / np.maximum(np.abs(a).max(1), 1e-6)
        assert np.quantile(rel, 0.99) < 0.05, f  # measured 0.031


def test_only_visible_points_are_evaluated(sphere_mesh):
    ev = FakeEval()
    scene = mesh_scene(sphere_mesh, camera={"position": [0.4, 0.3, 4.0]})
    img, st = render_scene(scene, 96, 80, ev)
    covered = int(_covered(img).sum())
    assert st["points_shaded"] == covered == ev.calls[0][0].n
    assert all(c.n == covered for c, _ in ev.calls)
    gp, _ = CACHE.get(scene.geometry, scene.camera, 96, 80)
    _finite_ctx(gp)


# --------------------------------------------------------------------------- quad


def _plane_scene(**kw):
    return load_scene({"geometry": "plane", "lights": LIGHTS, **kw})


@pytest.mark.parametrize("camera", [{"position": [0.6, -0.8, 2.6]},
                                    {"projection": "orthographic", "extent": [1.2, 1.0]}])
def test_quad_mesh_renders_like_the_plane(camera):
    graph = load(CHECKER)
    ref = render(graph, _plane_scene(camera=camera), 160, 120)
    img = render(graph, mesh_scene(quad(), normalize=False, camera=camera), 160, 120)
    assert np.array_equal(_covered(ref), _covered(img))
    assert np.abs(img - ref).max() < 2e-4  # measured 0 (context equal to 7e-16)
    gp = build_pass(_plane_scene(camera=camera).geometry, Camera(**camera), 40, 30)
    gm = build_pass(mesh_scene(quad(), normalize=False).geometry, Camera(**camera), 40, 30)
    for f in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        np.testing.assert_allclose(getattr(gm.ctx, f), getattr(gp.ctx, f), atol=1e-6,
                                   err_msg=f)


def test_quad_mesh_from_behind_is_flipped_like_the_plane():
    camera = {"position": [0.3, 0.2, -3.0]}
    gp = build_pass(_plane_scene().geometry, Camera(**camera), 32, 32)
    gm = build_pass(mesh_scene(quad(), normalize=False).geometry, Camera(**camera), 32, 32)
    assert (gm.side == -1).all() and np.array_equal(gp.side, gm.side)
    np.testing.assert_allclose(gm.normal, gp.normal, atol=1e-6)


@pytest.mark.parametrize("tangents", [True, False])
def test_normal_map_on_the_quad_mesh_shades_like_the_plane(tangents):
    graph = load(TILTED)
    camera = {"position": [0.5, 0.4, 3.0]}
    ref = render(graph, _plane_scene(camera=camera), 96, 96)
    img = render(graph, mesh_scene(quad(tangents), normalize=False, camera=camera), 96, 96)
    flat = render(load({**TILTED, "outputs": {k: v for k, v in TILTED["outputs"].items()
                                               if k != "normal"}}), _plane_scene(), 96, 96)
    assert np.abs(img - ref).max() < 2e-4  # measured 0
    assert np.abs(ref - flat).max() > 0.05  # the map does tilt the normal


def test_tangent_frame_without_tangents_equals_the_analytic_one():
    cam = Camera(position=(0.4, -0.3, 2.5))
    with_t = build_pass(mesh_scene(quad(True), normalize=False).geometry, cam, 24, 24)
    without = build_pass(mesh_scene(quad(False), normalize=False).geometry, cam, 24, 24)
    for a, b in ((with_t.tangent, without.tangent), (with_t.bitangent, without.bitangent)):
        np.testing.assert_allclose(a, b, atol=1e-7)
    np.testing.assert_allclose(without.tangent, np.tile([1, 0, 0], (without.n, 1)), atol=1e-7)
    # mirrored u: T follows dp/du (-x), B = w N x T still follows dp/dv (+y), w = -1
    for t in (True, False):
        mir = build_pass(mesh_scene(quad(t, mirror=True), normalize=False).geometry, cam, 8, 8)
        np.testing.assert_allclose(mir.tangent, np.tile([-1, 0, 0], (mir.n, 1)), atol=1e-7)
        np.testing.assert_allclose(mir.bitangent, np.tile([0, 1, 0], (mir.n, 1)), atol=1e-7)


def test_footprints_use_the_inverse_uv_jacobian():
    # a sheared, non-orthogonal uv map: duv = J^+ dp with dp = geometry._footprint on the
    # triangle's plane; the orthogonal shortcut (dp . T / |dp/du|) would be wrong here
    n = 8
    x, y = np.meshgrid(np.linspace(-1, 1, n + 1), np.linspace(-1, 1, n + 1))
    p = np.stack([x, y, 0.15 * np.sin(2 * x + y)], -1).reshape(-1, 3)
    uv = p[:, :2] @ np.array([[0.5, 0.0], [0.3, 0.4]]) + 0.5
    idx = np.arange(p.shape[0]).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    md = _mesh("sheared", p, faces, uv)
    cam = Camera(position=(0.7, -0.5, 2.4))
    w = 48
    gm = build_pass(mesh_scene(md, normalize=False).geometry, cam, w, w)
    _finite_ctx(gm)
    pix = np.flatnonzero(gm.pix2pt >= 0)
    o, rd = gm.camera.rays(w, w)
    d = rd[pix]
    tri = p[faces[gm.prim]]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    t_uv = uv[faces[gm.prim]]
    m_uv = np.stack([t_uv[:, 1] - t_uv[:, 0], t_uv[:, 2] - t_uv[:, 0]], 2)  # columns: edges
    jac = np.stack([e1, e2], 2) @ np.linalg.inv(m_uv)  # (N, 3, 2): dp/du, dp/dv
    np.testing.assert_allclose(gm.ctx.dpdu, jac[:, :, 0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(gm.ctx.dpdv, jac[:, :, 1], rtol=1e-5, atol=1e-6)
    diffs = gm.camera.differentials(w, w)
    for k, f in ((0, "duv_dx"), (2, "duv_dy")):
        dp = _footprint(gm.ctx.p, nrm, np.broadcast_to(o, d.shape), d, diffs[k], diffs[k + 1])
        ref = np.linalg.lstsq  # per point: J duv = dp (exact: dp lies in the plane)
        duv = np.stack([ref(j, q, rcond=None)[0] for j, q in zip(jac, dp, strict=True)])
        np.testing.assert_allclose(getattr(gm.ctx, f), duv, rtol=1e-4, atol=1e-7)
        tu = jac[:, :, 0] / np.linalg.norm(jac[:, :, 0], axis=1, keepdims=True)
        shortcut = np.einsum("ij,ij->i", dp, tu) / np.linalg.norm(jac[:, :, 0], axis=1)
        assert np.abs(shortcut - duv[:, 0]).max() > 0.1 * np.abs(duv[:, 0]).max()


# --------------------------------------------------------------------------- cube seams


def test_cube_mesh_has_no_seam_artefacts():
    cam = Camera(position=(2.2, 2.0, 3.4))
    scene_ref = load_scene({"geometry": {"type": "cube", "rotation": [0, 0, 0]},
                            "lights": LIGHTS, "camera": cam.model_dump()})
    scene = mesh_scene(cube(), normalize=False, camera=cam.model_dump())
    w = 160
    ga = build_pass(scene_ref.geometry, cam, w, w)
    gm = build_pass(scene.geometry, cam, w, w)
    _finite_ctx(gm)
    assert np.array_equal(ga.pix2pt >= 0, gm.pix2pt >= 0)
    face = np.full(w * w, -1)
    face[gm.pix2pt >= 0] = gm.prim // 2  # two triangles per cube face
    img_face = face.reshape(w, w)
    edge = np.zeros((w, w), bool)  # covered pixels with a neighbour on another face
    for ax in (0, 1):
        diff = (np.diff(img_face, axis=ax) != 0) & (np.diff(img_face >= 0, axis=ax) == 0)
        sl = [slice(None)] * 2
        sl[ax] = slice(1, None)
        edge[tuple(sl)] |= diff
        sl[ax] = slice(None, -1)
        edge[tuple(sl)] |= diff
    edge &= img_face >= 0
    assert edge.sum() > 100
    width = np.zeros((w, w))
    width.ravel()[gm.pix2pt >= 0] = gm.ctx.duv_width
    ratios = []  # footprints next to a seam against the same face's interior around them
    for i, j in zip(*np.nonzero(edge), strict=True):
        win = (slice(max(i - 4, 0), i + 5), slice(max(j - 4, 0), j + 5))
        inner = (img_face[win] == img_face[i, j]) & ~edge[win]
        if inner.sum() >= 8:
            ratios.append(width[i, j] / np.median(width[win][inner]))
    assert len(ratios) > 100
    assert 0.5 < min(ratios) and max(ratios) < 2.0  # measured 0.94 .. 1.01
    # and equal the analytic cube's (same faces, same per-face parameterisation)
    ia = ga.pix2pt[ga.pix2pt >= 0]
    np.testing.assert_allclose(gm.ctx.duv_dx, ga.ctx.duv_dx[ia], atol=1e-5)
    np.testing.assert_allclose(gm.ctx.uv, ga.ctx.uv[ia], atol=1e-9)
    graph = load(CHECKER)
    ref, img = render(graph, scene_ref, w, w), render(graph, scene, w, w)
    err = np.abs(img - ref).max(axis=2)
    assert err[edge].max() < 2e-3 and err.max() < 2e-3  # measured 0: no outliers


# --------------------------------------------------------------------------- degenerate


def test_degenerate_uv_give_finite_zero_footprints():
    """A zero-area uv triangle: footprint 0 in uv and an arbitrary frame around N (a mesh
    without any uv is projected instead: tests/test_render_mesh_uv.py)."""
    p = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
    flat_uv = np.array([[0.2, 0.3], [0.2, 0.3], [0.6, 0.7], [0.6, 0.7]])  # zero uv area
    md = _mesh("flat", p, [[0, 1, 2], [0, 2, 3]], flat_uv)
    gp = build_pass(mesh_scene(md, normalize=False).geometry, Camera(), 32, 32)
    _finite_ctx(gp)
    assert gp.n > 100
    assert not gp.ctx.duv_dx.any() and not gp.ctx.dpdu.any() and not gp.len_u.any()
    frame = np.stack([gp.tangent, gp.bitangent, gp.normal], 1)  # orthonormal, around N
    np.testing.assert_allclose(frame @ frame.transpose(0, 2, 1), np.eye(3)[None] + 0 * frame,
                               atol=1e-6)
    img = render(load(TILTED), mesh_scene(md, normalize=False), 32, 32)
    assert np.isfinite(img).all()


# --------------------------------------------------------------------------- keys, framing


def test_geometry_key_names_the_mesh_content_and_options():
    cam = Camera()
    md, other = quad(), quad(False)
    k = geometry_key(with_mesh(Mesh(source="a"), md), cam, 64, 64)
    assert k == geometry_key(with_mesh(Mesh(source="b"), md), cam, 64, 64)  # not the text
    assert k != geometry_key(with_mesh(Mesh(source="a"), other), cam, 64, 64)
    for change in ({"uv_set": 1}, {"normalize": False}, {"name": "body"},
                   {"rotation": (0.0, 10.0, 0.0)}):
        assert k != geometry_key(with_mesh(Mesh(source="a", **change), md), cam, 64, 64)
    scene = mesh_scene(md)
    ev = FakeEval()
    _, st1 = render_scene(scene, 40, 40, ev)
    lit = scene.model_copy(update={"lights": scene.lights[:2]})
    _, st2 = render_scene(lit, 40, 40, ev)  # a light-only edit reuses the pass
    assert st2["geometry_cached"] and ev.calls[0][0].key == ev.calls[-1][0].key


def test_normalized_mesh_is_framed_like_the_sphere():
    for cam in (Camera(), Camera(projection="orthographic"), Camera(fov=50.0)):
        a = setup_camera(cam, load_scene(None).geometry, 90, 60)
        b = setup_camera(cam, with_mesh(Mesh(source="x", rotation=(10, 20, 30)), quad()), 90,
                         60)
        np.testing.assert_allclose(a.position, b.position)
        assert (a.sx_scale, a.sy_scale) == (b.sx_scale, b.sy_scale)
    big = _mesh("big", 3.0 * quad().positions + [0.0, 0.0, 0.5], [[0, 1, 2], [0, 2, 3]])
    c = setup_camera(Camera(), with_mesh(Mesh(source="x", normalize=False), big), 64, 64)
    r = math.sqrt(18 + 0.25)  # the farthest vertex from the origin
    ty = math.tan(math.radians(15))
    np.testing.assert_allclose(c.position, [0, 0, r + 1.05 * r / ty])


def test_mesh_scene_model():
    s = load_scene({"geometry": {"type": "mesh", "source": "m.obj", "uv_set": 1,
                                 "normalize": False, "name": "body", "rotation": [0, 90, 0]}})
    assert isinstance(s.geometry, Mesh) and s.geometry.uv_set == 1
    for bad, field in (({"type": "mesh"}, "scene.geometry.source"),
                       ({"type": "mesh", "source": "m.obj", "uv_set": -1},
                        "scene.geometry.uv_set"),
                       ({"type": "mesh", "source": "m.obj", "normalize": "yes"},
                        "scene.geometry.normalize"),
                       ({"type": "mesh", "source": ""}, "scene.geometry.source")):
        with pytest.raises(SceneError) as e:
            load_scene({"geometry": bad})
        assert e.value.errors[0][0] == field


def _obj_quad() -> str:
    return ("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "vn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")


def test_mesh_loaded_from_a_file_next_to_the_scene(tmp_path):
    (tmp_path / "quad.obj").write_text(_obj_quad())
    camera = {"position": [0.6, -0.8, 2.6]}
    path = tmp_path / "scene.json"
    path.write_text('{"geometry": {"type": "mesh", "source": "quad.obj", "normalize": false},'
                    ' "camera": {"position": [0.6, -0.8, 2.6]}, "lights": '
                    + str(LIGHTS).replace("'", '"') + "}")
    graph = load(CHECKER)
    img = render(graph, load_scene(path), 64, 48)
    ref = render(graph, _plane_scene(camera=camera), 64, 48)
    assert np.abs(img - ref).max() < 2e-4
    (tmp_path / "bad.obj").write_text("this is not a mesh\n")
    with pytest.raises(SceneError) as e:
        render(graph, load_scene({"geometry": {"type": "mesh", "source": "bad.obj"}},
                                 base_dir=str(tmp_path)), 16, 16)
    assert e.value.errors[0][0] == "scene.geometry.source"


def test_a_mesh_loads_repairs_reach_the_render_stats():
    import base64

    import texgraph

    # a quad plus one zero-area triangle: the loader drops it and says so
    obj = (b"v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 2 2 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
           b"f 1/1 2/2 3/3\nf 1/1 3/3 4/4\nf 5/1 5/2 5/3\n")
    src = "data:model/obj;base64," + base64.b64encode(obj).decode()
    graph = {"texgraph": 1, "nodes": {}, "outputs": {"diffuse": [0.5, 0.5, 0.5]}}
    scene = {"geometry": {"type": "mesh", "source": src}}
    for _ in range(2):  # the second render hits the geometry and mesh caches
        _, stats = texgraph.render(graph, scene, 16, 16, return_stats=True)
        assert any("degenerate" in w for w in stats.warnings), stats.warnings
