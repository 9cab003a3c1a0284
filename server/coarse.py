"""The coarse pass of a progressive preview (POST /api/render with ``"coarse": f``, f > 1).

A coarse pass renders the requested W x H view with one point per f x f block of pixels. It
answers either a W x H image (``"upsample": true``, the default: upsampled here, so a page
can swap it in place of the full one while a drag is held) or the cw x ch coarse grid itself
(``"upsample": false``), which a client scales up by f on its own (``placement`` gives the
stats that place it): encoding the W x H image costs as much as the full pass's encoding,
the grid's PNG f^2 times less.

Framing. Coarse pixels are exactly f x f full pixels (square, like the full ones). The coarse
grid is cw x ch = ceil(W / f) x ceil(H / f); when f does not divide W (or H) that grid covers
W' = cw f >= W columns, extended by (W' - W) / 2 pixels on each side of the same optical axis.
The camera (texgraph.renderer.camera) frames by the aspect ratio, so rendering cw x ch with
the scene's own camera would shift and scale the view; instead the coarse scene pins the full
view's camera: the position the W x H render would use (a framed default included), and the
field of view widened by W' / W, H' / H (perspective: tan(fov / 2) scaled by H' / H, which
also scales the horizontal tangent by W' / W at the cw : ch aspect; orthographic: the extent
scaled by W' / W, H' / H). Every full pixel centre then maps to a known place in the coarse
grid: coarse coordinate u = (j + 0.5 + (W' - W) / 2) / f - 0.5 (coarse pixel centres at
integers), likewise for rows.

Footprints are the coarse pixels' (the renderer's ray differentials at the coarse size), so
the nodes' band-limiting matches the coarse sampling: the same look, no added aliasing.

Upsampling is bilinear (edges clamped), in premultiplied alpha: smooth like the page's own
image scaling (browsers scale premultiplied too), and closer to the full image than nearest
(the bilinear tent is a better reconstruction of the low-passed signal than blocks); a
transparent region keeps its own colour (the background's), and the silhouette's edge is
not darkened by it. About 20 ms at 512^2 on a loaded 2-core machine (``upsample``).
"""

from __future__ import annotations

import math

import numpy as np


def coarse_size(width: int, height: int, factor: int) -> tuple[int, int]:
    """(ceil(W / f), ceil(H / f)): the coarse grid's pixels."""
    return -(-width // factor), -(-height // factor)


def placement(width: int, height: int, factor: int) -> dict[str, list]:
    """The stats that place a cw x ch coarse image on the W x H view (module doc's framing):
    ``coarse_grid`` [cw, ch] (pixels) and ``coarse_offset`` [ox, oy] = ((cw f - W) / 2,
    (ch f - H) / 2), in full pixels, a multiple of 0.5: scaled by f, the image covers the
    view from (-ox, -oy) to (W + ox, H + oy). Both offsets are 0 when f divides W and H; the
    image then scales to the view exactly as a W x H image does (same aspect ratio)."""
    cw, ch = coarse_size(width, height, factor)
    return {"coarse_grid": [cw, ch],
            "coarse_offset": [(cw * factor - width) / 2.0, (ch * factor - height) / 2.0]}


def coarse_scene(scene, width: int, height: int, factor: int):
    """The scene whose cw x ch render has coarse pixels of exactly f x f full pixels on the
    W x H view (module doc). The scene itself when f divides both sides (the framing is
    then the same as it is)."""
    from texgraph.renderer.camera import setup_camera

    cw, ch = coarse_size(width, height, factor)
    wx, hy = cw * factor / width, ch * factor / height
    if wx == 1.0 and hy == 1.0:
        return scene
    cam = scene.camera
    setup = setup_camera(cam, scene.geometry, width, height)
    # keyword names, not string keys: the page and service quote no node param names
    # (tests/test_declarations.py), and a camera field shares one
    pinned = tuple(float(c) for c in setup.position)
    if setup.ortho:
        update = dict(position=pinned, extent=(setup.sx_scale * wx, setup.sy_scale * hy))
    else:
        update = dict(position=pinned, fov=math.degrees(2.0 * math.atan(setup.sy_scale * hy)))
    # model_copy keeps the loaded mesh data (private attributes) and skips re-validation
    return scene.model_copy(update={"camera": cam.model_copy(update=update)})


def _axis(n: int, coarse: int, factor: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i0, i1, t) of the n full pixels along one axis: the two coarse neighbours and the
    weight of the second (module doc's coarse coordinate, clamped at the edges)."""
    u = (np.arange(n) + 0.5 + (coarse * factor - n) / 2.0) / factor - 0.5
    u = np.clip(u, 0.0, coarse - 1)
    i0 = np.floor(u).astype(np.intp)
    return i0, np.minimum(i0 + 1, coarse - 1), u - i0


def upsample(image: np.ndarray, width: int, height: int, factor: int) -> np.ndarray:
    """The (ch, cw, 4) uint8 coarse render as an (H, W, 4) uint8 image: bilinear in
    premultiplied alpha (module doc). Where a pixel's four coarse neighbours have one alpha,
    premultiplied and straight interpolation agree, and Pillow's straight resampling over the
    source box that puts full pixel j at coarse coordinate u does it (C; its renormalised
    edge weights are the edge clamp); that keeps a transparent region's colour (the
    background's). Only the silhouette band, where the alphas differ, is redone here,
    premultiplied (a full premultiplied pass in NumPy cost ~40 ms at 512^2)."""
    from PIL import Image

    ch, cw = image.shape[:2]
    image = np.ascontiguousarray(image, np.uint8)
    px, py = (cw * factor - width) / 2.0, (ch * factor - height) / 2.0
    box = (px / factor, py / factor, (px + width) / factor, (py + height) / factor)
    # "RGBX": Pillow resamples RGBA premultiplied (black where transparent); RGBX's four
    # bands are resampled straight, alpha (the X band) included
    out = np.array(Image.fromarray(image, "RGBX").resize((width, height), Image.BILINEAR,
                                                         box=box))
    alpha = image[..., 3]
    edge = np.pad(alpha, ((0, 1), (0, 1)), mode="edge")
    lo = np.minimum(np.minimum(edge[:-1, :-1], edge[:-1, 1:]),
                    np.minimum(edge[1:, :-1], edge[1:, 1:]))
    hi = np.maximum(np.maximum(edge[:-1, :-1], edge[:-1, 1:]),
                    np.maximum(edge[1:, :-1], edge[1:, 1:]))
    mixed_cell = lo != hi  # the 2 x 2 coarse cell whose top-left is (i, k) mixes alphas
    x0, x1, tx = _axis(width, cw, factor)
    y0, y1, ty = _axis(height, ch, factor)
    rows, cols = np.nonzero(mixed_cell[y0][:, x0])
    if rows.size:
        pm = image.astype(np.float64)
        pm[..., :3] *= pm[..., 3:4] / 255.0
        a0, a1, b0, b1 = y0[rows], y1[rows], x0[cols], x1[cols]
        wy, wx = ty[rows][:, None], tx[cols][:, None]
        v = ((pm[a0, b0] * (1 - wx) + pm[a0, b1] * wx) * (1 - wy)
             + (pm[a1, b0] * (1 - wx) + pm[a1, b1] * wx) * wy)
        a = v[:, 3:4]
        rgb = np.where(a > 0, v[:, :3] * 255.0 / np.maximum(a, 1e-9), out[rows, cols, :3])
        band = np.concatenate([rgb, a], axis=1)
        out[rows, cols] = np.clip(np.rint(band), 0, 255).astype(np.uint8)
    return out
