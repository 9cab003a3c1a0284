"""Meshes without uv (or with uv overridden): the spherical and box projections of
texgraph/renderer/meshpass.py, checked against the analytic sphere and cube whose maps they
reproduce, their footprints across the u seam, and the warning naming the mesh and the
nodes that read uv (declared ``uses_uv``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_render_mesh import CHECKER, LIGHTS, _finite_ctx, _mesh, cube, quad, uv_sphere

from texgraph import load, render
from texgraph.core.engine import uv_readers
from texgraph.core.spec import REGISTRY, NodeSpec, OutputSpec, register
from texgraph.renderer import load_scene
from texgraph.renderer.geometry import build_pass, geometry_key
from texgraph.renderer.meshpass import with_mesh
from texgraph.renderer.scene import Camera, Mesh

# diffuse = (u, v, 0) exactly (ambient 1, no direct light): the image is the uv the graph saw
UV_GRAPH = {"texgraph": 1, "nodes": {
    "coords": {"type": "uv"},
    "uv_color": {"type": "combine", "inputs": {"r": "coords.u", "g": "coords.v"}}},
    "outputs": {"diffuse": "uv_color", "specular": [0, 0, 0]}}
FLAT = [{"type": "ambient", "intensity": 1.0}]


def _scene(geometry, **kw):
    return load_scene({"lights": FLAT, "model": "phong", **kw}).model_copy(
        update={"geometry": geometry})


def _mesh_geometry(md, projection="auto", **kw):
    return with_mesh(Mesh(source=f"test:{md.name}", uv_projection=projection, **kw), md)


def _no_uv(md, name):
    return dataclasses.replace(md, name=name, digest=md.digest + name, uv=None, tangents=None)


def _covered(img):
    return img[..., 3] > 0.5


@pytest.fixture(scope="module")
def bare_sphere():
    return _no_uv(uv_sphere(256, 128, tangents=False), "bare_sphere")


def test_uv_graph_shows_the_uv():
    img = render(load(UV_GRAPH), _scene(load_scene(None).geometry), 64, 64)
    gp = build_pass(load_scene(None).geometry, Camera(), 64, 64)
    cov = _covered(img).ravel()
    np.testing.assert_allclose(img.reshape(-1, 4)[cov, :2], gp.ctx.uv, atol=2e-6)


def test_spherical_fallback_gives_the_analytic_sphere_uv(bare_sphere):
    graph = load(UV_GRAPH)
    ref, st_ref = render(graph, _scene(load_scene(None).geometry), 192, 192,
                         return_stats=True)
    img, st = render(graph, _scene(_mesh_geometry(bare_sphere)), 192, 192, return_stats=True)
    assert (st_ref.uv_source, st.uv_source) == ("analytic", "spherical")
    a, b = _covered(ref), _covered(img)
    assert (a & b).sum() / (a | b).sum() >= 0.995
    both = a & b
    d = np.abs(img[..., :2] - ref[..., :2])[both]
    # u wraps 0 <-> 1 at the seam: compare on the circle for u
    d[:, 0] = np.minimum(d[:, 0], 1.0 - d[:, 0])
    assert d.max() < 0.005 and np.sqrt((d ** 2).mean()) < 2e-4  # measured 0.0018 / 4.9e-5


def test_spherical_footprints_do_not_explode_at_the_seam(bare_sphere):
    """Looking at the seam (u = 0 / 1 at -z): the projected vertices are unwrapped, so the
    footprints match the analytic sphere's instead of spanning the whole texture."""
    cam = Camera(position=(0.0, 0.0, -3.4))
    g = _mesh_geometry(bare_sphere)
    mesh_pass = build_pass(g, cam, 96, 96)
    sphere_pass = build_pass(load_scene(None).geometry, cam, 96, 96)
    _finite_ctx(mesh_pass)
    seam = np.abs(mesh_pass.ctx.uv[:, 0] - 0.5) > 0.48
    assert seam.sum() > 20
    w_mesh = mesh_pass.ctx.duv_width
    assert w_mesh[seam].max() < 0.02, w_mesh[seam].max()
    # the same pixels on the analytic sphere (equal coverage and order)
    assert mesh_pass.n == sphere_pass.n
    ratio = w_mesh / np.maximum(sphere_pass.ctx.duv_width, 1e-9)
    assert 0.9 < np.median(ratio[seam]) < 1.1 and 0.9 < np.median(ratio) < 1.1


def test_box_projection_gives_the_analytic_cube_uv():
    md = _no_uv(cube(), "bare_cube")
    graph = load(CHECKER)
    rot = load_scene({"geometry": "cube"}).geometry.rotation
    for camera in ({"position": [0, 0, 6]}, {"position": [2.5, 2.0, 3.0]}):  # framing differs
        ref = render(graph, load_scene({"geometry": "cube", "lights": LIGHTS,
                                        "camera": camera}), 96, 96)
        scene = load_scene({"lights": LIGHTS, "camera": camera}).model_copy(update={
            "geometry": _mesh_geometry(md, "box", normalize=False, rotation=rot)})
        img, st = render(graph, scene, 96, 96, return_stats=True)
        assert st.uv_source == "box"
        assert np.abs(img - ref).max() < 2e-3  # measured 0 (exact same uv, frames, footprints)


