"""Material channels: names, socket types, defaults and clamping.

A graph's ``outputs`` maps channel names to links or literals. Unset channels take the
defaults below. ``diffuse``, ``specular``, ``ambient`` (the k reflectances), ``opacity`` and
``reflectivity`` are clamped to [0, 1]; ``emission`` to [0, inf) and ``shininess`` to
[0, MAX_SHININESS]; ``height`` is unbounded (surface units scaled by the bump strength);
``normal`` is a tangent-space vector (renormalised by the renderer, (0, 0, 1) = unperturbed).
``ambient`` defaults to the diffuse channel (ka = kd), as most material editors do.
Colour to float (luminance) uses ``LUMA``, the Rec. 709 weights on linear RGB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_SHININESS = 1.0e4
LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)  # Rec. 709 / sRGB primaries, linear
LUMA.setflags(write=False)


@dataclass(frozen=True)
class Channel:
    name: str
    socket: str  # "float" | "color" | "vector"
    default: object  # a literal, or the name of another channel to copy
    lo: float | None
    hi: float | None
    doc: str


CHANNELS: dict[str, Channel] = {c.name: c for c in (
    Channel("diffuse", "color", (0.8, 0.8, 0.8), 0.0, 1.0, "kd, diffuse reflectance (RGB)"),
    Channel("specular", "color", (0.0, 0.0, 0.0), 0.0, 1.0, "ks, specular reflectance (RGB)"),
    Channel("shininess", "float", 32.0, 0.0, MAX_SHININESS, "n, the specular exponent"),
    Channel("ambient", "color", "diffuse", 0.0, 1.0, "ka, ambient reflectance (RGB)"),
    Channel("emission", "color", (0.0, 0.0, 0.0), 0.0, None, "Ie, self-emission (RGB, unbounded)"),
    Channel("opacity", "float", 1.0, 0.0, 1.0, "coverage: 0 hides the surface"),
    Channel("height", "float", 0.0, None, None, "bump height field (surface units)"),
    Channel("normal", "vector", (0.0, 0.0, 1.0), None, None, "tangent-space normal"),
    Channel("reflectivity", "float", 0.0, 0.0, 1.0, "weight of the environment reflection"),
)}
