"""Phong -> GGX (issue 14): texgraph's Blinn-Phong preview (shade_kernel itself) against the
exported material under glTF 2.0 Appendix B + KHR_materials_specular, for n = 4 ... 1000.
Writes its section of docs/export.md (method, units, tables) and
docs/figures/phong_ggx_lobes.png:  .venv/bin/python bench/phong_ggx.py
"""

from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph.export.pbr import roughness_from_shininess  # noqa: E402
from texgraph.kernels.shade import NV_MIN, shade_kernel  # noqa: E402
from texgraph.renderer.lights import Directional, pack_lights  # noqa: E402

NS = (4, 8, 16, 32, 64, 128, 256, 512, 1000)
ELEVS = (10, 20, 30, 40, 45, 50, 60, 70, 80, 90)  # light elevation above the surface, degrees
PEAK_ELEVS, DIFF_ELEVS = (10, 45, 90), (10, 30, 45, 60, 90)
F0 = min(((1.5 - 1.0) / (1.5 + 1.0)) ** 2 * 1.0, 1.0) * 1.0   # KHR_materials_specular, ks = 1
DOC, FIG = ROOT / "docs" / "export.md", ROOT / "docs" / "figures" / "phong_ggx_lobes.png"
TITLE = "## Phong -> GGX: the measured difference"


def light_dir(elev):
    t = math.radians(90.0 - elev)
    return np.array([-math.sin(t), 0.0, math.cos(t)])       # mirror direction (sin t, 0, cos t)


def in_plane(t_deg):
    t = np.radians(t_deg)
    return np.stack([np.sin(t), 0 * t, np.cos(t)], axis=1)


TH = np.linspace(0.0, 89.99, 18000)          # normal-incidence view angles (deg), light = N
L90, V90 = np.array([0.0, 0.0, 1.0]), in_plane(TH)


def view_grid(elev, n_psi=480, n_phi=256):
    """(V (M, 3), solid-angle weights (M,)) on the sphere around the mirror direction."""
    t = math.radians(90.0 - elev)
    r, e1 = np.array([math.sin(t), 0, math.cos(t)]), np.array([math.cos(t), 0, -math.sin(t)])
    u = (np.arange(n_psi) + 0.5) / n_psi
    psi, dpsi = np.pi * u ** 3, 3 * np.pi * u ** 2 / n_psi
    phi = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    ps, ph = (a.ravel()[:, None] for a in np.meshgrid(psi, phi, indexing="ij"))
    d = np.cos(ps) * r + np.sin(ps) * (np.cos(ph) * e1 + np.sin(ph) * [0.0, 1.0, 0.0])
    return d, (np.sin(psi) * dpsi)[:, None].repeat(n_phi, 1).ravel() * (2 * np.pi / n_phi)


def preview(L, V, n, kd=0.0, ks=1.0):
    """texgraph's shade_kernel, Blinn-Phong, one directional light of intensity 1 (Id = Is = 1)."""
    m = len(V)
    ambient, lights = pack_lights([Directional(direction=tuple(-L), intensity=(1.0, 1.0, 1.0))])
    out, out_n, z3 = np.empty((m, 3)), np.empty((m, 3)), np.zeros((m, 3))
    shade_kernel(0, m, np.tile([0.0, 0.0, 1.0], (m, 1)), np.ascontiguousarray(V), z3,
                 np.full((m, 3), kd), np.full((m, 3), ks), np.full(m, float(n)), z3, z3,
                 ambient * 0.0, lights, True, out, out_n)
    return np.where(V[:, 2] > 0.0, out[:, 0], 0.0)


