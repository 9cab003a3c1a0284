"""Camera rays and their per-pixel differentials.

Pixel (row i, col j) of a W x H image has screen coordinates
    sx = 2 (j + 0.5) / W - 1,   sy = 1 - 2 (i + 0.5) / H     (both in (-1, 1), sy up).
Perspective: origin = position, direction D = forward + sx tan_x right + sy tan_y up (not
normalised), tan_y = tan(fov / 2), tan_x = tan_y W / H (square pixels).
Orthographic: origin = position + sx hw right + sy hh up, direction = forward, (hw, hh) = extent.

A step of one pixel to the right / down changes (origin, D) by the constant vectors
(do_x, dD_x) / (do_y, dD_y); geometry uses them to intersect neighbouring rays with the tangent
plane of each hit (ray differentials) to get the footprints.

Supersampling (n > 1): each pixel gets n x n stratified-jittered rays, pixel-major (rays
[k n^2, (k + 1) n^2) belong to pixel k, row-major) and, within a pixel, sub-row a, sub-column
b at offset ((b + xi) / n, (a + eta) / n) from the pixel's top-left corner, xi, eta uniform in
[0, 1) from ``numpy.random.default_rng(seed)``. Their differentials are those of one
sub-pixel step (a pixel / n), so footprints shrink accordingly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from texgraph.renderer.scene import Camera, Cube, Plane, SceneError, SphereGrid, Torus


def rotation_matrix(deg) -> np.ndarray:
    """world = Rx @ Ry @ Rz @ object for rotation = (rx, ry, rz) degrees."""
    ax, ay, az = (math.radians(float(a)) for a in deg)
    cx, sx, cy, sy, cz, sz = (math.cos(ax), math.sin(ax), math.cos(ay), math.sin(ay),
                              math.cos(az), math.sin(az))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rx @ ry @ rz


def frame_box(geometry) -> np.ndarray:
    """World-space half extents (hx, hy, hz) of an axis-aligned box around the geometry (a
    mesh: the cube around its bounding sphere, radius 1 when normalized, as the sphere)."""
    if geometry.type == "sphere":
        return np.ones(3)
    if geometry.type == "mesh":  # its bounding sphere about the origin (any rotation)
        from texgraph.renderer.meshpass import bounding_radius

        return np.full(3, bounding_radius(geometry))
    if isinstance(geometry, Plane):
        half = np.array([1.0, 1.0, 0.0])
    elif isinstance(geometry, Cube):
        half = np.ones(3)
    elif isinstance(geometry, Torus):
        a = geometry.major_radius + geometry.minor_radius
        half = np.array([a, geometry.minor_radius, a])
    elif isinstance(geometry, SphereGrid):
        half = np.array([(geometry.cols - 1) / 2 * geometry.spacing + 1.0,
                         (geometry.rows - 1) / 2 * geometry.spacing + 1.0, 1.0])
    else:  # pragma: no cover - the scene union is closed
        raise TypeError(geometry)
    return np.abs(rotation_matrix(geometry.rotation)) @ half


@dataclass(frozen=True)
class CameraSetup:
    ortho: bool
    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    sx_scale: float  # tan_x (perspective) or hw (orthographic)
    sy_scale: float

    def rays(self, width: int, height: int, supersample: int = 1, seed: int = 0):
        """(origins (M, 3) or (1, 3), D (M, 3) unnormalised or (1, 3)) for all M = W H n^2
        rays (n = supersample; pixel centres when n == 1)."""
        gx, gy = screen_samples(width, height, supersample, seed)
        offset = (gx[:, None] * (self.sx_scale * self.right)
                  + gy[:, None] * (self.sy_scale * self.up))
        if self.ortho:
            return self.position + offset, self.forward[None, :]
        return self.position[None, :], self.forward + offset

    def differentials(self, width: int, height: int, supersample: int = 1):
        """(do_x, dD_x, do_y, dD_y): change of origin and D per (sub-)pixel step right and
        down."""
        ex = (2.0 * self.sx_scale / (width * supersample)) * self.right
        ey = -(2.0 * self.sy_scale / (height * supersample)) * self.up
        z = np.zeros(3)
        return (ex, z, ey, z) if self.ortho else (z, ex, z, ey)


def screen_samples(width: int, height: int, supersample: int = 1, seed: int = 0):
    """Screen coordinates (sx, sy), each (W H n^2,) float64, of every ray (module doc)."""
    n = int(supersample)
    if n == 1:
        sx = 2.0 * (np.arange(width) + 0.5) / width - 1.0
        sy = 1.0 - 2.0 * (np.arange(height) + 0.5) / height
        return np.tile(sx, height), np.repeat(sy, width)
    rng = np.random.default_rng(seed)
    m = width * height
    sub = np.arange(n, dtype=np.float64)
    fx = (np.tile(sub, n)[None, :] + rng.random((m, n * n))) / n  # (pixel, sub-sample)
    fy = (np.repeat(sub, n)[None, :] + rng.random((m, n * n))) / n
    col = np.tile(np.arange(width, dtype=np.float64), height)[:, None]
    row = np.repeat(np.arange(height, dtype=np.float64), width)[:, None]
    return (2.0 * (col + fx) / width - 1.0).ravel(), (1.0 - 2.0 * (row + fy) / height).ravel()


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def setup_camera(cam: Camera, geometry, width: int, height: int) -> CameraSetup:
    aspect = width / height
    box = frame_box(geometry)
    target = np.asarray(cam.target, np.float64)
    is_plane = isinstance(geometry, Plane)
    if cam.projection == "orthographic":
        if cam.extent is not None:
            hw, hh = cam.extent
        elif is_plane:
            hw, hh = float(box[0]), float(box[1])  # fills the image exactly
        else:
            hh = 1.05 * max(box[1], box[0] / aspect)
            hw = hh * aspect
        default_pos = target + np.array([0.0, 0.0, 2.0 * box[2] + 1.0])
    else:
        ty = math.tan(math.radians(cam.fov) / 2.0)
        tx = ty * aspect
        margin = 1.0 if is_plane else 1.05
        dist = box[2] + margin * max(box[0] / tx, box[1] / ty)
        default_pos = target + np.array([0.0, 0.0, dist])
    pos = np.asarray(cam.position, np.float64) if cam.position is not None else default_pos
    view = target - pos
    if np.linalg.norm(view) < 1e-9:
        raise SceneError([("scene.camera.position", "coincides with camera.target")])
    fwd = _unit(view)
    up0 = _unit(cam.up)
    right = np.cross(fwd, up0)
    if np.linalg.norm(right) < 1e-6:
        raise SceneError([("scene.camera.up", "is parallel to the view direction")])
    right = _unit(right)
    up = np.cross(right, fwd)
    if cam.projection == "orthographic":
        return CameraSetup(True, pos, fwd, right, up, float(hw), float(hh))
    return CameraSetup(False, pos, fwd, right, up, float(tx), float(ty))
