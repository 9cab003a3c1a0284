"""Phong / Blinn-Phong shading kernels (seed chapter 3, equations 3.1-3.9).

Per point, with unit N (shading normal), V (towards the viewer), L (towards the light):

    I = Ie + Ia ka + sum_i att_i spot_i (Id_i kd max(N.L_i, 0) + Is_i ks S_i)
    S_i = max(R_i.V, 0)^n, R_i = 2 (N.L_i) N - L_i          (Phong)
    S_i = max(N.H_i, 0)^n, H_i = (L_i + V) / |L_i + V|      (Blinn-Phong)
    S_i = 0 wherever N.L_i <= 0                              (3.4 / 3.9)

RGB products are componentwise. Hard cases (see docs/scene.md):
* 0^0 = 1: n = 0 gives a constant Is ks over the lit side (the limit of x^n as n -> 0).
* |L + V| ~ 0 (light exactly behind the point as seen by the viewer): no highlight (S = 0).
* a point / spot light at the shaded point (d < 1e-9): L = N, the spot factor is 1 and the
  decay distance is clamped to D_MIN, so 1 / d^2 stays finite.
* a shading normal that is zero / non-finite becomes V; one facing away from the viewer
  (N.V < NV_MIN) is bent towards V until N.V = NV_MIN.
* sums run in float64 and are clamped to [0, float32 max]; NaN never leaves.

Light rows (L, 20) float64: type (0 directional, 1 point, 2 spot), [1:4] position or, for
directional lights, the unit vector towards the light, [4:7] unit spot axis (the way the light
travels), [7:10] Id, [10:13] Is, [13:16] decay (c, a, b) -> 1 / (c + a d + b d^2), [16] cos of
the cutoff, [17] spot exponent, [18] cos of (cutoff - penumbra), [19] 1 if a penumbra is set.
"""

from __future__ import annotations

import math

from numba import njit

LIGHT_FIELDS = 20
D_MIN = 1e-4
NV_MIN = 1e-3
MAX_ATT = 1e30
F32_MAX = 3.4028234663852886e38


@njit(cache=True, nogil=True)
def _pos(x):
    return x if x > 0.0 else 0.0  # also maps NaN to 0


@njit(cache=True, nogil=True)
def _unit01(x):
    return 1.0 if x > 1.0 else (x if x > 0.0 else 0.0)


@njit(cache=True, nogil=True)
def _power(x, n):
    if n <= 0.0:
        return 1.0  # 0^0 = 1 by continuity in x
    if x <= 0.0:
        return 0.0
    return x ** n


@njit(cache=True, nogil=True)
def perturb_kernel(lo, hi, normal, side, tangent, bitangent, nmap, use_nmap, height, step,
                   len_u, len_v, use_bump, strength, out):
    """Shading normals from a tangent-space normal map and/or a bump height field.

    The frame is the outward one (side * normal, T, B). A tangent-space normal (x, y, z) maps
    to x T + y B + z N; z < 0 is clamped to 0 and a (near) zero vector keeps N. The bump term
    follows Blinn (1978) for orthogonal tangents: N' = N - s (dh/ds_T T + dh/ds_B B) with the
    arc-length derivatives (h(u + step) - h) / (step |dp/du|) from the differential stack
    ``height`` (3N: centre, +u, +v); a shift that does not move the point (the pole) gives 0.
    """
    n_pts = normal.shape[0]
    for i in range(lo, hi):
        sg = 1.0 if side[i] >= 0.0 else -1.0
        nx, ny, nz = sg * normal[i, 0], sg * normal[i, 1], sg * normal[i, 2]
        tx, ty, tz = tangent[i, 0], tangent[i, 1], tangent[i, 2]
        bx, by, bz = bitangent[i, 0], bitangent[i, 1], bitangent[i, 2]
        if use_nmap:
            a, b, c = nmap[i, 0], nmap[i, 1], nmap[i, 2]
            if math.isfinite(a) and math.isfinite(b) and math.isfinite(c):
                if c < 0.0:
                    c = 0.0
                if a * a + b * b + c * c > 1e-12:
                    mx = a * tx + b * bx + c * nx
                    my = a * ty + b * by + c * ny
                    mz = a * tz + b * bz + c * nz
                    m = math.sqrt(mx * mx + my * my + mz * mz)
                    if m > 1e-12:
                        nx, ny, nz = mx / m, my / m, mz / m
        if use_bump:
            h0 = height[i]
            du = step[i] * len_u[i]
            dv = step[i] * len_v[i]
            gu = (height[n_pts + i] - h0) / du if du > 1e-9 else 0.0
            gv = (height[2 * n_pts + i] - h0) / dv if dv > 1e-9 else 0.0
            gu = gu if math.isfinite(gu) else 0.0
            gv = gv if math.isfinite(gv) else 0.0
            gu = min(max(gu, -1e6), 1e6) * strength
            gv = min(max(gv, -1e6), 1e6) * strength
            mx = nx - gu * tx - gv * bx
            my = ny - gu * ty - gv * by
            mz = nz - gu * tz - gv * bz
            m = math.sqrt(mx * mx + my * my + mz * mz)
            if m > 1e-12:
                nx, ny, nz = mx / m, my / m, mz / m
        out[i, 0] = sg * nx
        out[i, 1] = sg * ny
        out[i, 2] = sg * nz


