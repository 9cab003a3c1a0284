"""The mesh rasteriser (texgraph/kernels/raster.py) finds the hits the BVH finds for every
pixel-centre ray: random triangle soups, a closed sphere, orthographic views, a camera
inside the mesh and triangles crossing the camera plane."""

from __future__ import annotations

import numpy as np
import pytest
from test_render_mesh import _mesh, uv_sphere

from texgraph.renderer import meshpass
from texgraph.renderer.camera import rotation_matrix, setup_camera
from texgraph.renderer.geometry import _object_rays, build_pass, object_frame
from texgraph.renderer.meshpass import with_mesh
from texgraph.renderer.scene import Camera, Mesh


def _both(md, camera, w=96, h=72, rotation=(0.0, 0.0, 0.0)):
    g = with_mesh(Mesh(source=f"test:{md.name}", normalize=False, rotation=rotation), md)
    cs = setup_camera(camera, g, w, h)
    rt = rotation_matrix(g.rotation).T
    ro, rd = _object_rays(cs, rt, w, h, 1)
    return meshpass.raster(md, cs.ortho, object_frame(cs, rt), w, h), meshpass.cast(
        md, ro, rd, w * h)


def _same(a, b):
    """Equal hits, up to the BVH's float32 copy of the vertices (the raster reads float64):
    t to 1e-6 (relative and absolute), coverage and triangle differing only for rays that
    graze an edge."""
    hit_a, hit_b = a[0] > 0, b[0] > 0
    assert (hit_a != hit_b).sum() <= max(2, 0.001 * hit_a.size)
    both = hit_a & hit_b
    np.testing.assert_allclose(a[0][both], b[0][both], rtol=1e-6, atol=1e-6)
    assert (a[1][both] == b[1][both]).mean() > 0.995
    assert np.all(a[1][~hit_a] == -1) and np.all(a[0][~hit_a] == -1)
    assert hit_a.sum() > 0


def _soup(n, seed, spread=1.0):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-spread, spread, (n, 1, 3))
    tris = centres + rng.normal(0.0, 0.25, (n, 3, 3))
    return _mesh(f"soup{seed}", tris.reshape(-1, 3), np.arange(3 * n).reshape(n, 3))


@pytest.mark.parametrize("camera", [Camera(), Camera(projection="orthographic"),
                                    Camera(position=(1.5, 2.0, 2.5)),
                                    Camera(position=(0.0, 0.0, 0.3))])  # among the triangles
def test_raster_matches_the_bvh_on_triangle_soups(camera):
    for seed in range(3):
        _same(*_both(_soup(400, seed), camera))


def test_raster_matches_the_bvh_on_a_sphere_from_outside_and_inside():
    md = uv_sphere(64, 32)
    for camera in (Camera(), Camera(position=(0.1, 0.2, 0.5)),  # inside: every triangle
                   Camera(position=(0.0, 0.0, 1.0001)),  # crosses the plane next to the eye
                   Camera(projection="orthographic", position=(0.0, 3.0, 0.01))):
        _same(*_both(md, camera, rotation=(10.0, 20.0, 0.0)))


def test_off_screen_and_degenerate_triangles_are_harmless():
    p = np.array([[100, 100, 0], [101, 100, 0], [100, 101, 0],  # far off to the side
                  [0, 0, 0], [0, 0, 0], [0, 0, 0],  # a point
                  [-1, 0, 0], [0, 0, 0], [1, 0, 0]], float)  # a segment
    md = _mesh("junk", p, np.arange(9).reshape(3, 3))
    (t, tri, _, _), _ = _both(md, Camera(position=(0.0, 0.0, 3.0)))
    assert (t < 0).all() and (tri == -1).all()


def test_the_pass_uses_the_raster_at_pixel_centres_and_the_bvh_when_supersampled():
    md = uv_sphere(96, 48)
    g = with_mesh(Mesh(source="test:s"), md)
    plain = build_pass(g, Camera(position=(0.3, 0.2, 3.0)), 40, 30)
    sampled = build_pass(g, Camera(position=(0.3, 0.2, 3.0)), 40, 30, 2)
    assert plain.n > 0 and sampled.n > 0
    # 2 x 2 jittered sub-samples cover about what the pixel centres cover
    assert abs(sampled.n / 4 - plain.n) < 0.05 * plain.n
