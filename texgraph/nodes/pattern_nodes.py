"""Pattern nodes: wood, marble, checker, gradient, bricks.

They follow the shared conventions of texgraph.nodes.noise_nodes (input ``p``, the
transform, ``speed``, ``seed``, ``antialias``). With ``antialias`` auto: checker and bricks
return the exact mean of the pattern over the footprint box (per-axis widths
max(|M dp/dx|, |M dp/dy|) from the context's uv differentials and tangents, M the
transform); gradient and wood box-filter their periodic profile (sawtooth, ring cosine) over
the footprint; marble's turbulence is band-limited by footprint taps (as the fractal nodes,
kept as 4 sums across the pixel) and each sum's vein sine is box-filtered over its part of
the pixel, plus a phase spread for what the taps leave out (kernels/pattern.py
``marble``). Wood's seed and speed carry no ``active_if``: they act through the distortion
fBm or the grain (an "or"). Wood and marble cost their octaves per sample.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from texgraph.core.spec import NodeSpec, OutputSpec, ParamSpec, register, when
from texgraph.kernels import gradient_noise as kn
from texgraph.kernels import pattern as kp
from texgraph.kernels import pointwise as kpw
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.kernels.parallel import run
from texgraph.nodes.noise_nodes import (
    F32,
    NO_FOOTPRINT,
    P_INPUT,
    Taps,
    affine,
    animated,
    footprint,
    fractal,
    points,
    tap_footprint,
    transform_params,
)
from texgraph.nodes.params import AA, GAIN, LACUNARITY, OCTAVES, SEED, SPEED, octave_cost
from texgraph.nodes.transform import transform_matrix


def _q(ctx, inputs, params) -> np.ndarray:
    """Pattern-space points (N, 3) float64, finite."""
    p = points(ctx, inputs)
    q = np.empty((p.shape[0], 3))
    run(kpw.pattern_points, p.shape[0], ro(p), ro(affine(params)), q)
    return q


def _box(ctx, params) -> np.ndarray:
    """Per-axis footprint box widths (N, 3) float64 in pattern space (zeros when off); a
    read-only broadcast of one row when that row stands for all (off, or a uniform
    footprint: a bake)."""
    if params["antialias"] == "off":
        return np.broadcast_to(np.zeros((1, 3)), (ctx.n, 3))
    rows = slice(0, 1) if ctx.footprint_uniform else slice(None)
    f = [ro(np.ascontiguousarray(a[rows], np.float32))
         for a in (ctx.duv_dx, ctx.duv_dy, ctx.dpdu, ctx.dpdv)]
    box = np.empty((f[0].shape[0], 3))
    run(kpw.footprint_box, box.shape[0], *f, ro(transform_matrix(params)), box)
    return np.broadcast_to(box, (ctx.n, 3)) if ctx.footprint_uniform else box


def _box_arg(box: np.ndarray) -> np.ndarray:
    """``_box`` as the pattern kernels take it: (N, 3), or one contiguous row (1, 3) for a
    broadcast (one specialisation per kernel, nothing expanded)."""
    return ro(np.ascontiguousarray(box[:1] if box.strides[0] == 0 else box))


# --- wood --------------------------------------------------------------------------------

def _wood(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    n = q.shape[0]
    fw = footprint(ctx, params)
    ns, gs = params["noise_scale"], params["grain_scale"]
    ident = np.hstack([np.eye(3), np.zeros((3, 1))])
    d = fractal(ctx, q, ident * ns, footprint(ctx, params, ns), params, kn.FBM,
                params["octaves"])
    grain = fractal(ctx, q, ident * np.array([[gs / 20.0], [gs], [gs]]),
                    footprint(ctx, params, gs), params, kn.FBM, 2.0)
    v = np.empty(n, F32)  # the ring cosine box-filtered over the footprint (a sinc)
    run(kpw.wood_rings, n, ro(q), ro(d), ro(grain), ro(fw), float(params["rings"]),
        float(params["distortion"]), float(params["grain"]), fw is not NO_FOOTPRINT, v)
    return {"value": v}


register(NodeSpec(
    type="wood",
    doc="Wood rings: r = distance from the pattern-space x axis, perturbed by fBm; value "
        "0.5 - 0.5 cos(2 pi rings r) plus fine grain streaks along the axis, in [0, 1].",
    category="pattern", inputs=P_INPUT,
    outputs=(OutputSpec(name="value", socket="float",
                        doc="ring pattern in [0, 1] (0 = early wood)"),),
    params=(
        ParamSpec(name="rings", kind="float", default=8.0, doc="rings per pattern unit of radius",
                  min=0.0, max=1e4, soft_max=40.0, unit="1/unit"),
        ParamSpec(name="distortion", kind="float", default=0.1,
                  doc="how far the fBm moves the rings", min=0.0, max=100.0, soft_max=1.0,
                  unit="pattern units", active_if=(("octaves", ">", 0.0),)),
        ParamSpec(name="noise_scale", kind="float", default=2.0,
                  doc="frequency of the distortion fBm", min=0.0, max=1e4, soft_max=20.0,
                  unit="1/unit", active_if=(("distortion", "!=", 0.0), ("octaves", ">", 0.0))),
        dataclasses.replace(OCTAVES, default=3.0, active_if=(("distortion", "!=", 0.0),)),
        ParamSpec(name="grain", kind="float", default=0.1, doc="strength of the grain streaks",
                  min=0.0, max=1.0),
        ParamSpec(name="grain_scale", kind="float", default=40.0,
                  doc="frequency of the grain across the axis (20x lower along it)",
                  min=0.0, max=1e5, soft_max=200.0, unit="1/unit",
                  active_if=(("grain", "!=", 0.0),)),
        *transform_params(1.0), SPEED, SEED, AA),
    fn=_wood, cost=octave_cost))


# --- marble ------------------------------------------------------------------------------

def _marble(ctx, inputs, params):
    p = points(ctx, inputs)
    n = p.shape[0]
    d = np.asarray(params["direction"], np.float64)
    norm = np.linalg.norm(d)
    d = d / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
    xf = affine(params)
    lin = np.append(d @ xf[:, :3], d @ xf[:, 3])
    fw = tap_footprint(ctx, params)
    filt = fw is not NO_FOOTPRINT
    slots = (np.empty(4 * n if filt else 0, F32), np.empty(n if filt else 0, F32),
             np.empty(n if filt else 0, np.uint8))
    turb = fractal(ctx, p, xf, fw, params, kn.TURBULENCE, params["octaves"],
                   params["lacunarity"], params["gain"], slots=slots if filt else None)
    moving = animated(params)
    var_abs = (kn.SQ_MEAN4 - kn.ABS_MEAN4 ** 2) if moving else (kn.SQ_MEAN3 - kn.ABS_MEAN3 ** 2)
    taps = fw if filt else _NO_TAPS  # point sampling reads none of it
    out = np.empty(n, F32)
    run(kp.marble, n, ro(p), ro(lin), ro(turb), float(params["frequency"]),
        float(params["amplitude"]), filt, taps.geo, taps.uniform,
        ro(np.ascontiguousarray(xf[:, :3], F32).reshape(-1)), ro(d), float(var_abs),
        *(ro(a) for a in slots),
        out)
    return {"value": out}


_NO_TAPS = Taps((*(ro(np.zeros(k, F32)) for k in (1, 2, 2, 3, 3)), 0.0), True)
# Band-limited marble (kernels/pattern.py ``marble``): its turbulence is summed per cell of the
# footprint split fractal_taps evaluates it on (4 slots), and the vein sine is box-filtered
# over each cell with the phase taken as linear across it, plus a Gaussian spread for the
# share of the turbulence the taps leave out.


register(NodeSpec(
    type="marble",
    doc="Marble veins: 0.5 + 0.5 sin(frequency (q . direction) + amplitude turbulence(q)), "
        "in [0, 1].",
    category="pattern", inputs=P_INPUT,
    outputs=(OutputSpec(name="value", socket="float", doc="vein pattern in [0, 1]"),),
    params=(
        ParamSpec(name="frequency", kind="float", default=5.0,
                  doc="vein frequency along the direction", min=0.0, max=1e4, soft_max=50.0,
                  unit="radians/unit"),
        ParamSpec(name="direction", kind="vector", default=(1.0, 0.0, 0.0),
                  doc="direction across the veins (normalised; zero means x)", min=-1e6,
                  max=1e6, active_if=(("frequency", "!=", 0.0),), advanced=True),
        ParamSpec(name="amplitude", kind="float", default=4.0,
                  doc="how strongly turbulence bends the veins", min=0.0, max=1e4,
                  soft_max=20.0, unit="radians", active_if=(("octaves", ">", 0.0),)),
        *when((OCTAVES,), ("amplitude", "!=", 0.0)),
        *when((LACUNARITY, GAIN), ("amplitude", "!=", 0.0), ("octaves", ">", 0.0)),
        *transform_params(3.0),
        *when((SPEED, SEED), ("amplitude", "!=", 0.0), ("octaves", ">", 0.0)), AA),
    fn=_marble, cost=octave_cost))


# --- checker, gradient, bricks -----------------------------------------------------------

def _checker(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    out = np.empty(q.shape[0], F32)
    run(kp.checker3, q.shape[0], ro(q), _box_arg(_box(ctx, params)), out)
    return {"value": out}


register(NodeSpec(
    type="checker",
    doc="3-D checkerboard of unit cells in pattern space: 1 where floor(x) + floor(y) + "
        "floor(z) is even, else 0 (a bake sees the z = 0 plane: a 2-D checker). antialias "
        "auto returns the exact box-filtered coverage.",
    category="pattern", inputs=P_INPUT,
    outputs=(OutputSpec(name="value", socket="float",
                        doc="1 on even cells, 0 on odd ones (fractional when filtered)"),),
    params=(*transform_params(8.0), AA), fn=_checker))


_KINDS = ("linear", "radial", "spherical", "angular")
_REPEATS = ("clamp", "repeat", "mirror")


def _gradient(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    fw = footprint(ctx, params)
    w = np.zeros(q.shape[0]) if fw is NO_FOOTPRINT else np.broadcast_to(fw.astype(np.float64),
                                                                        (q.shape[0],))
    out = np.empty(q.shape[0], F32)
    run(kp.gradient, q.shape[0], ro(q), ro(np.ascontiguousarray(w)), _KINDS.index(params["kind"]),
        _REPEATS.index(params["repeat"]), out)
    return {"value": out}


register(NodeSpec(
    type="gradient",
    doc="A ramp t in pattern space: linear t = q.x, radial t = |q.xy|, spherical t = |q|, "
        "angular t = atan2(q.y, q.x) / 2 pi + 0.5; then clamped, repeated (sawtooth) or "
        "mirrored (triangle) into [0, 1].",
    category="pattern", inputs=P_INPUT,
    outputs=(OutputSpec(name="value", socket="float", doc="ramp value in [0, 1]"),),
    params=(ParamSpec(name="kind", kind="enum", default="linear", doc="ramp shape",
                      choices=_KINDS),
            ParamSpec(name="repeat", kind="enum", default="clamp",
                      doc="what happens outside [0, 1] (angular always wraps)",
                      choices=_REPEATS, active_if=(("kind", "!=", "angular"),)),
            *transform_params(1.0), AA),
    fn=_gradient))


def _bricks(ctx, inputs, params):
    q = _q(ctx, inputs, params)
    n = q.shape[0]
    mask, bid = np.empty(n, F32), np.empty(n, F32)
    run(kp.bricks, n, ro(q), _box_arg(_box(ctx, params)), float(params["brick_width"]),
        float(params["brick_height"]), float(params["mortar_width"]), float(params["row_shift"]),
        int(params["seed"]), mask, bid)
    return {"mask": mask, "mortar": (1.0 - mask).astype(F32), "id": bid}


register(NodeSpec(
    type="bricks",
    doc="Running-bond bricks in the pattern-space xy plane; row k is shifted by "
        "k * row_shift brick widths. antialias auto returns the exact box-filtered coverage.",
    category="pattern", inputs=P_INPUT,
    outputs=(OutputSpec(name="mask", socket="float",
                        doc="1 on bricks, 0 on mortar (fractional when filtered)"),
             OutputSpec(name="mortar", socket="float", doc="1 - mask"),
             OutputSpec(name="id", socket="float",
                        doc="id of the brick under the sample centre, uniform in [0, 1)")),
    params=(
        ParamSpec(name="brick_width", kind="float", default=1.0,
                  doc="brick length along x (including one mortar line)", min=1e-6, max=1e6,
                  soft_max=4.0, unit="pattern units"),
        ParamSpec(name="brick_height", kind="float", default=0.5,
                  doc="brick height along y (including one mortar line)", min=1e-6, max=1e6,
                  soft_max=4.0, unit="pattern units"),
        ParamSpec(name="mortar_width", kind="float", default=0.05, doc="mortar line width",
                  min=0.0, max=1e6, soft_max=0.5, unit="pattern units"),
        ParamSpec(name="row_shift", kind="float", default=0.5,
                  doc="shift of each row relative to the one below", min=-1e3, max=1e3,
                  soft_max=1.0, unit="brick widths"),
        *transform_params(4.0), SEED, AA),
    fn=_bricks))
