"""Colour adjustment nodes: ``hsv_adjust``.

HSV here is the hexcone model of Smith (1978) as Python's ``colorsys`` defines it, applied
to linear RGB: V = max(r, g, b), S = (V - min) / V (0 for black), H in [0, 1) turns (red 0,
green 1/3, blue 2/3). Values above 1 (emission) keep their ratio: V may exceed 1.
"""

from __future__ import annotations

import numpy as np

from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register

F32 = np.float32


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) float64 RGB (>= 0) -> (N, 3) HSV, H in [0, 1)."""
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    v = rgb.max(axis=1)
    delta = v - rgb.min(axis=1)
    s = np.divide(delta, v, out=np.zeros_like(v), where=v > 0)
    safe = np.where(delta > 0, delta, 1.0)
    h = np.where(v == r, (g - b) / safe, np.where(v == g, 2.0 + (b - r) / safe,
                                                   4.0 + (r - g) / safe))
    h = np.where(delta > 0, (h / 6.0) % 1.0, 0.0)
    return np.stack([h, s, v], axis=1)


def hsv_to_rgb(hsv: np.ndarray) -> np.ndarray:
    """(N, 3) HSV (H in turns, any real; S in [0, 1]; V >= 0) -> (N, 3) float64 RGB."""
    h, s, v = (hsv[:, 0] % 1.0) * 6.0, hsv[:, 1], hsv[:, 2]
    i = np.minimum(np.floor(h), 5.0).astype(np.int64)
    f = h - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    table = np.stack([np.stack(c, axis=1) for c in (
        (v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))], axis=0)
    return table[i, np.arange(len(i))]


def _hsv_adjust(ctx, inputs, params):
    rgb = np.maximum(np.nan_to_num(inputs["color"].astype(np.float64), nan=0.0), 0.0)
    hsv = rgb_to_hsv(rgb)
    hsv[:, 0] += params["hue"] / 360.0
    hsv[:, 1] = np.clip(hsv[:, 1] * params["saturation"], 0.0, 1.0)
    hsv[:, 2] *= params["value"]
    return {"color": np.minimum(hsv_to_rgb(hsv), 1e30).astype(F32)}


register(NodeSpec(
    type="hsv_adjust",
    doc="Shift the hue and scale the saturation and value of a colour (HSV hexcone model "
        "on linear RGB; negative components count as 0).",
    category="color",
    inputs=(InputSpec(name="color", socket="color", default=(0.5, 0.5, 0.5),
                      doc="colour to adjust, linear RGB"),),
    outputs=(OutputSpec(name="color", socket="color", doc="adjusted colour, linear RGB"),),
    params=(ParamSpec(name="hue", kind="float", default=0.0, doc="hue rotation", min=-3600.0,
                      max=3600.0, soft_max=180.0, unit="degrees"),
            ParamSpec(name="saturation", kind="float", default=1.0,
                      doc="saturation multiplier (0 = grey; the result is clamped to 1)",
                      min=0.0, max=100.0, soft_max=2.0),
            ParamSpec(name="value", kind="float", default=1.0,
                      doc="value (brightness) multiplier", min=0.0, max=1e6, soft_max=2.0)),
    fn=_hsv_adjust))
