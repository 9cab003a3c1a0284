"""Noise nodes: perlin, fbm, turbulence, ridged, cells; and the sampling helpers every
procedural node shares (pattern nodes: texgraph.nodes.pattern_nodes; domain_warp:
texgraph.nodes.warp).

Shared conventions
------------------
* Input ``p`` (vector, optional): where to sample; unconnected = the context position ctx.p.
* Transform (texgraph.nodes.transform): pattern-space q = R (p * scale * scale_xyz) + offset,
  R = Rz Ry Rx from ``rotation`` (degrees; about x first, then y, then z). ``scale`` is a
  frequency: larger = smaller features. ``offset`` is in pattern units (after scaling).
* ``speed`` (noise nodes, wood, marble, domain_warp; texgraph.nodes.params.SPEED):
  w = time * speed is the fourth noise coordinate (noise cells per second). speed 0
  evaluates the 3-D noise and makes the node time-independent; the 4-D noise at w = 0
  equals the 3-D one, so the look does not jump.
* ``seed``: 0 = Ken Perlin's permutation. ``period`` (noise nodes): tile every ``period``
  pattern units (0 = no tiling).
* ``antialias``: ``auto`` band-limits with the sample footprint -- the fractal nodes (perlin,
  fbm, turbulence, ridged; marble's turbulence) take the pixel's two screen-axis steps
  through the transform into noise space and evaluate the octaves near the pixel frequency
  at 2 or 4 taps across it, paid for by the octaves above it that are no longer evaluated
  (texgraph/kernels/fractal_taps.py, octave_fade.py); wood and domain_warp fade octaves by
  the isotropic width ctx.dp_width * scale (texgraph.noise's rule); the pattern nodes filter
  their profiles (texgraph.nodes.pattern_nodes). ``off`` point-samples. With a connected
  ``p`` the footprint is still the context's (p is assumed to vary like ctx.p at that
  scale).
* ``active_if`` (texgraph.core.conditions): perlin's speed needs dims 4d; a fractal node's
  params need octaves > 0 (else the value is 0), gain and feedback octaves > 1 (octave 0 has
  amplitude 1, no feedback). Not marked: lacunarity at octaves <= 1 (octave 0's footprint
  fade counts lacunarity steps: it acts unless antialias is off, an "or").
* A fractal node's work per sample (``cost``) is its octaves (params.octave_cost).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register, when
from texgraph.kernels import cells as kc
from texgraph.kernels import fractal_taps as kt
from texgraph.kernels import gradient_noise as kn
from texgraph.kernels import pointwise as kpw
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.kernels.octave_fade import SINGLE
from texgraph.kernels.parallel import run
from texgraph.nodes.params import AA, FRACTAL, PERIOD, SEED, SPEED, octave_cost
from texgraph.nodes.transform import TRANSFORM_PARAMS, footprint_scale, transform_matrix

F32 = np.float32
NO_FOOTPRINT = ro(np.zeros(1, F32))
P_INPUT = (InputSpec(name="p", socket="vector", default=None,
                     doc="sample position (unconnected: the context position)"),)


def transform_params(scale: float) -> tuple[ParamSpec, ...]:
    """The shared transform params with ``scale`` defaulting to ``scale``."""
    return tuple(dataclasses.replace(p, default=scale) if p.name == "scale" else p
                 for p in TRANSFORM_PARAMS)


def animated(params) -> bool:
    """Whether the fractal kernels run 4-D (w = time * speed) for these params."""
    return params.get("speed", 0.0) != 0.0


def points(ctx, inputs) -> np.ndarray:
    p = inputs.get("p")
    return np.ascontiguousarray(ctx.p if p is None else p, np.float64)


def affine(params) -> np.ndarray:
    """(3, 4) float64: [M | offset], q = M p + offset."""
    return np.hstack([transform_matrix(params), np.asarray(params["offset"], np.float64)[:, None]])


def scaled_footprint(ctx, scale: float) -> np.ndarray:
    """ctx.dp_width * |scale| as float32 (N,), or (1,) when one footprint stands for all (a
    bake): formed in float64 and rounded once, capped at 1e30 (NaN stays NaN: the fractal
    kernels read it as no footprint)."""
    dw = np.ascontiguousarray(ctx.dp_width[:1] if ctx.footprint_uniform else ctx.dp_width, F32)
    out = np.empty(dw.shape[0], F32)
    run(kpw.scale_footprint, dw.shape[0], ro(dw), float(abs(scale)), out)
    return out


def footprint(ctx, params, extra: float = 1.0) -> np.ndarray:
    """Isotropic footprint (N,) float32 in pattern units, or ``NO_FOOTPRINT`` for
    antialias off."""
    if params["antialias"] == "off":
        return NO_FOOTPRINT
    return scaled_footprint(ctx, min(footprint_scale(params) * extra, 1e30))


class Taps(NamedTuple):
    """A footprint as the tap kernels (kernels/fractal_taps.py) read it: geo = (dp_width,
    duv_dx, duv_dy, dpdu, dpdv) as read-only flat float32 arrays plus the footprint's scale
    (float), and whether they hold one sample for all (a bake); nothing is expanded to N
    rows and no (N,) footprint is formed (the kernels scale dp_width where they need it)."""

    geo: tuple
    uniform: bool


def tap_footprint(ctx, params, extra: float = 1.0):
    """``footprint`` for the tap kernels: a ``Taps``, or ``NO_FOOTPRINT`` for antialias
    off."""
    if params["antialias"] == "off":
        return NO_FOOTPRINT
    uniform = bool(ctx.footprint_uniform)
    fields = (ctx.dp_width, ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)
    if uniform:
        fields = tuple(a[:1] for a in fields)
    flat = tuple(ro(np.ascontiguousarray(a, F32).reshape(-1)) for a in fields)
    return Taps((*flat, float(min(footprint_scale(params) * extra, 1e30))), uniform)


_NO_SLOTS = (np.zeros(0, F32), np.zeros(0, F32), np.zeros(0, np.uint8))  # outputs: writable


def fractal(ctx, p, xf, fw, params, mode, octaves, lacunarity=2.0, gain=0.5, offset=1.0,
            feedback=2.0, period=0, slots=None) -> np.ndarray:
    """(N,) float32 fractal noise of the points p through the affine xf, 3-D or (when the
    node is animated) 4-D with w = time * speed. fw: ``NO_FOOTPRINT`` (point sampling), an
    isotropic footprint (``footprint``: texgraph.noise's rule) or a ``Taps``
    (``tap_footprint``: the octaves band-limited by footprint taps, kernels/fractal_taps.py,
    the screen-axis steps of ctx through xf's linear part). ``slots``: (slots (N * 4,),
    spread (N,), codes (N,)) for fractal_taps to fill (marble). A uniform ``Taps`` (a bake)
    whose plan needs no taps runs as point sampling with fractal_taps' per-octave weights,
    and the slots are filled as fractal_taps fills them then: the same values at point
    sampling's cost."""
    n = p.shape[0]
    out = np.empty(n, F32)
    tab = kn.tables(params["seed"])
    args = (float(octaves), float(lacunarity), float(gain), float(offset), float(feedback),
            int(mode), int(period), np.float32, out)
    w = np.array([ctx.time * params["speed"]], np.float64) if animated(params) else None
    plan = ()  # a bake's per-octave weights (fractal_taps.plan_uniform), when they do
    if isinstance(fw, Taps):
        mx = ro(np.ascontiguousarray(xf[:, :3], F32).reshape(-1))
        if fw.uniform:
            kinds, weights = np.zeros(kn.MAX_OCTAVES, np.int64), np.ones(kn.MAX_OCTAVES, F32)
            spread = np.zeros(1, F32)
            if kt.plan_uniform(fw.geo, mx, *args[:3], int(mode), kinds, weights, spread):
                fw, plan = NO_FOOTPRINT, (ro(kinds), ro(weights))
    if isinstance(fw, Taps):
        extra = _NO_SLOTS if slots is None else slots
        if w is None:
            run(kt.fractal3t, n, ro(p), ro(xf), fw.geo, fw.uniform, mx, tab, *args, *extra)
        else:
            run(kt.fractal4t, n, ro(p), ro(w), ro(xf), fw.geo, fw.uniform, mx, tab, *args,
                *extra)
    elif w is None:
        run(kn.fractal3, n, ro(p), ro(xf), ro(fw), tab, *args, *plan)
    else:
        run(kn.fractal4, n, ro(p), ro(w), ro(xf), ro(fw), tab, *args, *plan)
    if plan and slots is not None:  # what fractal_taps writes at one tap per octave
        slots[0].reshape(n, 4)[:] = out[:, None]
        slots[1][:] = spread[0]
        slots[2][:] = SINGLE
    return out


def _perlin(ctx, inputs, params):
    xf = affine(params)
    if params["dims"] == "2d":
        xf[2] = 0.0
    local = dict(params, speed=params["speed"] if params["dims"] == "4d" else 0.0)
    v = fractal(ctx, points(ctx, inputs), xf, tap_footprint(ctx, params), local, kn.FBM, 1.0,
                period=params["period"])
    return {"value": v}


register(NodeSpec(
    type="perlin",
    doc="Ken Perlin's improved gradient noise, value in about [-1, 1] (0 on lattice points). "
        "dims: 2d uses (q.x, q.y) only, 3d the solid noise, 4d animates with "
        "w = time * speed.",
    category="noise", inputs=P_INPUT,
    outputs=(OutputSpec(name="value", socket="float", doc="noise value, about [-1, 1]"),),
    params=(ParamSpec(name="dims", kind="enum", default="3d",
                      doc="2d: plane noise; 3d: solid noise; 4d: solid noise animated by "
                          "time * speed", choices=("2d", "3d", "4d")),
            *transform_params(4.0), *when((SPEED,), ("dims", "==", "4d")), SEED, PERIOD, AA),
    fn=_perlin))


def _fractal_node(mode):
    def fn(ctx, inputs, params):
        v = fractal(ctx, points(ctx, inputs), affine(params), tap_footprint(ctx, params), params,
                    mode, params["octaves"], params["lacunarity"], params["gain"],
                    params.get("ridge_offset", 1.0), params.get("feedback", 2.0),
                    params["period"])
        return {"value": v}
    return fn


_FRACTAL_DOCS = {
    "fbm": ("Fractional Brownian motion: octaves of Perlin noise, amplitude gain**i at "
            "frequency lacunarity**i. Mean 0, within +-(1 - gain**n) / (1 - gain); about +-1.3 "
            "for the defaults (99.8% of values within +-0.9).", kn.FBM),
    "turbulence": ("Perlin's turbulence: the sum of |noise| over octaves, >= 0 (about "
                   "[0, 1.4] for the defaults, mean ~0.4).", kn.TURBULENCE),
    "ridged": ("Musgrave's ridged multifractal: (offset - |noise|)**2 per octave, weighted "
               "by the previous octave, >= 0 (about [0, 1.9] for the defaults, mean ~1.15).",
               kn.RIDGED),
}
_RIDGE = (ParamSpec(name="ridge_offset", kind="float", default=1.0,
                    doc="ridge offset: the value |noise| is subtracted from", min=0.0, max=4.0),
          ParamSpec(name="feedback", kind="float", default=2.0,
                    doc="how strongly each octave is weighted by the previous one "
                        "(Musgrave's gain)", min=0.0, max=16.0, soft_max=4.0))


def _fractal_params(mode) -> tuple[ParamSpec, ...]:
    """octaves 0 sums nothing (value 0): every other param needs octaves > 0; gain and
    feedback act from octave 1 on, so they need octaves > 1."""
    specs = (*FRACTAL, *(_RIDGE if mode == kn.RIDGED else ()), *transform_params(4.0), SPEED,
             SEED, PERIOD, AA)
    specs = when(specs, ("octaves", ">", 1.0), only=("gain", "feedback"))
    return when(specs, ("octaves", ">", 0.0), skip=("octaves", "gain", "feedback"))


for _type, (_doc, _mode) in _FRACTAL_DOCS.items():
    register(NodeSpec(
        type=_type, doc=_doc, category="noise", inputs=P_INPUT,
        outputs=(OutputSpec(name="value", socket="float", doc="fractal noise value"),),
        params=_fractal_params(_mode), fn=_fractal_node(_mode), cost=octave_cost))


def _cells(ctx, inputs, params):
    p = points(ctx, inputs)
    n = p.shape[0]
    f1, f2, cid = np.empty(n, F32), np.empty(n, F32), np.empty(n, F32)
    run(kc.cells3, n, ro(p), ro(affine(params)), int(params["seed"]), float(params["jitter"]),
        int(params["period"]), np.float32, f1, f2, cid)
    return {"f1": f1, "f2": f2, "f2_f1": f2 - f1, "id": cid}


register(NodeSpec(
    type="cells",
    doc="Worley (cellular) noise: one feature point per unit cell of pattern space; distances "
        "to the nearest (f1) and second nearest (f2) point, and a per-cell id. Point sampled.",
    category="noise", inputs=P_INPUT,
    outputs=(OutputSpec(name="f1", socket="float",
                        doc="distance to the nearest feature point, [0, ~1.2]"),
             OutputSpec(name="f2", socket="float",
                        doc="distance to the second nearest feature point, [0, ~1.3]"),
             OutputSpec(name="f2_f1", socket="float", doc="f2 - f1: 0 on cell borders"),
             OutputSpec(name="id", socket="float",
                        doc="id of the nearest cell, uniform in [0, 1)")),
    params=(ParamSpec(name="jitter", kind="float", default=1.0,
                      doc="how far feature points stray from cell centres (0 = a regular "
                          "grid)", min=0.0, max=1.0),
            *transform_params(4.0), SEED, PERIOD),
    fn=_cells))