def gltf(L, V, r, f0=F0):
    """(specular, diffuse with kd = 1) outgoing radiance of the glTF material, E = 1."""
    a2 = r ** 4                                         # alpha = roughness^2
    h = L + V
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    nl, nv, nh, vh = L[2], V[:, 2], h[:, 2], np.abs(np.einsum("ij,ij->i", V, h))
    ok = (nl > 0) & (nv > 0) & (nh > 0)
    nv = np.where(ok, nv, 1.0)
    d = a2 / (np.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    vis = 0.5 / (nv * math.sqrt(nl * nl * (1 - a2) + a2) + nl * np.sqrt(nv * nv * (1 - a2) + a2))
    f = f0 + (1.0 - f0) * (1.0 - vh) ** 5               # f90 = specular = 1
    return np.where(ok, f * d * vis * nl, 0.0), np.where(ok, (1.0 - f) / np.pi * nl, 0.0)


def hwhm(y):
    """View angle (deg) where a lobe on TH first falls to half its mirror (TH = 0) value."""
    i = np.flatnonzero(y < 0.5 * y[0])
    if not len(i):
        return math.inf
    return float(np.interp(0.5 * y[0], [y[i[0]], y[i[0] - 1]], [TH[i[0]], TH[i[0] - 1]]))


def shape_error(grids, bps, r):
    """Relative L2 of the peak-normalised lobes: pooled over elevations, and per elevation."""
    num, den = [], []
    for (L, V, w), bp in zip(grids, bps, strict=True):
        g = gltf(L, V, r)[0]
        a, b = bp / bp.max(), g / g.max()
        num.append((w * (a - b) ** 2).sum())
        den.append((w * a * a).sum())
    return math.sqrt(sum(num) / sum(den)), np.sqrt(np.array(num) / np.array(den))


def matched_roughness(target):
    """Roughness whose GGX lobe has HWHM ``target`` (bisection in log r), None if r = 1 won't."""
    if hwhm(gltf(L90, V90, 1.0)[0]) < target:
        return None
    lo, hi = math.log(1e-3), 0.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if hwhm(gltf(L90, V90, math.exp(mid))[0]) < target else (lo, mid)
    return math.exp(0.5 * (lo + hi))


def crossover(ratios):
    """n where the log-log interpolated ratio crosses 1."""
    x, y = np.log(NS), np.log(ratios)
    i = int(np.flatnonzero(np.diff(np.sign(y)))[0])
    return math.exp(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


def main():
    t0 = time.perf_counter()
    grids = [(light_dir(e), *view_grid(e)) for e in ELEVS]
    L45, V45, w45 = grids[ELEVS.index(45)]
    spec, width = [], []
    for n in NS:
        r = float(roughness_from_shininess(n))
        bps = [preview(L, V, n) for L, V, _ in grids]
        ggs = [gltf(L, V, r)[0] for L, V, _ in grids]
        bp45, gg45 = bps[ELEVS.index(45)], ggs[ELEVS.index(45)]
        h = (L45 + V45) / np.linalg.norm(L45 + V45, axis=1, keepdims=True)
        ok = V45[:, 2] > NV_MIN                           # the kernel bends N below NV_MIN
        assert np.abs(bp45 - np.maximum(h[:, 2], 0.0) ** n)[ok].max() < 1e-12
        peaks = [gltf(light_dir(e), in_plane([90.0 - e]), r)[0][0] for e in PEAK_ELEVS]
        bp_peak = [preview(light_dir(e), in_plane([90.0 - e]), n)[0] for e in PEAK_ELEVS]
        e_bp, e_gg = (w45 * bp45).sum(), (w45 * gg45).sum()
        leak = (w45 * gltf(L45, V45, r, f0=0.0)[0]).sum() / e_gg
        k = (sum((g[2] * bp * gg).sum() for g, bp, gg in zip(grids, bps, ggs, strict=True))
             / sum((g[2] * gg * gg).sum() for g, gg in zip(grids, ggs, strict=True)))
        spec.append((n, r, max(bp_peak), min(bp_peak), peaks, e_bp, e_gg, k, leak))
        hb, hg = hwhm(preview(L90, V90, n)), hwhm(gltf(L90, V90, r)[0])
        assert abs(hb - 2 * math.degrees(math.acos(0.5 ** (1 / n)))) < 1e-3
        err, per = shape_error(grids, bps, r)
        rm = matched_roughness(hb)
        width.append((n, r, hb, hg, err, per.max(), ELEVS[int(per.argmax())], rm,
                      shape_error(grids, bps, rm)[0] if rm else math.nan))
    diff = []
    for e in DIFF_ELEVS:
        L, V, w = grids[ELEVS.index(e)]
        pd, gd = preview(L, V, 0.0, kd=1.0, ks=0.0), gltf(L, V, 0.5)[1]
        q = gd[V[:, 2] > 0] / pd[V[:, 2] > 0]
        diff.append((e, L[2], (w * gd).sum() / (w * pd).sum(), q.min(), q.max()))
    md = report(spec, width, diff, time.perf_counter() - t0)
    print(md)
    old = DOC.read_text() if DOC.exists() else "# glTF export: Blinn-Phong -> PBR\n"
    head, _, rest = old.partition(TITLE)              # replace only this section
    m = re.search(r"^## ", rest, flags=re.M)
    DOC.write_text(head.rstrip() + "\n\n" + md + ("\n" + rest[m.start():] if m else ""))
    figure(width)
    print(f"wrote {DOC.relative_to(ROOT)}, {FIG.relative_to(ROOT)} "
          f"({time.perf_counter() - t0:.0f} s)")


def report(spec, width, diff, seconds):
    t1 = ["| n | r | α | BP peak | " + " | ".join(f"GGX {e}°" for e in PEAK_ELEVS)
          + " | ∫BP dω | ∫GGX dω | GGX/BP E=1 | GGX/BP E=π | LSQ gain k | ks=0 leak |",
          "|" + "---|" * 13]
    for n, r, hi, lo, peaks, eb, eg, k, leak in spec:
        bp = f"{hi:.3g}" if hi == lo else f"{lo:.3g}..{hi:.3g}"
        t1.append(f"| {n} | {r:.4f} | {r * r:.4f} | {bp} | " + " | ".join(f"{g:.4g}" for g in peaks)
                  + f" | {eb:.4g} | {eg:.4g} | {eg / eb:.4g} | {math.pi * eg / eb:.4g} | {k:.4g} "
                  f"| {leak:.3f} |")
    t2 = ["| n | HWHM BP (°) | HWHM GGX (°) | GGX/BP | shape err | worst (elev) | r matched "
          "| r matched / r | shape err at r matched |", "|" + "---|" * 9]
    for n, r, hb, hg, err, worst, we, rm, err_m in width:
        m = f"{rm:.4f} | {rm / r:.3f} | {err_m:.3f}" if rm else "— | — | —"
        t2.append(f"| {n} | {hb:.3f} | {hg:.3f} | {hg / hb:.3f} | {err:.3f} | {worst:.3f} "
                  f"({we}°) | {m} |")
    t3 = ["| light elev | Phong kd N.L | glTF/Phong E=1 | glTF/Phong E=π | (1 - F) min..max |",
          "|---|---|---|---|---|"]
    t3 += [f"| {e}° | {nl:.4f} | {q:.4f} | {math.pi * q:.4f} | {math.pi * lo:.3f} .. "
           f"{math.pi * hi:.3f} |" for e, nl, q, lo, hi in diff]
    ratio = np.array([row[6] / row[5] for row in spec])
    dq, egg = [math.pi * row[2] for row in diff], [row[6] for row in spec]
    flags = [bool(w[7]) and w[8] > w[4] for w in width]
    worse = next(n for i, n in enumerate(NS) if all(flags[i:]))
    lim = math.sqrt((math.sqrt(2) - 1) / math.log(2))
    return f"""{TITLE}

Generated by [bench/phong_ggx.py](../bench/phong_ggx.py) ({seconds:.0f} s); the quadrature
is converged to 3 significant figures.

**Method.** (a) is texgraph's `shade_kernel` itself, Blinn-Phong, one directional light of
intensity 1, ks = 1: `ks Is max(N.H, 0)^n` wherever N.L > 0 (not multiplied by N.L, no
(n + 2) / (2π) normalisation), plus `kd Id max(N.L, 0)`: the 3.3 / 3.4 / 3.9 clamps.
(b) is the exported material under the glTF 2.0 Appendix B BRDF: metallic 0, α = r²,
r = (2 / (n + 2))^¼, Trowbridge-Reitz D, the height-correlated Smith visibility (the current
spec text, the Khronos Sample Renderer, three.js), Schlick F with KHR_materials_specular's
dielectric `f0 = min(0.04 ks, 1) specular`, `f90 = specular` (ior 1.5, specular = 1, ks = 1:
f0 = {F0:.2f}), diffuse `(1 - F) kd / π`, and `L_o = f E (N.L)`. Views cover the whole sphere
around the mirror direction (dense near it, exact solid-angle weights, 0 below the horizon);
lights at 10°, 20°, ..., 90° and 45° elevation (isotropic: light azimuth does not matter).

**Light units.** E is the light's irradiance at normal incidence. E = 1: a KHR_lights_punctual
directional light of intensity 1 in the Khronos Sample Renderer or three.js ≥ r155. E = π:
three.js's legacy lights, which multiplied punctual lights by π so that Lambert gives kd N.L,
the Phong convention. GGX numbers are for E = 1 unless a column says E = π (linear in E).

**Reading the tables.** *BP peak*, *GGX e°*: radiance at the mirror direction, light at e°
elevation. *∫ dω*: radiance integrated over the view hemisphere, light at 45°; *GGX/BP* is the
export's highlight brightness relative to the preview (its inverse, the gain that equalises
them). *LSQ gain k*: the one factor with BP ≈ k GGX (least squares over all elevations and
views, E = 1). *ks=0 leak*: GGX energy with ks = 0 over that with ks = 1 (f90 stays
`specular` = 1). *HWHM*: light at normal incidence, the view angle where the lobe first falls to
half its mirror value (Blinn-Phong: 2 acos 2^(-1/n)); inf if it never does above the horizon.
*shape err*: relative L2 of the two lobes each divided by its own maximum, pooled over the
elevations; *worst*: the worst elevation. *r matched*: the roughness with the preview's HWHM.

### Specular: peak and energy

{chr(10).join(t1)}

### Specular: lobe width and shape

{chr(10).join(t2)}

### Diffuse (kd = 1, any n; glTF/Phong integrated over the view hemisphere)

{chr(10).join(t3)}

**What it says.** With ks = 1 the exported highlight carries {ratio[0]:.3g}x (n = 4) to
{ratio[-1]:.3g}x (n = 1000) of the preview's energy at E = 1, equal near n ≈ {crossover(ratio):.0f}
(E = π: n ≈ {crossover(math.pi * ratio):.0f}). The preview's lobe is unnormalised, its energy
falls as 1/n, while GGX's stays at {min(egg):.3f}-{max(egg):.3f} (f0 = 0.04): no single gain
fixes every n. The width ratio tends to sqrt((√2 - 1) / ln 2) = {lim:.3f}: the two NDFs share
their peak 1 / (π α²), but GGX's core is narrower and its tail heavier. Matching the HWHM
instead needs r {width[-1][7] / width[-1][1]:.2f}x larger at n = 1000 and makes the pooled
shape error worse for n ≥ {worse}. Shapes differ most for grazing light, where GGX's Fresnel
and visibility move the maximum towards the horizon. Diffuse: glTF is (1 - F) / π of Phong at
E = 1, and {min(dq):.2f}-{max(dq):.2f} of it at E = π.

![Peak-normalised lobes in the plane of incidence](figures/phong_ggx_lobes.png)
"""


def figure(width):
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for j, (n, r, hb, *_, rm, _e) in enumerate(w for w in width if w[0] in (8, 64, 512)):
        for i, elev in enumerate((45, 10)):
            ax, L, t0 = axes[i, j], light_dir(elev), 90.0 - elev
            t = np.linspace(max(-89.9, t0 - 4 * hb), min(89.9, t0 + 4 * hb), 1201)
            lines = [(preview(L, in_plane(t), n), "k-", "texgraph Blinn-Phong"),
                     (gltf(L, in_plane(t), r)[0], "C0-", f"glTF GGX r = {r:.3f}")]
            if rm:
                lines.append((gltf(L, in_plane(t), rm)[0], "C1--", f"GGX r = {rm:.3f} (HWHM)"))
            for y, style, label in lines:
                ax.plot(t, y / y.max(), style, label=label)
            ax.axvline(t0, color="0.7", lw=0.8)
            ax.set_title(f"n = {n}, light {elev}° elevation", fontsize=10)
            ax.set_xlabel("view angle from N in the plane of incidence (°)")
            ax.legend(fontsize=7)
    fig.suptitle("Peak-normalised specular lobes (grey: mirror direction)")
    fig.tight_layout()
    FIG.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIG, dpi=110)


if __name__ == "__main__":
    main()