@njit(cache=True, nogil=True)
def shade_kernel(lo, hi, normal, view, position, kd, ks, shin, ka, ke, ambient, lights, blinn,
                 out, out_normal):
    """Equation 3.7 with the 3.3 / 3.4 / 3.9 clamps, summed over ``lights``; writes the RGB
    intensity and the shading normal actually used (after the back-facing fix)."""
    n_lights = lights.shape[0]
    for i in range(lo, hi):
        vx, vy, vz = float(view[i, 0]), float(view[i, 1]), float(view[i, 2])
        nx, ny, nz = float(normal[i, 0]), float(normal[i, 1]), float(normal[i, 2])
        m = math.sqrt(nx * nx + ny * ny + nz * nz)
        if not (m > 1e-12 and m < 1e30):
            nx, ny, nz, m = vx, vy, vz, 1.0
        nx, ny, nz = nx / m, ny / m, nz / m
        ndv = nx * vx + ny * vy + nz * vz
        if ndv < NV_MIN:
            k = NV_MIN - ndv
            nx, ny, nz = nx + k * vx, ny + k * vy, nz + k * vz
            m = math.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / m, ny / m, nz / m
        px, py, pz = position[i, 0], position[i, 1], position[i, 2]
        kd0, kd1, kd2 = _unit01(kd[i, 0]), _unit01(kd[i, 1]), _unit01(kd[i, 2])
        ks0, ks1, ks2 = _unit01(ks[i, 0]), _unit01(ks[i, 1]), _unit01(ks[i, 2])
        n_exp = min(_pos(float(shin[i])), 1e4)
        r = _pos(ke[i, 0]) + ambient[0] * _unit01(ka[i, 0])
        g = _pos(ke[i, 1]) + ambient[1] * _unit01(ka[i, 1])
        b = _pos(ke[i, 2]) + ambient[2] * _unit01(ka[i, 2])
        for j in range(n_lights):
            kind = lights[j, 0]
            att = 1.0
            if kind == 0.0:
                lx, ly, lz = lights[j, 1], lights[j, 2], lights[j, 3]
            else:
                lx, ly, lz = lights[j, 1] - px, lights[j, 2] - py, lights[j, 3] - pz
                d = math.sqrt(lx * lx + ly * ly + lz * lz)
                apex = d < 1e-9
                if apex:
                    lx, ly, lz = nx, ny, nz
                else:
                    lx, ly, lz = lx / d, ly / d, lz / d
                dd = max(d, D_MIN)
                att = min(1.0 / (lights[j, 13] + lights[j, 14] * dd + lights[j, 15] * dd * dd),
                          MAX_ATT)
                if kind == 2.0 and not apex:
                    cs = -(lx * lights[j, 4] + ly * lights[j, 5] + lz * lights[j, 6])
                    if cs < lights[j, 16]:
                        continue
                    att *= _power(_pos(cs), lights[j, 17])
                    if lights[j, 19] > 0.0 and cs < lights[j, 18]:
                        t = (cs - lights[j, 16]) / (lights[j, 18] - lights[j, 16])
                        att *= t * t * (3.0 - 2.0 * t)
            ndl = nx * lx + ny * ly + nz * lz
            if ndl <= 0.0 or att <= 0.0:
                continue
            f = att * ndl
            r += f * lights[j, 7] * kd0
            g += f * lights[j, 8] * kd1
            b += f * lights[j, 9] * kd2
            if ks0 + ks1 + ks2 > 0.0:
                if blinn:
                    hx, hy, hz = lx + vx, ly + vy, lz + vz
                    hl = math.sqrt(hx * hx + hy * hy + hz * hz)
                    x = (nx * hx + ny * hy + nz * hz) / hl if hl > 1e-6 else 0.0
                    s = _power(_pos(x), n_exp) if hl > 1e-6 else 0.0
                else:
                    rx = 2.0 * ndl * nx - lx
                    ry = 2.0 * ndl * ny - ly
                    rz = 2.0 * ndl * nz - lz
                    s = _power(_pos(rx * vx + ry * vy + rz * vz), n_exp)
                s *= att
                r += s * lights[j, 10] * ks0
                g += s * lights[j, 11] * ks1
                b += s * lights[j, 12] * ks2
        out[i, 0] = min(_pos(r), F32_MAX)
        out[i, 1] = min(_pos(g), F32_MAX)
        out[i, 2] = min(_pos(b), F32_MAX)
        out_normal[i, 0] = nx
        out_normal[i, 1] = ny
        out_normal[i, 2] = nz
