"""Band-limited fractal noise against point sampling (issue 17 section 4): fbm, turbulence,
ridged and marble on the receding plane and the small distant sphere, antialias auto / off,
against two supersampled references:

* ``jit16``: bench/accuracy.py's float64 ray caster, 16 x 16 stratified-jittered rays per
  pixel, material in float64 (``texgraph.noise`` precision="double");
* ``box8``: the issue's reference, the engine's own render at 8x the resolution with
  antialias off (float32 kernels), box-averaged over 8 x 8 blocks.

RMSE over the pixels both images cover fully, linear emission. Times: evaluate stage,
median of ``--runs`` interleaved auto / off renders (fresh engine each).

``--alternatives`` also scores octave-fade rules emulated in NumPy (per-octave noise from
``texgraph.noise.perlin3`` on the same points, the rule's weights applied here), so rules
can be compared without recompiling the kernels; the engine rows are the shipped rule.

    python bench/filtering.py [--size 256] [--octaves 10] [--runs 7] [--alternatives]
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

import accuracy as acc  # noqa: E402

from texgraph import noise  # noqa: E402
from texgraph.kernels import gradient_noise as kn  # noqa: E402
from texgraph.kernels import octave_fade as of  # noqa: E402
from texgraph.renderer import load_scene, render_scene  # noqa: E402

NODES = ("fbm", "turbulence", "ridged", "marble")
STEP = np.array(kn.OCTAVE_SHIFT)
VAR_ABS = kn.SQ_MEAN3 - kn.ABS_MEAN3 ** 2


# --- the references ------------------------------------------------------------------------

def box_reference(t, params, scene, w, h, k=8):
    """The engine's antialias-off render at k x the size, averaged over k x k blocks."""
    fine = acc.render(acc.node_graph(t, "off", params), dict(scene, **acc.UNLIT), k * w, k * h)
    return fine.astype(np.float64).reshape(h, k, w, k, 4).mean(axis=(1, 3))


# --- octave-fade rules emulated in NumPy ---------------------------------------------------
# A rule maps x = log2(f d) (f = lacunarity**o the octave's lattice frequency, d the footprint
# in noise units) to the octave's weight; a faded octave's remainder goes to its mean.

