"""Speed against error: one table per knob, each against a float64 supersampled reference.

Every reference is computed here, independently of the renderer: a float64 ray caster (the
camera formulas of docs/scene.md, exact plane / sphere hits) shoots ``--ref-ss`` x ``--ref-ss``
stratified-jittered rays per pixel, evaluates the material in float64 (texgraph.noise with
precision="double", which reproduces Ken Perlin's reference to ~1e-15, plus NumPy
transcriptions of the node formulas and of Blinn-Phong) and averages them: a box-filtered,
point-sampled truth. Background black. Errors are on linear RGB: RMSE, max |error| and PSNR
(peak 1) over the pixels both images cover fully ("interior", texture knobs) or over all
pixels (supersampling and resolution, where edges count). Times: median of ``--runs`` (>= 5)
calls after a warm-up, each with a fresh Engine (nothing cached but the geometry pass), ms.

Knobs: octave limiting (auto vs fixed octave counts), the
band-limiting proof per node, kernel precision, texture filter (bench/sampling.py's scene),
bump differential step, supersample count, preview resolution; then the peers: examples/
marble.json in pure NumPy vs the JIT, bench/noise.py and bench/sampling.py as they print, and
bench/startup.py. Writes docs/accuracy.md and docs/accuracy.png.

    python bench/accuracy.py [--size 256] [--ref-ss 16] [--runs 5] [--quick]
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]

from _bench import threads  # noqa: E402
from noise import np_fractal3  # noqa: E402  (bench/noise.py, not texgraph.noise)

import texgraph  # noqa: E402
from texgraph import noise  # noqa: E402
from texgraph.core.context import EvalContext  # noqa: E402
from texgraph.core.engine import Engine  # noqa: E402
from texgraph.kernels.parallel import threads as n_threads  # noqa: E402
from texgraph.renderer import load_scene, render_scene  # noqa: E402

PLANE = {"geometry": "plane", "camera": {"position": [0.0, -1.7, 0.5],
                                         "target": [0.0, 0.6, 0.0], "fov": 40.0}}
FAR = {"geometry": "sphere", "camera": {"position": [0.0, 0.0, 20.0], "fov": 30.0}}
NEAR = {"geometry": "sphere", "camera": {"position": [0.0, 0.0, 4.9186], "fov": 30.0}}
ORTHO = {"geometry": "plane", "camera": {"projection": "orthographic",
                                         "position": [0.0, 0.0, 3.0]}}
UNLIT = {"lights": [], "background": 0.0}
SUN = (1.0, -1.0, -1.0)
LIT = {"lights": [{"type": "ambient", "intensity": 0.05},
                  {"type": "directional", "direction": list(SUN)}], "background": 0.0}
MARBLE = ROOT / "examples" / "marble.json"
MARBLE_GRAPH = json.loads(MARBLE.read_text())


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --- the float64 reference renderer ------------------------------------------------------

def _rays(scene, w, h, r0, r1, n, rng):
    cam = scene["camera"]
    pos, tgt = np.array(cam["position"], float), np.array(cam.get("target", (0, 0, 0)), float)
    fwd = unit(tgt - pos)
    right = unit(np.cross(fwd, [0.0, 1.0, 0.0]))
    up = np.cross(right, fwd)
    rows = r1 - r0
    a = (np.arange(n)[:, None] + rng.random((rows, w, n, n))) / n  # sub-row offsets
    b = (np.arange(n)[None, :] + rng.random((rows, w, n, n))) / n
    sx = 2.0 * (np.arange(w)[None, :, None, None] + b) / w - 1.0
    sy = 1.0 - 2.0 * (np.arange(r0, r1)[:, None, None, None] + a) / h
    sx, sy = sx.reshape(-1, 1), sy.reshape(-1, 1)
    if cam.get("projection") == "orthographic":
        return pos + sx * right + sy * up, np.broadcast_to(fwd, (sx.size, 3))
    ty = np.tan(np.radians(cam["fov"]) / 2.0)
    return np.broadcast_to(pos, (sx.size, 3)), unit(fwd + sx * (ty * w / h) * right
                                                    + sy * ty * up)


def _hit(kind, o, d):
    """(mask, p, uv, N) of the first hits, object space = world space here."""
    if kind == "plane":
        t = -o[:, 2] / d[:, 2]
        p = o + t[:, None] * d
        ok = (t > 0) & (np.abs(p[:, 0]) <= 1) & (np.abs(p[:, 1]) <= 1)
        p = p[ok]
        return ok, p, (p[:, :2] + 1.0) / 2.0, np.tile([0.0, 0.0, 1.0], (len(p), 1))
    b = np.einsum("ij,ij->i", o, d)
    disc = b * b - (np.einsum("ij,ij->i", o, o) - 1.0)
    ok = disc >= 0
    t = -b[ok] - np.sqrt(disc[ok])
    p = unit(o[ok] + t[:, None] * d[ok])
    uv = np.stack([0.5 + np.arctan2(p[:, 0], p[:, 2]) / (2 * np.pi),
                   1.0 - np.arccos(np.clip(p[:, 1], -1, 1)) / np.pi], 1)
    return ok, p, uv, p


_HITS: dict = {}


def _chunks(scene, w, h, n, seed):
    """Row chunks of hits (r0, r1, ok, p, uv, N, V), memoised when small (distant sphere)."""
    key = json.dumps([scene, w, h, n, seed], sort_keys=True)
    if key in _HITS:
        yield from _HITS[key]
        return
    rng = np.random.default_rng(seed)
    step = max(1, (1 << 21) // (w * n * n))
    keep, total = [], 0
    for r0 in range(0, h, step):
        r1 = min(h, r0 + step)
        o, d = _rays(scene, w, h, r0, r1, n, rng)
        ok, p, uv, nrm = _hit(scene["geometry"], o, d)
        chunk = (r0, r1, ok, p, uv, nrm, -d[ok])
        total += len(p)
        keep = keep if keep is not None and total <= 1 << 21 else None
        if keep is not None:
            keep.append(chunk)
        yield chunk
    if keep is not None:
        _HITS[key] = keep


def reference(scene, w, h, n, material, seed=1):
    """(H, W, 4) float64: per pixel the mean over n x n rays of material(p, uv, N, V) (RGB,
    black where a ray misses) and the covered fraction."""
    out = np.zeros((h, w, 4))
    for r0, r1, ok, p, uv, nrm, v in _chunks(scene, w, h, n, seed):
        rgb = np.zeros((len(ok), 4))
        rgb[ok, :3] = material(p, uv, nrm, v)
        rgb[ok, 3] = 1.0
        out[r0:r1] = rgb.reshape(r1 - r0, w, n * n, 4).mean(axis=2)
    return out


# --- float64 materials -------------------------------------------------------------------

def fractal64(q, mode="fbm", octaves=5.0):
    fn = {"fbm": noise.fbm3, "turbulence": noise.turbulence3, "ridged": noise.ridged3}[mode]
    return fn(q, octaves=octaves, precision="double")


def node64(t, q, params):
    """float64 value of the benchmark nodes (emission) at pattern-space points q."""
    if t in ("fbm", "turbulence", "ridged"):
        v = fractal64(q, t, params.get("octaves", 5.0))
        return (v + 2.0) / 4.0 if t == "fbm" else v
    if t == "marble":  # direction x, frequency 5, amplitude 4
        return 0.5 + 0.5 * np.sin(5.0 * q[:, 0] + 4.0 * fractal64(q, "turbulence",
                                                                  params["octaves"]))
    if t == "wood":  # distortion 0.1, noise_scale 2, 3 octaves, grain 0.1 at 40
        r = np.hypot(q[:, 1], q[:, 2]) + 0.1 * fractal64(q * 2.0, octaves=3.0)
        grain = fractal64(q * np.array([2.0, 40.0, 40.0]), octaves=2.0)
        return np.clip(0.5 - 0.5 * np.cos(2 * np.pi * params["rings"] * r) + 0.1 * grain, 0, 1)
    if t == "checker":
        return (np.floor(q).sum(axis=1) % 2 == 0).astype(float)
    u, v = q[:, 0], q[:, 1] / 0.5  # bricks 1 x 0.5, mortar 0.05, half-brick shift
    r = np.floor(v)
    fu, fv = (u + 0.5 * r) % 1.0, v - r
    return ((fu >= 0.025) & (fu <= 0.975) & (fv >= 0.05) & (fv <= 0.95)).astype(float)


def emission64(t, params):
    s = params["scale"]
    return lambda p, uv, nrm, v: np.repeat(node64(t, p * s, params)[:, None], 3, axis=1)


def blinn64(nrm, v, kd, ks, shin, light=SUN, ambient=0.05):
    """Ambient + one directional light, Blinn-Phong (docs/scene.md), ka = kd."""
    ndv = np.einsum("ij,ij->i", nrm, v)
    nrm = np.where((ndv < 1e-3)[:, None], unit(nrm + (1e-3 - ndv)[:, None] * v), nrm)
    lv = unit(-np.asarray(light, float))
    ndl = nrm @ lv
    ndh = np.maximum(np.einsum("ij,ij->i", nrm, unit(lv + v)), 0.0)
    s = np.where(ndl > 0, ndh ** shin, 0.0)
    return ambient * kd + np.maximum(ndl, 0.0)[:, None] * kd + s[:, None] * ks


def marble_diffuse(p, turb=None):
    """examples/marble.json in float64: marble -> remap (gamma 3) -> smooth colour ramp."""
    mp, rp, cp = (MARBLE_GRAPH["nodes"][k]["params"] for k in ("veins", "sharp", "tint"))
    q = p * mp["scale"]
    if turb is None:
        turb = fractal64(q, "turbulence", mp["octaves"])
    v = 0.5 + 0.5 * np.sin(mp["frequency"] * (q @ unit(mp["direction"]))
                           + mp["amplitude"] * turb)
    t = np.clip((v - rp["in_min"]) / (rp["in_max"] - rp["in_min"]), 0, 1) ** (1 / rp["gamma"])
    pos = np.array([s[0] for s in cp["stops"]])
    col = np.array([s[1] for s in cp["stops"]], float)
    k = np.clip(np.searchsorted(pos, t, side="right"), 1, len(pos) - 1)
    f = np.clip((t - pos[k - 1]) / (pos[k] - pos[k - 1]), 0, 1)
    f = f * f * (3 - 2 * f)
    return col[k - 1] + f[:, None] * (col[k] - col[k - 1])


def marble64(p, uv, nrm, v):
    return blinn64(nrm, v, marble_diffuse(p), 0.35, 60.0)


# --- measuring ---------------------------------------------------------------------------

def timed(fns, runs):
    """Median ms over ``runs`` calls of each function after one warm-up call each, the
    variants of a dict {name: fn} run alternately so that a slow spell of the shared machine
    hits all of them alike. Per function: (ms, last result), or (ms, eval ms, image) when it
    returns (image, render stats). A single function gives its own tuple, a dict a dict."""
    single = callable(fns)
    fns = {None: fns} if single else fns
    out = {k: fn() for k, fn in fns.items()}
    ts = {k: [] for k in fns}
    ev = {k: [] for k in fns}
    for _ in range(runs):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            out[k] = fn()
            ts[k].append(time.perf_counter() - t0)
            if isinstance(out[k], tuple):
                ev[k].append(out[k][1]["times"]["evaluate"])
    res = {k: (1e3 * float(np.median(ts[k])), 1e3 * float(np.median(ev[k])), out[k][0])
           if ev[k] else (1e3 * float(np.median(ts[k])), out[k]) for k in fns}
    return res[None] if single else res


def errors(img, ref, interior=True):
    img = np.asarray(img, np.float64)
    if interior:
        m = (img[..., 3] >= 1.0) & (ref[..., 3] >= 1.0)
        d = (img[..., :3] - ref[..., :3])[m]
    else:
        d = img[..., :3] - ref[..., :3]
    rmse = float(np.sqrt(np.mean(d ** 2)))
    return rmse, float(np.abs(d).max()), 20 * np.log10(1.0 / max(rmse, 1e-12))


def node_graph(t, aa, params):
    nodes = {"n": {"type": t, "params": dict(params, antialias=aa)}}
    out = "n.mask" if t == "bricks" else "n"
    if t == "fbm":
        nodes["r"] = {"type": "remap", "inputs": {"value": "n"},
                      "params": {"in_min": -2.0, "in_max": 2.0, "clamp": False}}
        out = "r"
    return texgraph.load({"texgraph": 1, "nodes": nodes, "outputs": {"emission": out}})


def render(g, scene, w, h, ss=1, k=None, stats=False, **over):
    """Linear render with a fresh engine; ``k`` scales the footprint the nodes see;
    ``stats``: return (image, render stats)."""
    eng = Engine()
    sc = load_scene(dict(scene, **over))
    if k is None:
        img, st = texgraph.render(g, sc, w, h, supersample=ss, engine=eng, return_stats=True)
        return (img, st.to_dict()) if stats else img

    def ev(ctx, chans):
        c = EvalContext(ctx.uv, ctx.p, ctx.duv_dx, ctx.duv_dy,
                        (ctx.dp_width * k).astype(np.float32), ctx.dpdu, ctx.dpdv, ctx.time,
                        None, f"{ctx.key}|fw*{k}")
        out, st = eng.evaluate(g, c, chans)
        return out, st.to_dict()

    out = render_scene(sc, w, h, ev, graph_channels=frozenset(g.outputs), supersample=ss)
    return out if stats else out[0]


class Table:
    """One knob's rows (label, *values, plot). ``fmts``: a format string per column (columns
    past them: "{}"); cells of column ``bold`` below 1 are bold (auto beats off); ``plot``:
    whether the table is a panel of accuracy.png (each row's own flag aside)."""

    def __init__(self, key, title, cols=("time ms", "RMSE", "max abs", "PSNR dB"),
                 fmts=("{:.2f}", "{:.5f}", "{:.5f}", "{:.1f}"), label="setting", bold=None,
                 plot=True):
        self.key, self.title, self.cols, self.fmts = key, title, cols, fmts
        self.label, self.bold, self.plot = label, bold, plot
        self.rows, self.notes = [], []

    def row(self, label, *vals, plot=True):
        self.rows.append((label, *vals, plot))

    def add(self, label, ms, err, *extra, plot=True):
        self.row(label, ms, *err, *extra, plot=plot)
        print(f"  {label:44s} {ms:9.2f} ms  RMSE {err[0]:.5f}  max {err[1]:.4f}  "
              f"PSNR {err[2]:.1f}" + "".join(f"  {e}" for e in extra), flush=True)

    def _cell(self, i, v):
        cell = (self.fmts[i] if i < len(self.fmts) else "{}").format(v)
        return f"**{cell}**" if self.cols[i] == self.bold and v < 1 else cell

    def markdown(self):
        head = f"| {self.label} | {' | '.join(self.cols)} |"
        lines = [f"### {self.title}", "", head, "|---" * (len(self.cols) + 1) + "|"]
        for label, *vals, _ in self.rows:
            lines.append(f"| {label} | " + " | ".join(self._cell(i, v) for i, v in
                                                     enumerate(vals)) + " |")
        return "\n".join(lines + [""] + self.notes)


# --- the knobs ---------------------------------------------------------------------------

OCT_COLS = ("evaluate ms", "RMSE", "max abs", "PSNR dB", "render ms")


def knob_octaves(a):
    """fbm (scale 8, 10 octaves) as emission: band-limited vs fixed octave counts."""
    tabs = []
    for name, scene, (w, h) in (("receding plane", PLANE, a.plane), ("distant sphere", FAR,
                                                                       a.far)):
        tab = Table(f"octaves_{scene['geometry']}", f"Octave limiting: fbm on the {name} "
                    f"({w}x{h}, interior pixels)", OCT_COLS)
        params = {"scale": 8.0, "octaves": 10.0}
        ref = reference(scene, w, h, a.ref_ss, emission64("fbm", params))
        sc = dict(scene, **UNLIT)
        auto = node_graph("fbm", "auto", params)
        cases = [("auto (10 octaves, band-limited) [default]", auto, None)]
        cases += [(f"off, {o} octaves (point sampled)",
                   node_graph("fbm", "off", dict(params, octaves=float(o))), None)
                  for o in (10, 8, 6, 4, 3, 2)]
        for label, g, k in cases:
            ms, ev, img = timed(lambda g=g, k=k, sc=sc, w=w, h=h: render(
                g, sc, w, h, k=k, stats=True), a.runs)
            tab.add(label, ev, errors(img, ref), f"{ms:.2f}")
        tabs.append(tab)
    return tabs


PROOF = {"fbm": {"scale": 8.0, "octaves": 8.0}, "turbulence": {"scale": 8.0, "octaves": 8.0},
         "ridged": {"scale": 8.0, "octaves": 8.0}, "marble": {"scale": 8.0, "octaves": 8.0},
         "wood": {"scale": 3.0, "rings": 20.0}, "checker": {"scale": 30.0},
         "bricks": {"scale": 20.0}}


def auto_vs_off(cases, nodes, runs):
    """Each node type of ``nodes`` {type: params} rendered unlit with antialias auto and off
    on each (name, scene, (w, h)) of ``cases``, the two timed alternately: yields
    (type, params, name, scene, (w, h), {"auto" | "off": (ms, eval ms, image)})."""
    for name, scene, (w, h) in cases:
        sc = dict(scene, **UNLIT)
        for t, params in nodes.items():
            fns = {aa: functools.partial(render, node_graph(t, aa, params), sc, w, h,
                                         stats=True) for aa in ("auto", "off")}
            yield t, params, name, scene, (w, h), timed(fns, runs)


def knob_proof(a):
    tab = Table("proof", "Band-limited (auto) against point-sampled (off) evaluation, per node "
                f"(interior pixels; plane {a.plane[0]}x{a.plane[1]}, sphere {a.far[0]}x"
                f"{a.far[1]})", ("auto eval ms", "off eval ms", "auto RMSE", "off RMSE",
                                 "auto/off"),
                ("{:.2f}", "{:.2f}", "{:.5f}", "{:.5f}", "{:.2f}"), "node, scene",
                bold="auto/off", plot=False)
    cases = (("plane", PLANE, a.plane), ("sphere", FAR, a.far))
    for t, params, name, scene, (w, h), res in auto_vs_off(cases, PROOF, max(a.runs, 9)):
        ref = reference(scene, w, h, a.ref_ss, emission64(t, params))
        e_auto, e_off = (errors(res[k][2], ref)[0] for k in ("auto", "off"))
        tab.row(f"{t}, {name}", res["auto"][1], res["off"][1], e_auto, e_off,
                e_auto / e_off)
        print(f"  {t:10s} {name:6s} eval auto {res['auto'][1]:7.2f} ms off "
              f"{res['off'][1]:7.2f} ms  RMSE auto {e_auto:.5f} off {e_off:.5f} "
              f"({e_auto / e_off:.2f})", flush=True)
    return tab


SPEED = {"fbm": {"scale": 8.0, "octaves": 10.0}, "turbulence": {"scale": 8.0, "octaves": 10.0},
         "ridged": {"scale": 8.0, "octaves": 10.0}, "marble": {"scale": 8.0, "octaves": 10.0}}
FAR14 = {"geometry": "sphere", "camera": {"position": [0.0, 0.0, 14.0], "fov": 30.0}}


def knob_speed(a):
    """Where octave limiting pays: 512-wide previews, 10 octaves, evaluate stage only."""
    tab = Table("speed", "Band-limited (auto) against full-octave point sampling (off) at "
                "preview size: evaluate stage, 10 octaves, scale 8; receding plane 512x384, "
                "small distant sphere (camera at z = 14) 512x512",
                ("auto eval ms", "off eval ms", "auto/off", "visible points"),
                ("{:.2f}", "{:.2f}", "{:.2f}", "{}"), "node, scene", bold="auto/off",
                plot=False)
    cases = (("plane", PLANE, (512, 384)), ("sphere", FAR14, (512, 512)))
    for t, _, name, _, _, res in auto_vs_off(cases, SPEED, max(a.runs, 15)):
        pts = int((res["auto"][2][..., 3] > 0).sum())
        ta, to = res["auto"][1], res["off"][1]
        tab.row(f"{t}, {name}", ta, to, ta / to, pts)
        print(f"  {t:10s} {name:6s} eval auto {ta:7.2f} ms off {to:7.2f} ms "
              f"({ta / to:.2f}) {pts} points", flush=True)
    return tab


def knob_precision(a):
    w, h = a.plane
    tab = Table("precision", f"Kernel precision: fbm3 (8 octaves, scale 8, point sampled) on "
                f"the receding plane's {w}x{h} preview", ("evaluate ms", "RMSE", "max abs",
                                                           "PSNR dB", "max abs vs float64"))
    ref = reference(PLANE, w, h, a.ref_ss, emission64("fbm", {"scale": 8.0, "octaves": 8.0}))
    sc = load_scene(dict(PLANE, **UNLIT))
    pts = []
    for offset in (0.0, 1e5):
        for prec in ("single", "double"):
            def ev(ctx, chans, prec=prec, offset=offset):
                pts.append(ctx.p)
                v = noise.fbm3((ctx.p + offset) * 8.0, octaves=8.0, precision=prec)
                e = np.repeat(((v + 2.0) / 4.0)[:, None], 3, 1).astype(np.float32)
                return {"emission": e, "opacity": np.ones(ctx.n, np.float32)}, {}
            _, ms, img = timed(lambda ev=ev: render_scene(sc, w, h, ev), a.runs)
            q = (pts[-1] + offset) * 8.0
            dev = np.abs(noise.fbm3(q, octaves=8.0, precision=prec)
                         - noise.fbm3(q, octaves=8.0, precision="double")).max()
            err = errors(img, ref) if offset == 0 else (float("nan"),) * 3
            label = f"float{32 if prec == 'single' else 64}, p + {offset:g}"
            tab.add(label + (" [default]" if prec == "single" and offset == 0 else ""), ms,
                    err, f"{dev:.1e}", plot=offset == 0)
    tab.notes.append("At p + 1e5 the 256 spp reference is not recomputed: the last column "
                     "(against the float64 kernel on the same points) is the precision "
                     "error there.")
    return tab


def knob_filter(a):
    import sampling as sb

    tab = Table("filter", f"Texture filter: bench/sampling.py's receding checker plane "
                f"({sb.TEX}^2 texture; error {a.tex_screen[0]}x{a.tex_screen[1]}, speed on "
                f"{sb.SCREEN[0]}x{sb.SCREEN[1]} lookups)")
    img = sb.texture(sb.TEX)
    pyr = sb.build_pyramid(img)
    uv, dx, dy = sb.receding_plane(*sb.SCREEN)
    euv, edx, edy = sb.receding_plane(*a.tex_screen)
    n = a.ref_ss
    ref_uv = sb.receding_plane(*a.tex_screen, sub=n, seed=3)
    img64 = img.astype(np.float64)
    ref = np.concatenate([sb.numpy_bilinear(img64, ref_uv[i:i + (1 << 20)])[:, :3]
                          for i in range(0, len(ref_uv), 1 << 20)])
    ref = ref.reshape(-1, n * n, 3).mean(axis=1)
    ref4 = np.concatenate([ref, np.ones((len(ref), 1))], 1)
    for filt in ("nearest", "bilinear", "trilinear", "anisotropic"):
        ms, _ = timed(lambda f=filt: sb.sample(pyr, uv, dx, dy, f), a.runs)
        got = sb.sample(pyr, euv, edx, edy, filt)
        tab.add(filt + (" [image node default]" if filt == "trilinear" else ""), ms,
                errors(np.concatenate([got[:, :3], np.ones((len(got), 1))], 1), ref4, False))
    ms, _ = timed(lambda: sb.scipy_bilinear(img, uv), a.runs)
    tab.add("peer: scipy map_coordinates order 1", ms, errors(np.concatenate(
        [sb.scipy_bilinear(img, euv)[:, :3], np.ones((len(euv), 1))], 1), ref4, False))
    return tab


def knob_bump(a):
    w = a.size
    tab = Table("bump", f"Bump differential step: fbm height (scale 4, 4 octaves, strength "
                f"0.05) on the orthographic plane ({w}x{w}), one grazing light")
    light = (0.8, -0.3, -0.5)
    g = texgraph.load({"texgraph": 1, "nodes": {"h": {"type": "fbm", "params": {
        "scale": 4.0, "octaves": 4.0}}}, "outputs": {"height": "h", "diffuse": [0.7] * 3,
                                                     "specular": [0.3] * 3, "shininess": 30}})
    e = 1e-6

    def mat(p, uv, nrm, v):
        def hgt(dp):
            return fractal64((p + dp) * 4.0, octaves=4.0)
        hx = (hgt([e, 0, 0]) - hgt([-e, 0, 0])) / (2 * e)
        hy = (hgt([0, e, 0]) - hgt([0, -e, 0])) / (2 * e)
        n2 = unit(np.stack([-0.05 * hx, -0.05 * hy, np.ones_like(hx)], 1))
        return blinn64(n2, v, np.array([0.7] * 3), np.array([0.3] * 3), 30.0, light)

    ref = reference(ORTHO, w, w, a.ref_ss, mat)
    lit = {"lights": [{"type": "ambient", "intensity": 0.05},
                      {"type": "directional", "direction": list(light)}], "background": 0.0,
           "bump_strength": 0.05}
    steps = [(0.0, "0 = footprint / 8 [default]")]
    steps += [(1.0 / (f * w), f"footprint / {f} (fixed {1.0 / (f * w):.1e} uv)")
              for f in (1, 2, 4, 8, 16)]
    steps += [(v, f"{v:g} uv") for v in (1e-6, 1e-5, 1e-2, 0.05)]
    for step, label in steps:
        ms, img = timed(lambda s=step: render(g, dict(ORTHO, **lit), w, w, bump_step=s),
                        a.runs)
        tab.add(label, ms, errors(img, ref))
    tab.notes.append("The orthographic plane has the same footprint (1 / width in uv) at "
                     "every pixel, so the fixed steps 1 / (k width) are exactly 'footprint / "
                     "k' here.")
    return tab


def knob_supersample(a):
    tabs = []
    g = texgraph.load(MARBLE)
    for name, scene, (w, h) in (("sphere", NEAR, (a.size, a.size)), ("receding plane", PLANE,
                                                                      a.plane)):
        tab = Table(f"ss_{scene['geometry']}", f"Supersampling: examples/marble.json on the "
                    f"{name} ({w}x{h}, all pixels)", ("time ms", "RMSE", "max abs", "PSNR dB",
                                                      "first render ms"))
        ref = reference(scene, w, h, a.ref_ss, marble64)
        for n in (1, 2, 3, 4):
            t0 = time.perf_counter()
            render(g, dict(scene, **LIT), w, h, ss=n)
            first = 1e3 * (time.perf_counter() - t0)
            sc = dict(scene, **LIT)
            ms, img = timed(lambda n=n, sc=sc, w=w, h=h: render(g, sc, w, h, ss=n), a.runs)
            tab.add(f"{n}x{n}" + (" [default]" if n == 1 else ""), ms,
                    errors(img, ref, interior=False), f"{first:.0f}")
        tab.notes.append("time ms: warm geometry (a light or material edit); first render "
                         "ms: a new camera or size, including the geometry pass of n^2 rays "
                         "per pixel.")
        tabs.append(tab)
    return tabs


def upsample2(img):
    """2x bilinear upsampling with pixel centres (edge clamp), like a browser <img>."""
    h, w = img.shape[:2]

    def axis(n):
        x = (np.arange(2 * n) + 0.5) / 2.0 - 0.5
        i0 = np.clip(np.floor(x).astype(int), 0, n - 1)
        return i0, np.clip(i0 + 1, 0, n - 1), np.clip(x - np.floor(x), 0, 1)
    (y0, y1, fy), (x0, x1, fx) = axis(h), axis(w)
    top = img[y0][:, x0] * (1 - fx)[None, :, None] + img[y0][:, x1] * fx[None, :, None]
    bot = img[y1][:, x0] * (1 - fx)[None, :, None] + img[y1][:, x1] * fx[None, :, None]
    return top * (1 - fy)[:, None, None] + bot * fy[:, None, None]


def knob_resolution(a):
    w = 2 * a.size
    tab = Table("resolution", f"Preview resolution: examples/marble.json on the sphere, "
                f"compared at {w}x{w} (all pixels)")
    g = texgraph.load(MARBLE)
    ref = reference(NEAR, w, w, max(4, a.ref_ss // 2), marble64)
    sc = dict(NEAR, **LIT)
    ms, img = timed(lambda: upsample2(render(g, sc, a.size, a.size).astype(np.float64)),
                    a.runs)
    tab.add(f"{a.size}^2 rendered, bilinear upsampled (NumPy)", ms, errors(img, ref, False))
    ms, img = timed(lambda: render(g, sc, a.size, a.size), a.runs)
    tab.add(f"{a.size}^2 rendered, display-side upsampling (render time only)", ms,
            errors(upsample2(img.astype(np.float64)), ref, False))
    ms, img = timed(lambda: render(g, sc, w, w), a.runs)
    tab.add(f"{w}^2 native [default]", ms, errors(img, ref, False))
    ms, img = timed(lambda: render(g, sc, w, w, ss=2), a.runs)
    tab.add(f"{w}^2 with 2x2 supersampling", ms, errors(img, ref, False))
    return tab


# --- peers: the marble graph in pure NumPy vs the JIT ------------------------------------

def numpy_marble(p, chunk=1 << 17):
    """examples/marble.json's diffuse channel in plain NumPy float64 (no numba)."""
    mp = MARBLE_GRAPH["nodes"]["veins"]["params"]
    return np.concatenate([marble_diffuse(p[i:i + chunk], np_fractal3(
        p[i:i + chunk] * mp["scale"], mp["octaves"], turbulence=True))
        for i in range(0, len(p), chunk)])


def peer_marble(a):
    w = 2 * a.size
    tab = Table("peer_marble", f"examples/marble.json diffuse on the {w}x{w} sphere's visible "
                "points (point sampled): JIT engine vs pure NumPy",
                ("time ms", "Msamples/s", "max abs vs float64", "speed-up vs NumPy"),
                ("{:.1f}", "{:.2f}", "{:.1e}", "{:.1f}x"), "implementation", plot=False)
    pts = []
    render_scene(load_scene(dict(NEAR, **UNLIT)), w, w,
                 lambda ctx, ch: (pts.append(ctx) or {}, {}))
    ctx = pts[0]
    data = copy.deepcopy(MARBLE_GRAPH)
    data["nodes"]["veins"]["params"]["antialias"] = "off"
    g = texgraph.load(data)
    ref = marble_diffuse(ctx.p)
    rows = []
    for nt in sorted({1, n_threads()}):
        with threads(nt):
            ms, out = timed(lambda: texgraph.evaluate(g, ctx, ["diffuse"], engine=Engine())[0]
                            ["diffuse"], a.runs)
        rows.append((f"texgraph.evaluate ({nt} thread{'s' * (nt > 1)})", ms, out))
    mp = data["nodes"]["veins"]["params"]
    q = ctx.p * mp["scale"]
    ms, t32 = timed(lambda: noise.turbulence3(q, octaves=mp["octaves"], precision="single"),
                    a.runs)
    rows.append(("of which texgraph.noise.turbulence3 alone", ms, marble_diffuse(ctx.p, t32)))
    ms, out = timed(lambda: numpy_marble(ctx.p), a.runs)
    rows.append(("pure NumPy float64 (bench/noise.py np_perlin3)", ms, out))
    for label, ms, out in rows:
        tab.row(label, ms, ctx.n / ms / 1e3, float(np.abs(out - ref).max()), rows[-1][1] / ms)
        print(f"  {label:44s} {ms:9.2f} ms  {ctx.n / ms / 1e3:7.2f} Ms/s  "
              f"max {np.abs(out - ref).max():.1e}", flush=True)
    return tab


def run_script(args):
    r = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return r.stdout.strip() if r.returncode == 0 else f"failed:\n{r.stderr[-2000:]}"


# --- report ------------------------------------------------------------------------------

def pareto(points):
    """Indices of the points no other point beats in both time and error."""
    keep = []
    for i, (t, e) in enumerate(points):
        if not any((t2 <= t and e2 <= e) and (t2 < t or e2 < e) for t2, e2 in points):
            keep.append(i)
    return sorted(keep, key=lambda i: points[i][0])


def plot(tables, path):
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    tabs = [t for t in tables if t.plot]
    cols = 4
    rows = -(-len(tabs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.8 * cols, 4.2 * rows))
    for ax, tab in zip(np.ravel(axes), tabs, strict=False):
        pts = [(r[1], r[2], r[0]) for r in tab.rows if r[-1] and np.isfinite(r[2])]
        front = pareto([(t, e) for t, e, _ in pts])
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], c="tab:blue", s=22, zorder=3)
        ax.plot([pts[i][0] for i in front], [pts[i][1] for i in front], "-o", c="tab:red",
                ms=9, mfc="none", label="Pareto front", zorder=2)
        dflt = [p for p in pts if "[default" in p[2]]
        ax.scatter([p[0] for p in dflt], [p[1] for p in dflt], marker="*", s=160,
                   c="tab:green", label="current default", zorder=4)
        for t, e, label in pts:
            ax.annotate(label.split(" [")[0].split(" (")[0], (t, e), fontsize=6.5,
                        xytext=(3, 3), textcoords="offset points")
        for axis, vals, setter in ((ax.xaxis, [p[0] for p in pts], ax.set_xscale),
                                   (ax.yaxis, [p[1] for p in pts], ax.set_yscale)):
            if min(vals) > 0 and max(vals) / min(vals) > 3:
                setter("log")
                axis.set_minor_formatter(NullFormatter())
            else:
                axis.get_major_formatter().set_useOffset(False)
        ax.set_xlabel(f"{tab.cols[0]} (median of runs)")
        ax.set_ylabel("RMSE vs float64 reference")
        ax.set_title("\n".join(textwrap.wrap(tab.title, 52)), fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
    for ax in np.ravel(axes)[len(tabs):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _row(tab, part):
    return next(r for r in tab.rows if part in r[0])


def write_doc(tables, extra, a, path, load, seconds):
    tab = {t.key: t for t in tables}
    op, osph = tab["octaves_plane"], tab["octaves_sphere"]
    ap, op10 = (_row(op, k) for k in ("auto (10", "off, 10"))
    asp, os10 = (_row(osph, k) for k in ("auto (10", "off, 10"))
    pr = tab["precision"]
    f32, f64 = _row(pr, "float32, p + 0"), _row(pr, "float64, p + 0")
    dev = max(float(r[5]) for r in pr.rows if r[0].startswith("float32"))
    fl = tab["filter"]
    bil, tri, ani = (_row(fl, k) for k in ("bilinear", "trilinear", "anisotropic"))
    bu = tab["bump"]
    b0 = _row(bu, "[default]")
    b1 = _row(bu, "footprint / 1 ")
    fracs = [r for r in bu.rows if r[0].startswith("footprint /")]
    low = min(r[2] for r in fracs)
    bbest = next(r for r in fracs if r[2] <= 1.25 * low)  # the largest step within 25 %
    ss = tab["ss_sphere"]
    s1, s2, s4 = (_row(ss, k) for k in ("1x1", "2x2", "4x4"))
    rs = tab["resolution"]
    up, upr, nat = (_row(rs, k) for k in ("(NumPy)", "render time only", "native"))
    proof = tab["proof"].rows
    speed = tab["speed"].rows
    speed_wins = sum(r[3] < 1 for r in speed)
    wins_now = sum(r[5] < 1 for r in proof)
    fractal = [r for r in proof if r[0].split(",")[0] in ("fbm", "turbulence", "ridged",
                                                           "marble")]
    closer = min(1.0 / r[5] for r in fractal)
    cost = [r[1] / r[2] for r in fractal]
    md = [
        "# Speed against error", "",
        "Generated by `python bench/accuracy.py` (part of `make bench`); do not edit by hand. "
        f"Run on {os.cpu_count()} cores, load average {load[0]:.2f} at the start and "
        f"{load[1]:.2f} at the end (the machine is shared: treat times within ~20 % as "
        f"equal), {seconds:.0f} s in all.", "",
        "Every error is against a **float64, supersampled reference** computed by the "
        "benchmark itself: its own ray caster (the camera formulas of docs/scene.md, exact "
        f"plane / sphere hits), {a.ref_ss} x {a.ref_ss} stratified-jittered rays per pixel "
        "(texture filter: the same on bench/sampling.py's uv), the material in float64 "
        "(`texgraph.noise` with `precision=\"double\"`, NumPy transcriptions of the node "
        "formulas and of Blinn-Phong) and a box average per pixel. RMSE, max |error| and PSNR "
        "(peak 1) are on linear RGB; texture knobs compare the pixels both images cover "
        "fully, supersampling and resolution compare every pixel. Times are medians of "
        f"{a.runs} runs after a warm-up, each with a fresh engine cache (the geometry pass "
        "stays cached, as in an editing session).", "",
        "![speed against error, one panel per knob, Pareto front in red](accuracy.png)", "",
        "## Defaults and why", "",
        "| knob | default | recommendation |", "|---|---|---|",
        f"| octave limiting | `antialias: auto`: footprint taps (the octaves above the pixel "
        f"frequency spent on 2 or 4 taps of the ones near it) | "
        f"RMSE on the receding plane {ap[2]:.4f} (auto) / {op10[2]:.4f} (off), distant "
        f"sphere {asp[2]:.4f} / {os10[2]:.4f} |",
        f"| kernel precision | float32 (`single`) | keep: deviation from float64 <= {dev:.1e} "
        f"at every |p| tested, float64 costs {f64[1] / max(f32[1], 1e-9):.2f}x |",
        f"| texture filter | trilinear | keep: {bil[2] / tri[2]:.0f}x lower RMSE than "
        f"bilinear; anisotropic gains {100 * (1 - ani[2] / tri[2]):.0f} % for "
        f"{ani[1] / tri[1]:.1f}x the time |",
        f"| bump / height_to_normal step | 0 = footprint / 8 | RMSE {b0[2]:.4f} against "
        f"{b1[2]:.4f} for a whole-pixel step (best fraction {low:.4f}, "
        f"{bbest[0].split(' (')[0]}) |",
        f"| supersample | 1 | keep 1 for interaction; 2x2 halves the RMSE ({s1[2]:.4f} -> "
        f"{s2[2]:.4f}) for {s2[1] / s1[1]:.0f}x the time, 4x4 reaches {s4[2]:.4f} |",
        f"| preview resolution | 512^2 | render {a.size}^2 while dragging ({upr[1]:.0f} ms vs "
        f"{nat[1]:.0f} ms, RMSE {upr[2]:.4f} vs {nat[2]:.4f} after upsampling), 512^2 on "
        "release |", "",
        "**Octave limiting.** With `antialias: auto` the fractal nodes (perlin, fbm, "
        "turbulence, ridged, and marble's turbulence) take the pixel's two screen-axis steps "
        "through the node's transform into noise space (L the longer, S the shorter) and, per "
        "block of 256 samples, compute only the octaves some sample keeps (f |L| < 2^1.5 "
        "lattice cells); the evaluations so saved, less one, go to 2 or 4 taps across the "
        "pixel for the octaves near the pixel frequency, handed out greedily by a fitted "
        "model of the squared error each buys, and each octave's taps' mean is weighted "
        "towards the octave's mean by the regression of a box mean on its centre sample "
        "(texgraph/kernels/fractal_taps.py, octave_fade.py; the constants are measured by "
        "`python bench/filtering.py --taps`). The rule before it weighted each octave by "
        "its box RMS over one isotropic width, which left the octaves near the pixel "
        "frequency aliasing: 13-33 % closer than point sampling where this rule is "
        "2.4-4x closer. Marble keeps its turbulence as 4 sums, one per cell of the "
        "pixel's split, and box-filters its vein sine over each cell with the phase taken "
        "as linear across it, plus a Gaussian phase spread for the share of the turbulence "
        "the taps leave out. Wood and domain_warp keep the isotropic fade "
        f"(texgraph.noise's `footprint`). The fractal nodes are {closer:.1f}x or more "
        f"closer than point sampling in every case of the next table, at "
        f"{min(cost):.2f}-{max(cost):.2f}x its evaluate time there (it computes fewer noise "
        "evaluations than point sampling, but its per-sample footprint pass, the taps' "
        "coordinates and sums, the weights and marble's 4 sines cost more than the "
        "evaluations it saves; the measured breakdown, and why fewer taps are no way out, "
        "is in texgraph/kernels/fractal_taps.py). Fixed octave counts are no substitute: "
        "fewer octaves help the distant view and hurt close-ups. Checker, bricks and wood are "
        "box-filtered in "
        f"closed form; overall auto is closer in {wins_now} of {len(proof)} node/scene "
        f"cases. Speed: at these small previews the evaluate stage is dominated by fixed "
        f"costs; at preview size (next table) auto is faster in {speed_wins} of "
        f"{len(speed)} cases.", "",
        f"**Precision.** float32 after the float64 lattice split stays within {dev:.1e} of "
        "float64, at p and at p + 1e5 alike (tests/test_stability.py bounds it at 1e3, 1e5, "
        "1e7 and negative coordinates), far below every filtering error here, and it is the "
        "faster path.", "",
        f"**Bump step.** A forward difference over a whole pixel evaluates the slope half a "
        f"pixel off and smooths it: RMSE {b1[2]:.4f}. Steps of a fraction of the footprint "
        f"are up to {b1[2] / bbest[2]:.1f}x closer, at the same cost (the differential stack "
        "is 3N samples whatever the step). Very small absolute steps are accurate on this "
        "band-limited height too, but do not follow the zoom; very large ones blur. The "
        "default, an eighth of the footprint (`DIFFERENTIAL_FRACTION` in texgraph/core/context.py, "
        "used by the renderer's bump and the height_to_normal node), follows the zoom and "
        "sits near the best fraction.", "",
        "**Supersampling** is the expensive, accurate option: n x n jittered rays per pixel, "
        "averaged in linear space before the tone map, sub-pixel footprints (so band limiting "
        "still applies per ray). "
        + ("Every count is on the Pareto front" if len(pareto([(r[1], r[2]) for r in ss.rows]))
           == len(ss.rows) else "Not every count is on the Pareto front (see the plot)")
        + "; the first render of a new camera also pays the geometry pass of n^2 rays "
        "(last column).", "",
        "## Tables", ""]
    order = ["octaves_plane", "octaves_sphere", "proof", "speed", "precision", "filter", "bump",
             "ss_sphere", "ss_plane", "resolution"]
    md += [tab[k].markdown() + "\n" for k in order]
    md += ["## Peers", "", "The same material (examples/marble.json's diffuse channel, point "
           "sampled) evaluated by the engine's numba kernels and by a pure-NumPy float64 "
           "implementation of its graph (bench/accuracy.py `numpy_marble`, on bench/noise.py's "
           "vectorised Perlin):", "", tab["peer_marble"].markdown(),
           "Only the turbulence runs in numba here; the transform, sine, remap and colour "
           "ramp are NumPy in both rows, so the ratio is far below the noise kernel's own "
           "(bench/noise.py, below): in the engine row the NumPy glue of the marble, remap "
           "and color_ramp nodes costs more than the turbulence kernel.", ""]
    for key, title in (("noise", "bench/noise.py"), ("sampling", "bench/sampling.py")):
        if key in extra:
            md += [f"### {title} (same run)", "", "```", extra[key], "```", ""]
    if "startup" in extra:
        md += ["## Start-up (bench/startup.py)", "", extra["startup"], "",
               "Kernels are `cache=True` and compile lazily, so a graph compiles only what it "
               "uses; the ray caster has one kernel per geometry kind for the same reason. "
               "The warm first preview is dominated by imports (numba, numpy, the pydantic "
               "scene models) and numba's one-off dispatcher initialisation, which imports "
               "scipy.linalg when scipy is installed (a dev-only dependency: compare the "
               "'scipy hidden' row). A service can take the rest off the first request by "
               "rendering a tiny preview of a typical graph in a background thread at "
               "start.", ""]
    path.write_text("\n".join(md))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=256, help="preview size of the render knobs")
    ap.add_argument("--ref-ss", type=int, default=16, help="reference rays per pixel side")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="small sizes, no peers / start-up")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "docs"))
    a = ap.parse_args()
    if a.quick:
        a.size, a.ref_ss, a.no_peers, a.no_startup = min(a.size, 96), min(a.ref_ss, 8), True, True
    a.runs = max(5, a.runs)
    a.plane, a.far = (a.size, a.size * 3 // 4), (a.size, a.size)
    a.tex_screen = (a.size, a.size * 5 // 8)
    t_start = time.perf_counter()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{n_threads()} threads, load average {load:.2f}; reference {a.ref_ss}x{a.ref_ss} "
          f"rays per pixel, float64; median of {a.runs} runs", flush=True)
    tables = []
    for fn in (knob_octaves, knob_proof, knob_speed, knob_precision, knob_filter, knob_bump,
               knob_supersample, knob_resolution, peer_marble):
        print(f"\n{fn.__name__}", flush=True)
        out = fn(a)
        tables += out if isinstance(out, list) else [out]
    extra = {}  # printed as well: `make bench` runs these scripts only here
    if not a.no_peers:
        for key, args in (("noise", ["--runs", str(a.runs), "--size", "512", "--no-startup"]),
                          ("sampling", [])):
            print(f"\nbench/{key}.py", flush=True)
            extra[key] = run_script([f"bench/{key}.py", *args])
            print(extra[key], flush=True)
    if not a.no_startup:
        print("\nbench/startup.py", flush=True)
        import startup

        extra["startup"] = startup.markdown(startup.measure(3, a.runs))
        print(extra["startup"], flush=True)
    out = Path(a.out)
    plot(tables, out / "accuracy.png")
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    write_doc(tables, extra, a, out / "accuracy.md", (load, load_end),
              time.perf_counter() - t_start)
    print(f"\nwrote {out / 'accuracy.md'} and {out / 'accuracy.png'} in "
          f"{time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
