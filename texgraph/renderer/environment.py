"""Environment maps for reflection mapping and backgrounds.

Lookups go through ``texgraph.images.envmap`` (lat-long: u = 0.5 + atan2(d.x, -d.z) / 2 pi,
v = 0.5 + asin(d.y) / pi, so the image centre looks along -z; cube crosses as described
there). ``rotation`` turns the environment by that many degrees about +y (counter-clockwise
seen from above); ``intensity`` scales it. Images come from ``texgraph.images.imageio`` (imported
lazily), decoded to linear RGB; the built-in ``sky`` is baked once into a 1024 x 512 lat-long.

Reflection mapping: R = 2 (N.V) N - V (V reflected about N), colour += reflectivity * env(R).
"""

from __future__ import annotations

import contextlib
import functools
import math

import numpy as np

from texgraph.renderer.scene import SceneError

SKY_SIZE = (512, 1024)  # (H, W) of the baked sky


def _pyramid(array: np.ndarray, where: str):
    from texgraph.kernels.mipmap import build_pyramid

    a = np.asarray(array, np.float32)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or not np.isfinite(a).all():
        raise SceneError([(where, "environment array must be finite (H, W, 3|4) float")])
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
    return build_pyramid(np.ascontiguousarray(np.maximum(a, 0.0)))


def sky_latlong(sky, size=SKY_SIZE) -> np.ndarray:
    """(H, W, 3) float32 lat-long bake of a ``Sky`` model (gradient + sun disc)."""
    h, w = size
    u = (np.arange(w) + 0.5) / w
    v = 1.0 - (np.arange(h) + 0.5) / h
    phi = 2.0 * np.pi * (u - 0.5)
    el = np.pi * (v - 0.5)
    ce = np.cos(el)[:, None]
    d = np.stack([ce * np.sin(phi)[None, :], np.broadcast_to(np.sin(el)[:, None], (h, w)),
                  -ce * np.cos(phi)[None, :]], axis=2)
    y = d[..., 1:2]
    zen, hor, gnd = (np.asarray(c, np.float64) for c in (sky.zenith, sky.horizon, sky.ground))
    up = hor + (zen - hor) * np.sqrt(np.clip(y, 0.0, 1.0))
    down = hor + (gnd - hor) * np.clip(-8.0 * y, 0.0, 1.0)
    rgb = np.where(y >= 0.0, up, down)
    s = np.asarray(sky.sun_direction, np.float64)
    s = s / np.linalg.norm(s)
    if sky.sun_size > 0:
        ang = np.degrees(np.arccos(np.clip(d @ s, -1.0, 1.0)))
        edge = 180.0 / h  # one texel of soft edge
        w_sun = np.clip((sky.sun_size / 2.0 + edge / 2.0 - ang) / edge, 0.0, 1.0)
        rgb = rgb + w_sun[..., None] * np.asarray(sky.sun_color, np.float64)
    return rgb.astype(np.float32)


@functools.lru_cache(maxsize=4)
def _array_pyramid(env):
    """The mip pyramid of a from_array environment, built once per environment object. It is
    kept in the instance ``__dict__`` (as functools.cached_property would), which pydantic
    leaves out of eq, hash and dumps."""
    pyr = env.__dict__.get("_mips")
    if pyr is None:
        pyr = env.__dict__["_mips"] = _pyramid(env._array, "scene.environment")
    return pyr


def _sky_pyramid(sky):
    """Mip pyramid of a baked ``Sky`` (a frozen, hashable model) with intensity and rotation
    reset: both apply at lookup, so skies differing only there share one bake."""
    return _pyramid(sky_latlong(sky), "scene.environment")


class EnvironmentMap:
    """A loaded environment: ``lookup(dirs)`` -> (N, 3) float32 linear RGB."""

    def __init__(self, pyramid, layout: str, intensity: float, rotation_deg: float):
        self.pyramid = pyramid
        self.layout = layout  # "latlong" | "cross"
        self.intensity = float(intensity)
        a = math.radians(rotation_deg)
        c, s = math.cos(a), math.sin(a)
        self._ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def lookup(self, directions: np.ndarray) -> np.ndarray:
        from texgraph.images import envmap

        d = np.asarray(directions, np.float64) @ self._ry  # world -> environment: Ry^T d
        if self.layout == "latlong":
            rgb = envmap.sample_latlong(self.pyramid, d)
        else:
            rgb = envmap.sample_cube_cross(self.pyramid, d)
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0)
        return (rgb * np.float32(self.intensity)).astype(np.float32)


def _image_root(base_dir):
    if base_dir is None:
        return contextlib.nullcontext()  # keep the caller's image root (server, API)
    from texgraph.images import imageio

    return imageio.using_image_root(base_dir)


def load_environment(env, base_dir: str | None = None) -> EnvironmentMap:
    """Build the EnvironmentMap of a scene ``environment`` model (errors name the field)."""
    where = "scene.environment"
    if env.type == "sky":
        pyr = _sky_pyramid(env.model_copy(update={"intensity": 1.0, "rotation": 0.0}))
        return EnvironmentMap(pyr, "latlong", env.intensity, env.rotation)
    layout = "latlong" if env.type == "latlong" else "cross"
    if env._array is not None:
        pyr = _array_pyramid(env)
    elif env.image:
        from texgraph.images import imageio

        try:
            with _image_root(base_dir):
                pyr = imageio.load_image(env.image, env.colorspace).mips
        except Exception as e:  # ImageError, OSError: report against the field
            raise SceneError([(where + ".image", str(e))]) from None
    else:
        raise SceneError([(where + ".image", "an image source is required")])
    if layout == "cross":
        from texgraph.images import envmap

        try:
            envmap.cross_layout(pyr.width, pyr.height)
        except ValueError as e:
            raise SceneError([(where + ".image", str(e))]) from None
    return EnvironmentMap(pyr, layout, env.intensity, env.rotation)
