"""Float64 reference formulas for the renderer tests (and checks of the oracle itself).

Everything here is written from the seed chapter / docs/scene.md, not from the renderer:
pixel centres of the orthographic plane, the Phong / Blinn-Phong sum (3.7 with 3.3, 3.4, 3.9),
decay and spot factors, a fake ``evaluate`` callback and small helpers.
"""

from __future__ import annotations

import math

import numpy as np

from texgraph.core.channels import CHANNELS

DECAY = {"none": (1.0, 0.0, 0.0), "inverse-linear": (0.0, 1.0, 0.0),
         "inverse-square": (0.0, 0.0, 1.0)}


def plane_pixels(width, height):
    """x, y (H*W,) float64 of the orthographic plane's pixel centres (row-major)."""
    j = np.arange(width)
    i = np.arange(height)
    x = -1.0 + 2.0 * (j + 0.5) / width
    y = 1.0 - 2.0 * (i + 0.5) / height
    return np.tile(x, height), np.repeat(y, width)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rgb(v):
    return np.broadcast_to(np.asarray(v, np.float64), (3,)) if np.ndim(v) <= 1 else v


def shade_ref(N, V, P, kd, ks, n, ka, ke, lights, model="phong"):
    """I = Ie + Ia ka + sum att spot (Id kd max(N.L, 0) + Is ks S), S = 0 where N.L <= 0."""
    N, V, P = (np.asarray(a, np.float64) for a in (N, V, P))
    m = N.shape[0]
    kd, ks, ka, ke = (np.broadcast_to(np.asarray(a, np.float64), (m, 3)) for a in
                      (kd, ks, ka, ke))
    n = np.broadcast_to(np.asarray(n, np.float64), (m,))
    out = ke.copy()
    for light in lights:
        kind = light.get("type")
        inten = _rgb(light.get("intensity", (1.0, 1.0, 1.0)))
        if kind == "ambient":
            out = out + _rgb(light.get("intensity", (0.05,) * 3)) * ka
            continue
        i_d = _rgb(light.get("diffuse", inten))
        i_s = _rgb(light.get("specular", inten))
        att = np.ones(m)
        if kind == "directional":
            L = np.broadcast_to(-unit(light["direction"]), (m, 3))
        else:
            lv = np.asarray(light["position"], np.float64) - P
            d = np.linalg.norm(lv, axis=1)
            L = lv / d[:, None]
            dec = light.get("decay", "none")
            c, a, b = DECAY[dec] if isinstance(dec, str) else (
                dec.get("constant", 1.0), dec.get("linear", 0.0), dec.get("quadratic", 0.0))
            att = 1.0 / (c + a * d + b * d * d)
            if kind == "spot":
                D = unit(light["direction"])
                cs = -(L @ D)
                cut = math.cos(math.radians(light.get("cutoff", 30.0)))
                spot = np.where(cs >= cut, np.maximum(cs, 0.0) ** light.get("exponent", 0.0),
                                0.0)
                pen = light.get("penumbra", 0.0)
                if pen > 0:
                    inner = math.cos(math.radians(light["cutoff"] - pen))
                    t = np.clip((cs - cut) / (inner - cut), 0.0, 1.0)
                    spot = spot * t * t * (3 - 2 * t)
                att = att * spot
        ndl = np.einsum("ij,ij->i", N, L)
        if model == "phong":
            R = 2.0 * ndl[:, None] * N - L
            x = np.maximum(np.einsum("ij,ij->i", R, V), 0.0)
        else:
            H = unit(L + V)
            x = np.maximum(np.einsum("ij,ij->i", N, H), 0.0)
        spec = np.where(ndl > 0, x ** n, 0.0)  # numpy: 0.0 ** 0.0 == 1.0
        out = out + att[:, None] * (i_d * kd * np.maximum(ndl, 0.0)[:, None]
                                    + i_s * ks * spec[:, None])
    return out


class FakeEval:
    """``evaluate(ctx, channels)``: values from ``funcs[channel](ctx)`` (arrays or constants),
    else the channels.py defaults; records every call."""

    def __init__(self, **funcs):
        self.funcs = funcs
        self.calls = []

    def _value(self, ctx, name):
        ch = CHANNELS[name]
        if name in self.funcs:
            v = self.funcs[name]
            v = v(ctx) if callable(v) else v
        elif isinstance(ch.default, str):
            return self._value(ctx, ch.default)
        else:
            v = ch.default
        shape = (ctx.n,) if ch.socket == "float" else (ctx.n, 3)
        a = np.broadcast_to(np.asarray(v, np.float32), shape).astype(np.float32)
        if ch.lo is not None or ch.hi is not None:
            a = np.clip(a, ch.lo, ch.hi)
        return a

    def __call__(self, ctx, channels):
        self.calls.append((ctx, tuple(channels)))
        out = {c: self._value(ctx, c) for c in channels}
        return out, {"nodes_evaluated": 2, "nodes_cached": 1, "node_times": {"x": 0.001},
                     "warnings": []}


def ortho_plane(**scene):
    base = {"geometry": "plane", "camera": {"projection": "orthographic"}, "lights": [],
            "model": "phong"}
    base.update(scene)
    return base


# ------------------------------------------------------------------ checks of the oracle

def test_plane_pixels_formula():
    x, y = plane_pixels(4, 2)
    assert x[:4].tolist() == [-0.75, -0.25, 0.25, 0.75]
    assert y.tolist() == [0.5] * 4 + [-0.5] * 4


def test_oracle_hand_values():
    # N = V = z, light 60 degrees off N: diffuse cos 60 = 0.5; R is 60 degrees off V.
    s3 = math.sqrt(3.0) / 2.0
    light = {"type": "directional", "direction": (-s3, 0.0, -0.5), "intensity": 2.0}
    z = np.array([[0.0, 0.0, 1.0]])
    got = shade_ref(z, z, np.zeros((1, 3)), 0.5, 1.0, 10.0, 0.0, 0.0, [light])
    assert np.allclose(got, 2.0 * 0.5 * 0.5 + 2.0 * 0.5 ** 10)
    # Blinn: H at 30 degrees from N -> cos(30)^10 specular added
    got = shade_ref(z, z, np.zeros((1, 3)), 0.5, 1.0, 10.0, 0.0, 0.0, [light], "blinn-phong")
    assert np.allclose(got, 0.5 + 2.0 * s3 ** 10)
