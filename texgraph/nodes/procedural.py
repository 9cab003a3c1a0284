"""Procedural nodes: perlin, fbm, turbulence, ridged, cells (noise); wood, marble, checker,
gradient, bricks (patterns).

Shared conventions
------------------
* Input ``p`` (vector, optional): where to sample; unconnected = the context position ctx.p.
* Transform (texgraph.nodes.transform): pattern-space q = R (p * scale * scale_xyz) + offset,
  R = Rz Ry Rx from ``rotation`` (degrees; about x first, then y, then z). ``scale`` is a
  frequency: larger = smaller features. ``offset`` is in pattern units (after scaling).
* ``speed`` (noise nodes, wood, marble): w = time * speed is the fourth noise coordinate
  (noise cells per second). speed 0 evaluates the 3-D noise and makes the node
  time-independent; the 4-D noise at w = 0 equals the 3-D one, so the look does not jump.
* ``seed``: 0 = Ken Perlin's permutation. ``period`` (noise nodes): tile every ``period``
  pattern units (0 = no tiling).
* ``antialias``: ``auto`` band-limits with the sample footprint -- fractal noise drops and
  fades octaves above the Nyquist limit of ctx.dp_width * scale (see texgraph.noise);
  checker and bricks return the exact mean of the pattern over the footprint box (per-axis
  widths max(|M dp/dx|, |M dp/dy|) from the context's uv differentials and tangents, M the
  transform); gradient and wood box-filter their periodic profile (sawtooth, ring cosine)
  over the footprint; marble box-filters its vein sine over the pixel's two screen axes with
  the phase taken as linear across it, plus the turbulence's phase spread
  (kernels/pattern.py ``marble``). ``off`` point-samples. With a connected ``p`` the footprint
  is still the context's (p is assumed to vary like ctx.p at that scale).
* ``active_if`` (texgraph.conditions): perlin's speed needs dims 4d; a fractal node's
  params need octaves > 0 (else the value is 0), gain and feedback octaves > 1 (octave 0 has
  amplitude 1, no feedback). Not marked: lacunarity at octaves <= 1 (octave 0's footprint
  fade counts lacunarity steps: it acts unless antialias is off, an "or"), wood's seed and
  speed (used by the distortion fBm or the grain, another "or").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..kernels import cells as kc
from ..kernels import noise as kn
from ..kernels import pattern as kp
from ..kernels.lowlevel import readonly as ro
from ..kernels.parallel import run
from ..spec import InputSpec as I
from ..spec import NodeSpec, register, when
from ..spec import OutputSpec as O
from ..spec import ParamSpec as P
from ..values import SEED_MAX
from .transform import TRANSFORM_PARAMS, footprint_scale, transform_matrix

F32 = np.float32
_NO_FW = ro(np.zeros(1, F32))
_P_IN = (I("p", "vector", None, "sample position (unconnected: the context position)"),)


def _transform(scale: float) -> tuple[P, ...]:
    return tuple(dataclasses.replace(p, default=scale) if p.name == "scale" else p
                 for p in TRANSFORM_PARAMS)


SPEED = P("speed", "float", 0.0, "animation speed: w = time * speed drives 4-D noise "
          "(0 = static, time-independent)", -1e4, 1e4, soft_max=4.0, unit="cells/s")
SEED = P("seed", "seed", 0, "noise seed (0 = Ken Perlin's permutation)", 0, SEED_MAX)
PERIOD = P("period", "int", 0, "tile the noise every `period` pattern units (0 = no tiling)",
           0, 65536, soft_max=64, unit="pattern units")
AA = P("antialias", "enum", "auto", "auto: filter with the sample footprint; off: point "
       "sampling", choices=("auto", "off"))
OCTAVES = P("octaves", "float", 5.0, "number of octaves; a fraction blends in the last one",
            0.0, float(kn.MAX_OCTAVES), unit="octaves")
LACUNARITY = P("lacunarity", "float", 2.0, "frequency ratio between octaves", 1.01, 8.0)
GAIN = P("gain", "float", 0.5, "amplitude ratio between octaves", 0.0, 2.0, soft_max=1.0)
FRACTAL = (OCTAVES, LACUNARITY, GAIN)


def _animated(params) -> bool:
    return params.get("speed", 0.0) != 0.0


def _points(ctx, inputs) -> np.ndarray:
    p = inputs.get("p")
    return np.ascontiguousarray(ctx.p if p is None else p, np.float64)


def _affine(params) -> np.ndarray:
    """(3, 4) float64: [M | offset], q = M p + offset."""
    return np.hstack([transform_matrix(params), np.asarray(params["offset"], np.float64)[:, None]])


def scaled_footprint(ctx, scale: float) -> np.ndarray:
    """ctx.dp_width * |scale| as float32 (N,), or (1,) when one footprint stands for all (a
    bake): formed in float64 and rounded once, capped at 1e30 (NaN stays NaN: the fractal
    kernels read it as no footprint)."""
    dw = ctx.dp_width[:1] if ctx.footprint_uniform else ctx.dp_width
    return np.minimum(np.multiply(dw, abs(scale), dtype=np.float64), 1e30).astype(F32)


def _fw(ctx, params, extra: float = 1.0) -> np.ndarray:
    """Isotropic footprint (N,) float32 in pattern units, or no limit for antialias off."""
    if params["antialias"] == "off":
        return _NO_FW
    return scaled_footprint(ctx, min(footprint_scale(params) * extra, 1e30))


def _box(ctx, params) -> np.ndarray:
    """Per-axis footprint box widths (N, 3) float64 in pattern space (zeros when off); a
    read-only broadcast of one row when that row stands for all (off, or a uniform
    footprint: a bake)."""
    if params["antialias"] == "off":
        return np.broadcast_to(np.zeros((1, 3)), (ctx.n, 3))
    rows = slice(0, 1) if ctx.footprint_uniform else slice(None)
    m = transform_matrix(params)
    dx = ctx.duv_dx[rows].astype(np.float64)
    dy = ctx.duv_dy[rows].astype(np.float64)
    du, dv = ctx.dpdu[rows].astype(np.float64), ctx.dpdv[rows].astype(np.float64)
    dpdx = (du * dx[:, :1] + dv * dx[:, 1:]) @ m.T
    dpdy = (du * dy[:, :1] + dv * dy[:, 1:]) @ m.T
    box = np.ascontiguousarray(np.minimum(np.maximum(np.abs(dpdx), np.abs(dpdy)), 1e30))
    return np.broadcast_to(box, (ctx.n, 3)) if ctx.footprint_uniform else box


def _box_arg(box: np.ndarray) -> np.ndarray:
    """``_box`` as the pattern kernels take it: (N, 3), or one contiguous row (1, 3) for a
    broadcast (one specialisation per kernel, nothing expanded)."""
    return ro(np.ascontiguousarray(box[:1] if box.strides[0] == 0 else box))


def fractal(ctx, p, xf, fw, params, mode, octaves, lacunarity=2.0, gain=0.5, offset=1.0,
            feedback=2.0, period=0) -> np.ndarray:
    """(N,) float32 fractal noise of the points p through the affine xf, 3-D or (when the
    node is animated) 4-D with w = time * speed."""
    out = np.empty(p.shape[0], F32)
    tab = kn.tables(params["seed"])
    common = (ro(fw), tab, float(octaves), float(lacunarity), float(gain), float(offset),
              float(feedback), int(mode), int(period), np.float32, out)
    if _animated(params):
        w = np.array([ctx.time * params["speed"]], np.float64)
        run(kn.fractal4, p.shape[0], ro(p), ro(w), ro(xf), *common)
    else:
        run(kn.fractal3, p.shape[0], ro(p), ro(xf), *common)
    return out


# --- noise nodes -------------------------------------------------------------------------

def _perlin(ctx, inputs, params):
    xf = _affine(params)
    if params["dims"] == "2d":
        xf[2] = 0.0
    local = dict(params, speed=params["speed"] if params["dims"] == "4d" else 0.0)
    v = fractal(ctx, _points(ctx, inputs), xf, _fw(ctx, params), local, kn.FBM, 1.0,
                period=params["period"])
    return {"value": v}


register(NodeSpec(
    "perlin", "Ken Perlin's improved gradient noise, value in about [-1, 1] (0 on lattice "
    "points). dims: 2d uses (q.x, q.y) only, 3d the solid noise, 4d animates with "
    "w = time * speed.", "noise", _P_IN,
    (O("value", "float", "noise value, about [-1, 1]"),),
    (P("dims", "enum", "3d", "2d: plane noise; 3d: solid noise; 4d: solid noise animated "
       "by time * speed", choices=("2d", "3d", "4d")),
     *_transform(4.0), *when((SPEED,), ("dims", "==", "4d")), SEED, PERIOD, AA),
    _perlin, lambda params: params["dims"] == "4d" and _animated(params)))


def _fractal_node(mode):
    def fn(ctx, inputs, params):
        v = fractal(ctx, _points(ctx, inputs), _affine(params), _fw(ctx, params), params, mode,
                    params["octaves"], params["lacunarity"], params["gain"],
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
_RIDGE = (P("ridge_offset", "float", 1.0, "ridge offset: the value |noise| is subtracted from",
            0.0, 4.0),
          P("feedback", "float", 2.0, "how strongly each octave is weighted by the previous "
            "one (Musgrave's gain)", 0.0, 16.0, soft_max=4.0))


def _fractal_params(mode) -> tuple[P, ...]:
    """octaves 0 sums nothing (value 0): every other param needs octaves > 0; gain and
    feedback act from octave 1 on, so they need octaves > 1."""
    specs = (*FRACTAL, *(_RIDGE if mode == kn.RIDGED else ()), *_transform(4.0), SPEED, SEED,
             PERIOD, AA)
    specs = when(specs, ("octaves", ">", 1.0), only=("gain", "feedback"))
    return when(specs, ("octaves", ">", 0.0), skip=("octaves", "gain", "feedback"))


for _type, (_doc, _mode) in _FRACTAL_DOCS.items():
    register(NodeSpec(
        _type, _doc, "noise", _P_IN, (O("value", "float", "fractal noise value"),),
        _fractal_params(_mode), _fractal_node(_mode), _animated))


def _cells(ctx, inputs, params):
    p = _points(ctx, inputs)
    n = p.shape[0]
    f1, f2, cid = np.empty(n, F32), np.empty(n, F32), np.empty(n, F32)
    run(kc.cells3, n, ro(p), ro(_affine(params)), int(params["seed"]), float(params["jitter"]),
        int(params["period"]), np.float32, f1, f2, cid)
    return {"f1": f1, "f2": f2, "f2_f1": f2 - f1, "id": cid}


register(NodeSpec(
    "cells", "Worley (cellular) noise: one feature point per unit cell of pattern space; "
    "distances to the nearest (f1) and second nearest (f2) point, and a per-cell id. Point "
    "sampled.", "noise", _P_IN,
    (O("f1", "float", "distance to the nearest feature point, [0, ~1.2]"),
     O("f2", "float", "distance to the second nearest feature point, [0, ~1.3]"),
     O("f2_f1", "float", "f2 - f1: 0 on cell borders"),
     O("id", "float", "id of the nearest cell, uniform in [0, 1)")),
    (P("jitter", "float", 1.0, "how far feature points stray from cell centres (0 = a "
       "regular grid)", 0.0, 1.0), *_transform(4.0), SEED, PERIOD),
    _cells))


# --- patterns ----------------------------------------------------------------------------

_QLIM = 1e15  # pattern-space clamp (the pattern kernels clamp there too); NaN reads as 0


def _q(ctx, inputs, params) -> np.ndarray:
    """Pattern-space points (N, 3) float64, finite."""
    p = np.clip(np.nan_to_num(_points(ctx, inputs), nan=0.0), -_QLIM, _QLIM)
    q = p @ transform_matrix(params).T + np.asarray(params["offset"], np.float64)
    return np.ascontiguousarray(np.clip(q, -_QLIM, _QLIM))


def _wood(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    n = q.shape[0]
    fw = _fw(ctx, params)
    ns, gs = params["noise_scale"], params["grain_scale"]
    ident = np.hstack([np.eye(3), np.zeros((3, 1))])
    d = fractal(ctx, q, ident * ns, _fw(ctx, params, ns), params, kn.FBM, params["octaves"])
    grain = fractal(ctx, q, ident * np.array([[gs / 20.0], [gs], [gs]]),
                    _fw(ctx, params, gs), params, kn.FBM, 2.0)
    r = np.hypot(q[:, 1], q[:, 2]) + params["distortion"] * d.astype(np.float64)
    t = 2.0 * np.pi * params["rings"] * r
    # the ring cosine box-filtered over the footprint: sin(x) / x, x = half the phase width
    k = 1.0 if fw is _NO_FW else np.sinc(params["rings"] * fw.astype(np.float64))
    ring = 0.5 - 0.5 * np.cos(t) * k
    v = np.clip(ring + params["grain"] * grain.astype(np.float64), 0.0, 1.0)
    return {"value": v.astype(F32).reshape(n)}


register(NodeSpec(
    "wood", "Wood rings: r = distance from the pattern-space x axis, perturbed by fBm; value "
    "0.5 - 0.5 cos(2 pi rings r) plus fine grain streaks along the axis, in [0, 1].",
    "pattern", _P_IN, (O("value", "float", "ring pattern in [0, 1] (0 = early wood)"),),
    (P("rings", "float", 8.0, "rings per pattern unit of radius", 0.0, 1e4, soft_max=40.0,
       unit="1/unit"),
     P("distortion", "float", 0.1, "how far the fBm moves the rings", 0.0, 100.0,
       soft_max=1.0, unit="pattern units", active_if=(("octaves", ">", 0.0),)),
     P("noise_scale", "float", 2.0, "frequency of the distortion fBm", 0.0, 1e4,
       soft_max=20.0, unit="1/unit",
       active_if=(("distortion", "!=", 0.0), ("octaves", ">", 0.0))),
     dataclasses.replace(OCTAVES, default=3.0, active_if=(("distortion", "!=", 0.0),)),
     P("grain", "float", 0.1, "strength of the grain streaks", 0.0, 1.0),
     P("grain_scale", "float", 40.0, "frequency of the grain across the axis (20x lower "
       "along it)", 0.0, 1e5, soft_max=200.0, unit="1/unit",
       active_if=(("grain", "!=", 0.0),)),
     *_transform(1.0), SPEED, SEED, AA),
    _wood, _animated))


def _marble(ctx, inputs, params):
    p = _points(ctx, inputs)
    n = p.shape[0]
    d = np.asarray(params["direction"], np.float64)
    norm = np.linalg.norm(d)
    d = d / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
    xf = _affine(params)
    lin = np.append(d @ xf[:, :3], d @ xf[:, 3])
    fw = _fw(ctx, params, MARBLE_CUT)
    turb = fractal(ctx, p, xf, fw, params, kn.TURBULENCE, params["octaves"],
                   params["lacunarity"], params["gain"])
    animated = _animated(params)
    var_abs = (kn.SQ_MEAN4 - kn.ABS_MEAN4 ** 2) if animated else (kn.SQ_MEAN3 - kn.ABS_MEAN3 ** 2)
    lac, gain = float(params["lacunarity"]), float(params["gain"])
    rows, uniform = _differentials(ctx, fw)
    out = np.empty(n, F32)
    run(kp.marble, n, ro(p), ro(lin), ro(turb), float(params["frequency"]),
        float(params["amplitude"]), fw is not _NO_FW, *rows, uniform,
        ro(np.ascontiguousarray(xf[:, :3])), 1.0 / np.log2(lac), float(params["octaves"]),
        gain * gain, (gain * lac) ** 2, float(var_abs), GRAD2_4 if animated else GRAD2_3, out)
    return {"value": out}


def _differentials(ctx, fw):
    """(fw, duv_dx, duv_dy, dpdu, dpdv) as read-only contiguous flat float32 arrays, and
    whether they hold one sample for all: a bake's broadcast constants, or antialias off
    (the kernel reads none of them). Nothing is expanded to N rows then."""
    fields = (ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)
    uniform = fw is _NO_FW or ctx.footprint_uniform  # else _fw gave (N,) values
    if uniform:
        fields = tuple(a[:1] for a in fields)
    return tuple(ro(np.ascontiguousarray(a, F32).reshape(-1)) for a in (fw, *fields)), uniform


# Band-limited marble (kernels/pattern.py ``marble``): the vein sine is box-filtered over the
# pixel with the phase taken as linear across it, plus a Gaussian spread for the turbulence
# octaves the footprint drops and for the phase slope of the kept ones. E|grad noise|^2 at
# unit frequency, measured over 1e6 points (3-D; 4-D: the xyz part):
GRAD2_3, GRAD2_4 = 1.50, 1.45
# The turbulence inside the sine is cut one octave (lacunarity 2) earlier than the fractal
# nodes': measured against 256 spp references on planes and spheres (docs/accuracy.md) the
# filtered phase spread is closer than the octaves between, and it is cheaper.
MARBLE_CUT = 2.0


register(NodeSpec(
    "marble", "Marble veins: 0.5 + 0.5 sin(frequency (q . direction) + amplitude "
    "turbulence(q)), in [0, 1].", "pattern", _P_IN,
    (O("value", "float", "vein pattern in [0, 1]"),),
    (P("frequency", "float", 5.0, "vein frequency along the direction", 0.0, 1e4,
       soft_max=50.0, unit="radians/unit"),
     P("direction", "vector", (1.0, 0.0, 0.0), "direction across the veins (normalised; zero "
       "means x)", -1e6, 1e6, active_if=(("frequency", "!=", 0.0),)),
     P("amplitude", "float", 4.0, "how strongly turbulence bends the veins", 0.0, 1e4,
       soft_max=20.0, unit="radians", active_if=(("octaves", ">", 0.0),)),
     *when((OCTAVES,), ("amplitude", "!=", 0.0)),
     *when((LACUNARITY, GAIN), ("amplitude", "!=", 0.0), ("octaves", ">", 0.0)),
     *_transform(3.0),
     *when((SPEED, SEED), ("amplitude", "!=", 0.0), ("octaves", ">", 0.0)), AA),
    _marble, _animated))


def _checker(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    out = np.empty(q.shape[0], F32)
    run(kp.checker3, q.shape[0], ro(q), _box_arg(_box(ctx, params)), out)
    return {"value": out}


register(NodeSpec(
    "checker", "3-D checkerboard of unit cells in pattern space: 1 where floor(x) + floor(y) + "
    "floor(z) is even, else 0 (a bake sees the z = 0 plane: a 2-D checker). antialias auto "
    "returns the exact box-filtered coverage.", "pattern", _P_IN,
    (O("value", "float", "1 on even cells, 0 on odd ones (fractional when filtered)"),),
    (*_transform(8.0), AA), _checker))


_KINDS = ("linear", "radial", "spherical", "angular")
_REPEATS = ("clamp", "repeat", "mirror")


def _gradient(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    fw = _fw(ctx, params)
    w = np.zeros(q.shape[0]) if fw is _NO_FW else np.broadcast_to(fw.astype(np.float64),
                                                                  (q.shape[0],))
    out = np.empty(q.shape[0], F32)
    run(kp.gradient, q.shape[0], ro(q), ro(np.ascontiguousarray(w)), _KINDS.index(params["kind"]),
        _REPEATS.index(params["repeat"]), out)
    return {"value": out}


register(NodeSpec(
    "gradient", "A ramp t in pattern space: linear t = q.x, radial t = |q.xy|, spherical "
    "t = |q|, angular t = atan2(q.y, q.x) / 2 pi + 0.5; then clamped, repeated (sawtooth) or "
    "mirrored (triangle) into [0, 1].", "pattern", _P_IN,
    (O("value", "float", "ramp value in [0, 1]"),),
    (P("kind", "enum", "linear", "ramp shape", choices=_KINDS),
     P("repeat", "enum", "clamp", "what happens outside [0, 1] (angular always wraps)",
       choices=_REPEATS, active_if=(("kind", "!=", "angular"),)),
     *_transform(1.0), AA), _gradient))


def _bricks(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    n = q.shape[0]
    mask, bid = np.empty(n, F32), np.empty(n, F32)
    run(kp.bricks, n, ro(q), _box_arg(_box(ctx, params)), float(params["brick_width"]),
        float(params["brick_height"]), float(params["mortar_width"]), float(params["row_shift"]),
        int(params["seed"]), mask, bid)
    return {"mask": mask, "mortar": (1.0 - mask).astype(F32), "id": bid}


register(NodeSpec(
    "bricks", "Running-bond bricks in the pattern-space xy plane; row k is shifted by "
    "k * row_shift brick widths. antialias auto returns the exact box-filtered coverage.",
    "pattern", _P_IN,
    (O("mask", "float", "1 on bricks, 0 on mortar (fractional when filtered)"),
     O("mortar", "float", "1 - mask"),
     O("id", "float", "id of the brick under the sample centre, uniform in [0, 1)")),
    (P("brick_width", "float", 1.0, "brick length along x (including one mortar line)",
       1e-6, 1e6, soft_max=4.0, unit="pattern units"),
     P("brick_height", "float", 0.5, "brick height along y (including one mortar line)",
       1e-6, 1e6, soft_max=4.0, unit="pattern units"),
     P("mortar_width", "float", 0.05, "mortar line width", 0.0, 1e6, soft_max=0.5,
       unit="pattern units"),
     P("row_shift", "float", 0.5, "shift of each row relative to the one below", -1e3, 1e3,
       soft_max=1.0, unit="brick widths"),
     *_transform(4.0), SEED, AA), _bricks))