def _smooth(x, x0, x1):
    t = np.clip((x1 - x) / (x1 - x0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


RULES = {
    "a: smoothstep x 1..0 (shipped before)": functools.partial(_smooth, x0=0.0, x1=1.0),
    "b: smoothstep x 1.75..-1.75": functools.partial(_smooth, x0=-1.75, x1=1.75),
    "c: measured regression curve": None,  # filled from the measured curve below
    "c': measured RMS ratio": None,
    "shipped (octave_fade.fade_of)": lambda x: of.fade_of(np.asarray(x, np.float64)),
    "off": lambda x: np.ones_like(x),
}


def measure_curve(n=3000, k=24, xs=None, seed=0):
    """Per x: (regression coefficient, RMS ratio) of the box-filtered octave against the
    point sample at the box centre, for fbm (n), turbulence (|n| - E|n|) and ridged
    ((1 - |n|)^2 - mean); square boxes of side 2**x on randomly oriented planes, k x k
    sub-samples. Regression = E[F g . g] / E[g^2] (the weight that minimises the squared
    error of w g(centre) against the box mean F g); RMS = sqrt(E[(F g)^2] / E[g^2])."""
    xs = np.arange(-4.0, 3.01, 0.25) if xs is None else xs
    rng = np.random.default_rng(seed)
    c = rng.uniform(0, 256, (n, 3))
    a = (np.arange(k) + 0.5) / k - 0.5
    gx, gy = np.meshgrid(a, a)
    sub = np.stack([gx.ravel(), gy.ravel(), np.zeros(k * k)], 1)
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    subr = np.einsum("nij,kj->nki", q, sub)
    mr = 1.0 - 2.0 * kn.ABS_MEAN3 + kn.SQ_MEAN3
    funcs = {"fbm": lambda v: v, "turbulence": lambda v: np.abs(v) - kn.ABS_MEAN3,
             "ridged": lambda v: (1.0 - np.abs(v)) ** 2 - mr}
    ctr = noise.perlin3(c, precision="double")
    out = {m: np.zeros((len(xs), 2)) for m in funcs}
    for i, x in enumerate(xs):
        pts = (c[:, None, :] + 2.0 ** x * subr).reshape(-1, 3)
        v = noise.perlin3(pts, precision="single").astype(np.float64).reshape(n, -1)
        for m, g in funcs.items():
            fv, cv = g(v).mean(1), g(ctr)
            var = np.mean(cv * cv)
            out[m][i] = np.mean(cv * fv) / var, np.sqrt(np.mean(fv * fv) / var)
    return xs, out


def measure_taps(xs=None, **kw):
    """The constants of the tap rule (kernels/octave_fade.py, section Taps), fit per mode to
    ``measure_curve``'s square boxes of side s = 2**x lattice cells: W_C from the regression
    beta(s) = H(s)**2 = (1 + W_C s**2)**-2 (H per axis; least squares on
    beta**-0.5 - 1 = W_C s**2), and (p, s0, q) of E(s) = s**p / (1 + (s / s0)**(p + q)), the
    squared error of the best-weighted centre tap in units of the octave's variance,
    E = rms**2 - beta**2 (grid search minimising the mean squared log2 error over the points
    with E > 1e-4). Returns {mode: (W_C, (p, s0, q), worst |log2 E_model / E| there)}."""
    xs = np.arange(-4.0, 3.01, 0.25) if xs is None else xs
    xs, curves = measure_curve(xs=xs, **kw)
    s = 2.0 ** xs
    out = {}
    for m, c in curves.items():
        beta, rms = c[:, 0], c[:, 1]
        fit = (beta > 0.05) & (beta < 0.98)
        y = np.clip(beta[fit], 1e-6, None) ** -0.5 - 1.0
        wc = float(np.sum(s[fit] ** 2 * y) / np.sum(s[fit] ** 4))
        err = rms ** 2 - beta ** 2
        ok = err > 1e-4
        best = (np.inf, None)
        for pp in np.arange(1.0, 8.01, 0.05):
            for s0 in 2.0 ** np.arange(-2.0, 2.01, 0.05):
                for q in np.arange(0.0, 3.01, 0.1):
                    mod = s[ok] ** pp / (1.0 + (s[ok] / s0) ** (pp + q))
                    e = np.mean(np.log2(mod / err[ok]) ** 2)
                    if e < best[0]:
                        best = (e, (float(pp), float(s0), float(q)))
        pp, s0, q = best[1]
        worst = np.abs(np.log2(s[ok] ** pp / (1.0 + (s[ok] / s0) ** (pp + q)) / err[ok])).max()
        out[m] = (wc, best[1], float(worst))
    return out


def emulate(t, q, d, params, rule, cut=1.0):
    """Node t's value at pattern points q (N, 3) with footprint d (N,) under ``rule``."""
    octaves, lac, gain = params["octaves"], 2.0, 0.5
    mode = "turbulence" if t == "marble" else t
    acc_, prev = np.zeros(len(q)), np.ones(len(q))
    mr = 1.0 - 2.0 * kn.ABS_MEAN3 + kn.SQ_MEAN3
    for o in range(int(np.ceil(octaves))):
        f, amp = lac ** o, gain ** o * min(1.0, octaves - o)
        wgt = rule(np.log2(np.maximum(d * cut, 1e-30) * f)) if d is not None else 1.0
        n = noise.perlin3(q * f + o * STEP, precision="single").astype(np.float64)
        if mode == "fbm":
            acc_ += amp * wgt * n
        elif mode == "turbulence":
            acc_ += amp * (wgt * np.abs(n) + (1 - wgt) * kn.ABS_MEAN3)
        else:
            fb = 1.0 if o == 0 else np.clip(prev * 2.0, 0.0, 1.0)
            s = fb * (wgt * (1.0 - np.abs(n)) ** 2 + (1 - wgt) * mr)
            acc_ += amp * s
            prev = s
    if t == "fbm":
        return (acc_ + 2.0) / 4.0
    if t != "marble":
        return acc_
    return 0.5 + 0.5 * np.sin(5.0 * q[:, 0] + 4.0 * acc_)


def marble_k(ctx, s, params, wrule, rrule, cut):
    """Marble's filter factor with per-octave weights: the base sinc over the pixel axes
    times exp(-s2 / 2), s2 = amp^2 Var|n| sum_o gain^2o (1 - 2 w_o R_o + w_o^2) (the mean
    squared difference between the turbulence inside the pixel and its weighted centre
    sample, R_o the regression coefficient of octave o at the pixel's footprint)."""
    dx, dy = ctx.duv_dx.astype(np.float64), ctx.duv_dy.astype(np.float64)
    du, dv = ctx.dpdu.astype(np.float64), ctx.dpdv.astype(np.float64)
    qx = (du * dx[:, :1] + dv * dx[:, 1:]) * s
    qy = (du * dy[:, :1] + dv * dy[:, 1:]) * s
    kb = np.sinc(5.0 * qx[:, 0] / 2 / np.pi) * np.sinc(5.0 * qy[:, 0] / 2 / np.pi)
    d = ctx.dp_width.astype(np.float64) * s
    deff = np.sqrt(((qx ** 2).sum(1) + (qy ** 2).sum(1)) / 2.0)
    s2 = 0.0
    for o in range(int(np.ceil(params["octaves"]))):
        f, a2 = 2.0 ** o, 0.25 ** o
        w = wrule(np.log2(np.maximum(d * cut, 1e-30) * f))
        r = rrule(np.log2(np.maximum(deff, 1e-30) * f))
        s2 = s2 + a2 * (1.0 - 2.0 * w * r + w * w)
    return kb * np.exp(-0.5 * 16.0 * VAR_ABS * s2)


def emulated_image(t, params, scene, w, h, rule, cut=1.0, marble_filter=None):
    sc = load_scene(dict(scene, **acc.UNLIT))
    s = params["scale"]

    def ev(ctx, chans):
        q = ctx.p.astype(np.float64) * s
        d = None if rule is None else ctx.dp_width.astype(np.float64) * s
        v = emulate(t, q, d, params, rule or RULES["off"], cut)
        if t == "marble" and marble_filter is not None:
            v = 0.5 + (v - 0.5) * marble_filter(ctx, s)
        e = np.repeat(v[:, None], 3, 1).astype(np.float32)
        return {"emission": e, "opacity": np.ones(ctx.n, np.float32)}, {}

    return render_scene(sc, w, h, ev)[0]


def rmse(img, ref):
    return acc.errors(img, ref)[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--octaves", type=float, default=10.0)
    ap.add_argument("--ref-ss", type=int, default=16)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--no-box", action="store_true", help="skip the 8x box reference")
    ap.add_argument("--alternatives", action="store_true")
    ap.add_argument("--taps", action="store_true",
                    help="measure the tap rule's constants (W_C, E_MODEL) and exit")
    ap.add_argument("--nodes", default=",".join(NODES))
    a = ap.parse_args()
    if a.taps:
        shipped = dict(zip(("fbm", "turbulence", "ridged"), zip(of.W_C, of.E_MODEL, strict=True),
                           strict=True))
        print(f"{'mode':11s} {'W_C':>6s} {'shipped':>7s}  {'(p, s0, q)':22s} {'shipped':22s}"
              " worst log2 error of E")
        for m, (wc, e, worst) in measure_taps().items():
            sw, se = shipped[m]
            print(f"{m:11s} {wc:6.3f} {sw:7.3f}  ({e[0]:.2f}, {e[1]:.3f}, {e[2]:.2f})"
                  f"{'':6s} {str(se):22s} {worst:.2f}")
        return
    cases = (("plane", acc.PLANE, (a.size, a.size * 3 // 4)),
             ("sphere", acc.FAR, (a.size, a.size)))
    nodes = a.nodes.split(",")
    if a.alternatives:
        xs, curves = measure_curve()
        print("measured attenuation (x = log2(f d): regression, RMS ratio)")
        for i, x in enumerate(xs):
            print(f"  {x:5.2f}  " + "  ".join(f"{m[:5]} {curves[m][i, 0]:.3f} "
                                             f"{curves[m][i, 1]:.3f}" for m in curves))
        reg = {m: functools.partial(np.interp, xp=xs, fp=np.r_[c[:-1, 0], 0.0])
               for m, c in curves.items()}
        rms = {m: functools.partial(np.interp, xp=xs, fp=np.r_[c[:-1, 1], 0.0])
               for m, c in curves.items()}
        RULES["c: measured regression curve"] = reg["fbm"]
        RULES["c': measured RMS ratio"] = rms["fbm"]
        RULES["e: regression curve per mode"] = "per-mode"
    print(f"\n{'node, scene':18s} {'ref':6s} {'auto':>8s} {'off':>8s} {'off/auto':>8s}"
          f" {'auto ms':>8s} {'off ms':>8s}")
    for name, scene, (w, h) in cases:
        for t in nodes:
            params = {"scale": 8.0, "octaves": a.octaves}
            fns = {aa: functools.partial(acc.render, acc.node_graph(t, aa, params),
                                         dict(scene, **acc.UNLIT), w, h, stats=True)
                   for aa in ("auto", "off")}
            res = acc.timed(fns, a.runs)
            refs = {"jit16": acc.reference(scene, w, h, a.ref_ss, acc.emission64(t, params))}
            if not a.no_box:
                refs["box8"] = box_reference(t, params, scene, w, h)
            for rn, ref in refs.items():
                ea, eo = rmse(res["auto"][2], ref), rmse(res["off"][2], ref)
                print(f"{t + ', ' + name:18s} {rn:6s} {ea:8.5f} {eo:8.5f} {eo / ea:8.2f}"
                      f" {res['auto'][1]:8.2f} {res['off'][1]:8.2f}", flush=True)
            if not a.alternatives:
                continue
            ref = refs["jit16"]
            for label, rule in RULES.items():
                if rule == "per-mode":
                    rule = reg["turbulence" if t == "marble" else t]
                try:
                    img = emulated_image(t, params, scene, w, h, rule)
                except AttributeError:  # no shipped fade_of yet
                    continue
                print(f"    {label:40s} RMSE {rmse(img, ref):.5f}", flush=True)
            if t == "marble":
                for label, wr, cut in (("marble: reg-turb weights, reg filter", reg["turbulence"],
                                        1.0),
                                       ("marble: fbm-reg weights, reg filter", reg["fbm"], 1.0),
                                       ("marble: shipped weights x2 cut, reg filter",
                                        RULES["shipped (octave_fade.fade_of)"], 2.0)):
                    filt = functools.partial(marble_k, params=params, wrule=wr,
                                             rrule=reg["turbulence"], cut=cut)
                    img = emulated_image(t, params, scene, w, h, wr, cut, filt)
                    print(f"    {label:40s} RMSE {rmse(img, ref):.5f}", flush=True)


if __name__ == "__main__":
    main()
