"""Figures for docs/figures/ (run by ``make figures``).

* fig3_3_phong_parameters.png: the seed's Figure 3.3. Left, 4 x 4 spheres with kd rising from
  almost 0 to almost 1 left to right and ks rising from 0 to 1 top to bottom, ka = 0 (no
  ambient light, so the unlit lower right is black); right, one column with n from 2 to 50.
* fig3_4_phong_vs_blinn.png: the seed's Figure 3.4. Phong (left, n) beside Blinn-Phong
  (right, 4n) for a back-lit sphere and a plane seen at a grazing angle: at grazing angles the
  Blinn-Phong highlight stretches out as real highlights do, Phong's stays round.
* example_<name>.png: a 512 x 512 sphere preview of every examples/*.json graph
  (texgraph.load / texgraph.render).

The seed figures need no graph: materials are sphere_grid overrides or constants returned by
the ``evaluate`` callback.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import texgraph  # noqa: E402
from texgraph.core.channels import CHANNELS  # noqa: E402
from texgraph.renderer import load_scene, render_scene  # noqa: E402

OUT = ROOT / "docs" / "figures"
KEY_LIGHT = {"type": "directional", "direction": [1.0, -1.0, -1.0], "intensity": 1.0}
BACKGROUND = [0.18, 0.18, 0.2]


def material(**values):
    """An ``evaluate`` callback: constant channels (``values``), defaults for the rest."""

    def evaluate(ctx, channels):
        out = {}
        for c in channels:
            d = values.get(c, CHANNELS[c].default)
            d = values.get(d, CHANNELS[d].default) if isinstance(d, str) else d
            a = np.asarray(d, np.float32)
            out[c] = np.broadcast_to(a, (ctx.n,) + a.shape)
        return out, {}

    return evaluate


def _render(scene: dict, width: int, height: int, evaluate=None) -> np.ndarray:
    img, _ = render_scene(load_scene(scene), width, height, evaluate or material(),
                          output="srgb8")
    return img[..., :3]


def _save(img: np.ndarray, name: str) -> None:
    from PIL import Image

    OUT.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(img)).save(OUT / name)
    print(f"wrote {OUT / name} ({img.shape[1]}x{img.shape[0]})")


def _grid(cells, rows, cols, cell_px, model="phong", lights=(KEY_LIGHT,)):
    scene = {"geometry": {"type": "sphere_grid", "rows": rows, "cols": cols, "spacing": 2.3,
                          "cells": cells},
             "camera": {"projection": "orthographic"}, "model": model,
             "lights": list(lights), "background": BACKGROUND}
    return _render(scene, cols * cell_px, rows * cell_px)


def figure_3_3(cell_px: int = 128) -> np.ndarray:
    kd = [0.05, 0.35, 0.65, 0.95]
    ks = [0.0, 1 / 3, 2 / 3, 1.0]
    hue = np.array([1.0, 0.62, 0.32])
    left = [[{"diffuse": (k * hue).tolist(), "specular": s, "shininess": 20.0} for k in kd]
            for s in ks]
    right = [[{"diffuse": (0.5 * hue).tolist(), "specular": 0.6, "shininess": n}]
             for n in (2.0, 6.0, 17.0, 50.0)]
    a = _grid(left, 4, 4, cell_px)
    b = _grid(right, 4, 1, cell_px)
    gap = np.full((a.shape[0], cell_px // 3, 3), 255, np.uint8)
    return np.concatenate([a, gap, b], axis=1)


def figure_3_4(px: int = 320, n: float = 25.0) -> np.ndarray:
    back_lit = {"camera": {"position": [0.0, 0.0, 5.0]},
                "lights": [{"type": "directional", "direction": [0.35, -0.75, 0.6]},
                           {"type": "ambient", "intensity": 0.35}],
                "background": BACKGROUND}
    grazing = {"geometry": {"type": "plane"},
               "camera": {"position": [0.0, -2.2, 0.35], "target": [0.0, 0.4, 0.0],
                          "up": [0.0, 0.0, 1.0], "fov": 50.0},
               "lights": [{"type": "point", "position": [0.0, 2.6, 0.3]},
                          {"type": "ambient", "intensity": 0.35}],
               "background": BACKGROUND}
    rows = []
    for scene in (back_lit, grazing):
        pair = [_render(dict(scene, model=model), px, px,
                        material(diffuse=(0.35, 0.12, 0.08), specular=(0.8, 0.8, 0.8),
                                 shininess=exponent))
                for model, exponent in (("phong", n), ("blinn-phong", 4 * n))]
        gap = np.full((px, 12, 3), 255, np.uint8)
        rows.append(np.concatenate([pair[0], gap, pair[1]], axis=1))
    hgap = np.full((12, rows[0].shape[1], 3), 255, np.uint8)
    return np.concatenate([rows[0], hgap, rows[1]], axis=0)


def examples() -> None:
    for path in sorted((ROOT / "examples").glob("*.json")):
        try:
            img = texgraph.render(texgraph.load(path), None, 512, 512, output="srgb8")
        except Exception as e:
            print(f"{path.name}: preview failed: {type(e).__name__}: {e}")
            continue
        _save(img[..., :3], f"example_{path.stem}.png")


if __name__ == "__main__":
    _save(figure_3_3(), "fig3_3_phong_parameters.png")
    _save(figure_3_4(), "fig3_4_phong_vs_blinn.png")
    examples()