def test_forced_projection_replaces_the_file_uv():
    mirrored = quad(tangents=True, mirror=True)
    graph = load(UV_GRAPH)
    cam = {"camera": {"position": [0.3, -0.4, 2.6]}}
    plane = render(graph, _scene(load_scene({"geometry": "plane"}).geometry, **cam), 48, 48)
    as_file = render(graph, _scene(_mesh_geometry(mirrored, normalize=False), **cam), 48, 48)
    boxed, st = render(graph, _scene(_mesh_geometry(mirrored, "box", normalize=False), **cam),
                       48, 48, return_stats=True)
    cov = _covered(plane)
    assert np.abs(as_file[..., 0] - (1 - plane[..., 0]))[cov].max() < 1e-4  # file: mirrored
    assert np.abs(boxed - plane)[cov].max() < 1e-4 and st.uv_source == "box"
    assert not st.warnings  # asked for: no warning
    keys = {geometry_key(_mesh_geometry(mirrored, p), Camera(), 8, 8)
            for p in ("auto", "spherical", "box")}
    assert len(keys) == 3


def test_warning_names_the_mesh_and_the_nodes_that_read_uv(bare_sphere):
    scene = _scene(_mesh_geometry(bare_sphere))
    _, st = render(load(CHECKER), scene, 32, 32, return_stats=True)
    msg = [w for w in st.warnings if "has no uv" in w]
    assert len(msg) == 1, st.warnings
    assert "'test:bare_sphere'" in msg[0] and "node 'uv' reads uv" in msg[0]
    assert "spherical projection" in msg[0] and "uv_projection" in msg[0]
    # solid textures (marble reads p only), meshes with uv, analytic shapes: no warning
    for graph, geometry in ((load("examples/marble.json"), _mesh_geometry(bare_sphere)),
                            (load(CHECKER), _mesh_geometry(uv_sphere(64, 32))),
                            (load(CHECKER), load_scene(None).geometry)):
        _, st = render(graph, _scene(geometry), 32, 32, return_stats=True)
        assert not [w for w in st.warnings if "has no uv" in w]


def test_warning_lists_every_reader_in_dependency_order(bare_sphere):
    graph = load({"texgraph": 1, "nodes": {
        "a": {"type": "uv"}, "b": {"type": "uv"},
        "mix": {"type": "combine", "inputs": {"r": "a.u", "g": "b.v"}}},
        "outputs": {"diffuse": "mix", "emission": "b.v"}})
    _, st = render(graph, _scene(_mesh_geometry(bare_sphere)), 24, 24, return_stats=True)
    assert any("nodes 'a', 'b' read uv: they see" in w for w in st.warnings), st.warnings


def test_uv_readers_follow_the_declarations():
    image = REGISTRY["image"]
    assert REGISTRY["uv"].uses_uv is True and image.uses_uv == "uv"
    assert REGISTRY["uv"].describe()["uses_uv"] is True
    assert "uses_uv" not in REGISTRY["perlin"].describe()
    png = ("data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR4"
           "2mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")
    free = {"texgraph": 1, "nodes": {"img": {"type": "image", "params": {"source": png}}},
            "outputs": {"diffuse": "img"}}
    assert uv_readers(load(free), ["diffuse"]) == ["img"]
    fed = {"texgraph": 1, "nodes": {
        "pos": {"type": "position"},
        "img": {"type": "image", "params": {"source": png}, "inputs": {"uv": "pos.p"}}},
        "outputs": {"diffuse": "img"}}
    assert uv_readers(load(fed), ["diffuse"]) == []  # its uv input replaces the context's
    assert uv_readers(load(free), ["specular"]) == []  # not needed for that channel
    with pytest.raises(ValueError, match="uses_uv names input 'q'"):
        register(NodeSpec(type="test_bad_uses_uv", doc="", category="test", inputs=(),
                          outputs=(OutputSpec("x", "float", ""),), params=(),
                          fn=lambda ctx, inputs, params: {}, uses_uv="q"))
    assert "test_bad_uses_uv" not in REGISTRY


@pytest.mark.parametrize("projection", ["spherical", "box"])
def test_projections_of_awkward_meshes_stay_finite(projection):
    """A vertex on the projection axis and at the centre, a flat mesh through the centre, a
    sliver: finite uv, footprints and frames."""
    p = np.array([[0, 1, 0], [0.5, 0, 0.5], [-0.5, 0, 0.5], [0, 0, 0], [0, -1, 0],
                  [1e-9, -1, 1e-9], [0.3, 0.2, 0.8]], np.float64)
    faces = [[0, 2, 1], [3, 1, 2], [4, 1, 2], [4, 5, 6], [1, 2, 6]]
    md = _mesh("awkward", p, faces)
    for cam in (Camera(), Camera(position=(0.0, 3.0, 0.1)), Camera(position=(0.0, -3.0, 0.1))):
        gp = build_pass(_mesh_geometry(md, projection), cam, 40, 40)
        _finite_ctx(gp)
        assert gp.n > 0 and gp.uv_source == projection
        assert (gp.ctx.uv >= 0).all() and (gp.ctx.uv <= 1).all()
        img = render(load(CHECKER), _scene(_mesh_geometry(md, projection)), 24, 24)
        assert np.isfinite(img).all()
