"""texgraph.noise against independent float64 pure-Python references.

The oracle below is a transcription of Ken Perlin's reference Java ImprovedNoise (2002) with
its permutation typed in again here, plus pure-Python versions of the documented 4-D hash,
the fractal sums, band limiting and Worley cells. Pure Python is slow, so each comparison
uses ~100-200 points.
"""

import math
import threading

import numpy as np
import pytest

from texgraph import noise
from texgraph.kernels.gradient_noise import ABS_MEAN3, OCTAVE_SHIFT, SQ_MEAN3
from texgraph.kernels.octave_fade import _STEP, WIDTH, X_FULL, X_TOP, fade_of

KEN = [151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30,
       69, 142, 8, 99, 37, 240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94,
       252, 219, 203, 117, 35, 11, 32, 57, 177, 33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171,
       168, 68, 175, 74, 165, 71, 134, 139, 48, 27, 166, 77, 146, 158, 231, 83, 111, 229, 122, 60,
       211, 133, 230, 220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25, 63, 161, 1,
       216, 80, 73, 209, 76, 132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86,
       164, 100, 109, 198, 173, 186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118,
       126, 255, 82, 85, 212, 207, 206, 59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170,
       213, 119, 248, 152, 2, 44, 154, 163, 70, 221, 153, 101, 155, 167, 43, 172, 9, 129, 22, 39,
       253, 19, 98, 108, 110, 79, 113, 224, 232, 178, 185, 112, 104, 218, 246, 97, 228, 251, 34,
       242, 193, 238, 210, 144, 12, 191, 179, 162, 241, 81, 51, 145, 235, 249, 14, 239, 107, 49,
       192, 214, 31, 181, 199, 106, 157, 184, 84, 204, 176, 115, 121, 50, 45, 127, 4, 150, 254,
       138, 236, 205, 93, 222, 114, 67, 29, 24, 72, 243, 141, 128, 195, 78, 66, 215, 61, 156, 180]


# --- Ken Perlin's ImprovedNoise.java, transcribed literally --------------------------------
def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def _lerp(t, a, b):
    return a + t * (b - a)


def _grad(h, x, y, z):
    h = h & 15
    u = x if h < 8 else y
    v = y if h < 4 else (x if h == 12 or h == 14 else z)
    return (u if (h & 1) == 0 else -u) + (v if (h & 2) == 0 else -v)


def ken_noise(x, y, z, p=KEN + KEN):
    X, Y, Z = math.floor(x) & 255, math.floor(y) & 255, math.floor(z) & 255
    x -= math.floor(x)
    y -= math.floor(y)
    z -= math.floor(z)
    u, v, w = _fade(x), _fade(y), _fade(z)
    A = p[X] + Y
    AA, AB = p[A] + Z, p[A + 1] + Z
    B = p[X + 1] + Y
    BA, BB = p[B] + Z, p[B + 1] + Z
    return _lerp(w, _lerp(v, _lerp(u, _grad(p[AA], x, y, z), _grad(p[BA], x - 1, y, z)),
                          _lerp(u, _grad(p[AB], x, y - 1, z), _grad(p[BB], x - 1, y - 1, z))),
                 _lerp(v, _lerp(u, _grad(p[AA + 1], x, y, z - 1),
                                _grad(p[BA + 1], x - 1, y, z - 1)),
                       _lerp(u, _grad(p[AB + 1], x, y - 1, z - 1),
                             _grad(p[BB + 1], x - 1, y - 1, z - 1))))


# --- the documented generalisation: any seed's permutation, lattice period, 4-D ---------
class Oracle:
    def __init__(self, seed=0):
        perm = KEN if seed == 0 else [int(v) for v in
                                      np.random.Generator(np.random.PCG64(seed)).permutation(256)]
        self.p = perm + perm
        self.q = [0] * 256
        for i, v in enumerate(perm):
            self.q[v] = i
        self.t = [(perm[w] - perm[0]) & 255 for w in range(256)]

    @staticmethod
    def _cells(x, period):
        c = math.floor(x)
        c0, c1 = (c % period, (c + 1) % period) if period else (c, c + 1)
        return c0 & 255, c1 & 255, x - c

    def h3(self, X, Y, Z):
        p = self.p
        return p[p[p[X] + Y] + Z]

    def noise3(self, x, y, z, period=0):
        (x0, x1, fx), (y0, y1, fy), (z0, z1, fz) = (self._cells(c, period) for c in (x, y, z))
        n = {}
        for i, X in enumerate((x0, x1)):
            for j, Y in enumerate((y0, y1)):
                for k, Z in enumerate((z0, z1)):
                    n[i, j, k] = _grad(self.h3(X, Y, Z), fx - i, fy - j, fz - k)
        u, v, w = _fade(fx), _fade(fy), _fade(fz)
        return _lerp(w, _lerp(v, _lerp(u, n[0, 0, 0], n[1, 0, 0]),
                              _lerp(u, n[0, 1, 0], n[1, 1, 0])),
                     _lerp(v, _lerp(u, n[0, 0, 1], n[1, 0, 1]),
                           _lerp(u, n[0, 1, 1], n[1, 1, 1])))

    def noise4(self, x, y, z, t, period=0):
        cs = [self._cells(c, period) for c in (x, y, z, t)]
        fr = [c[2] for c in cs]
        slices = []
        for m, W in enumerate(cs[3][:2]):
            n = {}
            for i in range(2):
                for j in range(2):
                    for k in range(2):
                        h = self.h3(cs[0][i], cs[1][j], cs[2][k])
                        h4 = self.q[(self.p[h] + self.t[W]) & 255]
                        d = (fr[0] - i, fr[1] - j, fr[2] - k, fr[3] - m)
                        n[i, j, k] = _grad(h4, *d[:3]) + (d[3] if h4 & 16 == 0 else -d[3])
            u, v, w = _fade(fr[0]), _fade(fr[1]), _fade(fr[2])
            slices.append(_lerp(w, _lerp(v, _lerp(u, n[0, 0, 0], n[1, 0, 0]),
                                         _lerp(u, n[0, 1, 0], n[1, 1, 0])),
                                _lerp(v, _lerp(u, n[0, 0, 1], n[1, 0, 1]),
                                      _lerp(u, n[0, 1, 1], n[1, 1, 1]))))
        return _lerp(_fade(fr[3]), *slices)

    def fractal(self, pt, mode="fbm", octaves=6.0, lac=2.0, gain=0.5, period=0, fw=0.0,
                offset=1.0, feedback=2.0):
        na = (X_TOP - math.log2(fw)) / math.log2(lac) if fw > 0 else 99.0
        acc, prev, f, amp = 0.0, 1.0, 1.0, 1.0
        for o in range(math.ceil(octaves)):
            wu = min(1.0, octaves - o)
            per = max(1, round(period * f)) if period else 0
            q = [c * f + o * s for c, s in zip(pt[:3], OCTAVE_SHIFT, strict=True)]
            n = (self.noise4(*q, pt[3] * f, per) if len(pt) == 4 else self.noise3(*q, per))
            aa = fade_weight(na - o)
            if mode == "fbm":
                acc += amp * wu * aa * n
            elif mode == "turbulence":
                acc += amp * wu * (aa * abs(n) + (1 - aa) * ABS_MEAN3)
            else:
                weight = 1.0 if o == 0 else min(max(prev * feedback, 0.0), 1.0)
                mean = offset * offset - 2 * offset * ABS_MEAN3 + SQ_MEAN3
                s = weight * (aa * (offset - abs(n)) ** 2 + (1 - aa) * mean)
                acc += amp * wu * s
                prev = s
            f *= lac
            amp *= gain
        return acc


def fade_weight(t):
    """The documented octave weight: ``fade_of(X_TOP - t)`` sampled every _STEP octaves and
    interpolated linearly, 0 for t <= 0 and 1 for t >= WIDTH (texgraph/kernels/octave_fade)."""
    t = min(max(t, 0.0), WIDTH)
    grid = np.arange(int(WIDTH / _STEP) + 1) * _STEP
    table = fade_of(X_TOP - grid)
    table[0], table[-1] = 0.0, 1.0
    return float(np.interp(t, grid, table))


def test_fade_table_follows_its_closed_form():
    x = np.linspace(X_FULL - 1.0, X_TOP + 1.0, 2001)
    got = np.array([fade_weight(X_TOP - v) for v in x])
    assert np.abs(got - fade_of(x)).max() < 1e-3
    assert fade_weight(X_TOP - X_FULL) == 1.0 and fade_weight(0.0) == 0.0
    assert np.all(np.diff(got) <= 1e-12)  # less and less of an octave as f d grows


ORACLE = Oracle(0)


def points(n, lim, seed, lattice=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-lim, lim, (n, 3))
    if lattice:
        p[:lattice] = rng.integers(-6, 7, (lattice, 3))
        p[lattice:2 * lattice, 0] = np.round(p[lattice:2 * lattice, 0])
    return p


def test_reference_value():
    v = noise.perlin3(3.14, 42, 7)
    assert isinstance(v, np.float64)
    assert abs(v - 0.13691995878400012) < 1e-12
    assert ken_noise(3.14, 42, 7) == 0.13691995878400012  # the oracle itself


def test_perlin3_matches_ken_reference_incl_negative_and_lattice_points():
    p = points(200, 300.0, 1, lattice=30)
    ref = np.array([ken_noise(*q) for q in p])
    assert np.abs(noise.perlin3(p, precision="double") - ref).max() < 1e-12
    single = noise.perlin3(p[:, 0], p[:, 1], p[:, 2])
    assert single.dtype == np.float32
    assert np.abs(single - ref).max() < 2e-6
    assert np.all(noise.perlin3(p[:30], precision="double") == 0.0)  # zero on the lattice


def test_perlin2_is_the_z0_plane():
    p = points(150, 50.0, 2, lattice=10)
    ref = np.array([ken_noise(x, y, 0.0) for x, y, _ in p])
    assert np.abs(noise.perlin2(p[:, 0], p[:, 1], precision="double") - ref).max() < 1e-12
    assert np.abs(noise.perlin2(p[:, :2]) - ref).max() < 2e-6


@pytest.mark.parametrize("seed", [1, 12345, 2**31 - 1])
def test_other_seeds_use_their_own_permutation(seed):
    oracle = Oracle(seed)
    p = points(100, 100.0, seed % 97)
    ref = np.array([oracle.noise3(*q) for q in p])
    assert np.abs(noise.perlin3(p, seed=seed, precision="double") - ref).max() < 1e-12
    assert np.abs(noise.perlin3(p, seed=seed) - noise.perlin3(p)).max() > 0.1


def test_perlin4_matches_reference_and_w0_is_perlin3():
    p = points(120, 80.0, 3, lattice=10)
    t = np.random.default_rng(4).uniform(-50, 50, 120)
    t[:5] = np.arange(-2, 3)  # integer w lattice slices
    ref = np.array([ORACLE.noise4(*q, w) for q, w in zip(p, t, strict=True)])
    assert np.abs(noise.perlin4(p[:, 0], p[:, 1], p[:, 2], t, precision="double") - ref).max() \
        < 1e-12
    assert np.abs(noise.perlin4(np.column_stack([p, t])) - ref).max() < 2e-6
    for prec in ("single", "double"):
        assert np.array_equal(noise.perlin4(p[:, 0], p[:, 1], p[:, 2], 0.0, precision=prec),
                              noise.perlin3(p, precision=prec))


def test_perlin4_is_smooth_in_time():
    p = points(2000, 20.0, 5)
    t0 = np.random.default_rng(6).uniform(-10, 10, 2000)
    t0[:500] = np.round(t0[:500])  # straddle integer w, where a per-frame jump would show
    dt = 1e-3
    a, b, c = (noise.perlin4(p[:, 0], p[:, 1], p[:, 2], t0 + k * dt, precision="double")
               for k in (-1, 0, 1))
    assert np.abs(c - b).max() < 4.0 * dt  # |dn/dw| is bounded (Lipschitz)
    assert np.abs(a - 2 * b + c).max() < 40.0 * dt * dt  # and so is the second derivative
    assert np.abs(c - b).max() > 0.05 * dt  # but it does move


@pytest.mark.parametrize("kw", [dict(octaves=3.0), dict(octaves=4.5, lac=1.9, gain=0.6),
                                dict(octaves=2.25, lac=1.01), dict(octaves=1.7, lac=1.0)])
def test_fbm_matches_reference(kw):
    p = points(100, 40.0, 7)
    ref = np.array([ORACLE.fractal(q, "fbm", **kw) for q in p])
    got = noise.fbm3(p, octaves=kw["octaves"], lacunarity=kw.get("lac", 2.0),
                     gain=kw.get("gain", 0.5))
    assert np.isfinite(got).all()
    assert np.abs(got - ref).max() < 4e-6


def test_turbulence_and_ridged_match_reference():
    p = points(100, 40.0, 8)
    for mode, fn in (("turbulence", noise.turbulence3), ("ridged", noise.ridged3)):
        ref = np.array([ORACLE.fractal(q, mode, octaves=4.6) for q in p])
        assert np.abs(fn(p, octaves=4.6) - ref).max() < 4e-6
    ref = np.array([ORACLE.fractal(q, "ridged", octaves=3, offset=0.8, feedback=1.5, gain=0.7)
                    for q in p])
    assert np.abs(noise.ridged3(p, octaves=3, offset=0.8, feedback=1.5, gain=0.7)
                  - ref).max() < 4e-6
    assert (noise.turbulence3(p) >= 0).all() and (noise.ridged3(p) >= 0).all()


def test_fbm4_matches_reference_and_reduces_to_fbm3():
    p = points(60, 30.0, 9)
    t = np.random.default_rng(10).uniform(-20, 20, 60)
    ref = np.array([ORACLE.fractal((*q, w), "fbm", octaves=3.5) for q, w in zip(p, t, strict=True)])
    assert np.abs(noise.fbm4(p[:, 0], p[:, 1], p[:, 2], t, octaves=3.5) - ref).max() < 4e-6
    assert np.array_equal(noise.fbm4(p[:, 0], p[:, 1], p[:, 2], 0.0), noise.fbm3(p))
    for fn4 in (noise.turbulence4, noise.ridged4):
        assert np.isfinite(fn4(p[:, 0], p[:, 1], p[:, 2], t)).all()


def test_fractional_octaves_blend_the_last_one_and_zero_octaves_is_zero():
    p = points(300, 10.0, 11)
    f4, f5, f45 = (noise.fbm3(p, octaves=o, precision="double") for o in (4, 5, 4.5))
    assert np.abs(f45 - (f4 + 0.5 * (f5 - f4))).max() < 1e-12
    for fn in (noise.fbm3, noise.turbulence3, noise.ridged3):
        assert np.array_equal(fn(p, octaves=0), np.zeros(300, np.float32))
    assert np.isfinite(noise.fbm3(p, octaves=noise.MAX_OCTAVES)).all()
    assert noise.MAX_OCTAVES == 16
    with pytest.raises(ValueError):
        noise.fbm3(p, octaves=16.5)


@pytest.mark.parametrize("lim", [1e3, 1e5, 1e7])
def test_large_coordinates_are_finite_and_precise(lim):
    rng = np.random.default_rng(12)
    p = rng.uniform(-lim, lim, (2000, 3))
    t = rng.uniform(-1e6, 1e6, 2000)
    for fn, tol in ((noise.perlin3, 2e-6), (lambda q, **k: noise.fbm3(q, octaves=16, **k), 4e-6)):
        single, double = fn(p), fn(p, precision="double")
        assert np.isfinite(single).all()
        assert np.abs(single - double).max() < tol
    p4 = np.column_stack([p, t])
    s4, d4 = noise.perlin4(p4), noise.perlin4(p4, precision="double")
    assert np.isfinite(s4).all() and np.abs(s4 - d4).max() < 2e-6
    ref = np.array([ken_noise(*q) for q in p[:100]])  # the exact path against the oracle
    assert np.abs(noise.perlin3(p[:100], precision="double") - ref).max() < 1e-9
    ref = np.array([ORACLE.fractal(q, octaves=6) for q in p[:40]])
    assert np.abs(noise.fbm3(p[:40], octaves=6) - ref).max() < 4e-6


def test_non_finite_and_huge_input_gives_finite_output():
    bad = np.array([[np.nan, 0.3, 0.2], [np.inf, 0.1, 0.7], [-np.inf, 1e308, -1e308],
                    [1e300, 2.5, 0.5], [0.0, 0.3, 0.2]])
    for fn in (noise.perlin3, noise.fbm3, noise.turbulence3, noise.ridged3):
        for prec in ("single", "double"):
            out = fn(bad, precision=prec)
            assert np.isfinite(out).all()
            assert out[0] == out[4]  # NaN reads as 0
    assert np.isfinite(noise.fbm4(bad[:, 0], bad[:, 1], bad[:, 2], np.nan)).all()
    assert all(np.isfinite(a).all() for a in noise.cells3(bad))
    assert np.isfinite(noise.fbm3(bad, octaves=16, lacunarity=8.0)).all()


@pytest.mark.parametrize("period", [1, 3, 8, 300])
def test_period_tiles_on_every_axis(period):
    p = points(200, 2.0 * period, 13)
    base = noise.perlin3(p, period=period, precision="double")
    ref = np.array([ORACLE.noise3(*q, period) for q in p[:60]])
    assert np.abs(base[:60] - ref).max() < 1e-12
    for axis in range(3):
        for k in (1, -2):
            q = p.copy()
            q[:, axis] += k * period
            assert np.abs(noise.perlin3(q, period=period, precision="double") - base).max() < 1e-9
    if period != 1:
        assert np.abs(noise.perlin3(p) - noise.perlin3(p, period=period)).max() > 1e-3


def test_period_tiles_fractals_and_4d():
    p = points(200, 10.0, 14)
    q = p + np.array([4.0, -8.0, 12.0])
    for fn in (noise.fbm3, noise.turbulence3, noise.ridged3):
        a = fn(p, period=4, octaves=5, precision="double")
        b = fn(q, period=4, octaves=5, precision="double")
        assert np.abs(a - b).max() < 1e-9
    t = np.random.default_rng(15).uniform(0, 6, 200)
    a = noise.fbm4(p[:, 0], p[:, 1], p[:, 2], t, period=6, octaves=3, precision="double")
    b = noise.fbm4(p[:, 0] + 6, p[:, 1], p[:, 2], t + 6, period=6, octaves=3, precision="double")
    assert np.abs(a - b).max() < 1e-9


def test_band_limit_zero_footprint_is_full_and_large_drops_octaves():
    p = points(4000, 20.0, 16)
    full = noise.fbm3(p, octaves=6)
    assert np.array_equal(noise.fbm3(p, octaves=6, footprint=0.0), full)
    assert np.array_equal(noise.fbm3(p, octaves=6, footprint=np.zeros(4000)), full)
    # lacunarity 2: octave o (f = 2**o) weighs fade_weight(X_TOP - log2(f d)); fbm's faded
    # remainder is 0, so the sum is each octave (a difference of plain sums) times its weight
    octs = [noise.fbm3(p, octaves=k).astype(np.float64) for k in range(7)]
    for d in (2.0**-2, 2.0**-2.5, 2.0**-6, 0.3):
        want = sum(fade_weight(X_TOP - (o + math.log2(d))) * (octs[o + 1] - octs[o])
                   for o in range(6))
        assert np.abs(noise.fbm3(p, octaves=6, footprint=d) - want).max() < 2e-6, d
    # footprints below 2**(X_FULL - 5) leave the 6 octaves whole
    assert np.abs(noise.fbm3(p, octaves=6, footprint=2.0**(X_FULL - 5.5)) - octs[6]).max() \
        < 1e-6
    assert np.array_equal(noise.fbm3(p, footprint=1e3), np.zeros(4000, np.float32))
    ref = np.array([ORACLE.fractal(q, "turbulence", fw=0.03) for q in p[:60]])
    assert np.abs(noise.turbulence3(p[:60], footprint=0.03) - ref).max() < 4e-6


def test_band_limit_per_sample_footprints_match_scalar_calls():
    p = points(5000, 20.0, 17)
    choices = np.array([0.0, 2.0**-4, 0.3, 1e3, 0.013])
    fw = choices[np.random.default_rng(18).integers(0, 5, 5000)]
    for fn in (noise.fbm3, noise.turbulence3, noise.ridged3):
        mixed = fn(p, octaves=5.5, footprint=fw)
        for c in choices:
            sel = fw == c
            assert np.abs(mixed[sel] - fn(p[sel], octaves=5.5, footprint=c)).max() < 1e-6


def test_band_limited_turbulence_and_ridged_keep_their_mean():
    p = np.random.default_rng(19).uniform(-500, 500, (200_000, 3))
    # ridged replaces a faded octave's feedback weight by that of the mean signal: ~7% off
    for fn, tol in ((noise.turbulence3, 0.03), (noise.ridged3, 0.10)):
        full = fn(p, octaves=6).mean()
        limited = fn(p[:10], octaves=6, footprint=1e3)
        assert np.ptp(limited) == 0.0  # everything faded: a constant
        assert abs(limited[0] - full) < tol * full


def test_cells_match_reference():
    M = 0xFFFFFFFF

    def mix(h):
        h ^= h >> 16
        h = (h * 0x7FEB352D) & M
        h ^= h >> 15
        h = (h * 0x846CA68B) & M
        return h ^ (h >> 16)

    def ref(x, y, z, jitter, seed, period=0, reach=1):
        best = []
        base = [math.floor(c) for c in (x, y, z)]
        for d in np.ndindex(*(2 * reach + 1,) * 3):
            cell = [b + k - reach for b, k in zip(base, d, strict=True)]
            key = [c % period if period else c for c in cell]
            h = mix(((key[0] & M) * 0x8DA6B343 + (key[1] & M) * 0xD8163841
                     + (key[2] & M) * 0xCB1AB31F + seed * 0x9E3779B9) & M)
            r = [((h >> s) & 1023) / 1024 + 0.5 / 1024 for s in (0, 10, 20)]
            fp = [c + 0.5 + jitter * (ri - 0.5) for c, ri in zip(cell, r, strict=True)]
            best.append((math.dist(fp, (x, y, z)), h))
        best.sort()
        return best[0][0], best[1][0], (mix(best[0][1] ^ 0x5BD1E995) >> 8) / 2**24

    p = points(120, 30.0, 20)
    for jitter, seed, period in ((1.0, 0, 0), (0.5, 77, 0), (0.9, 3, 5)):
        r = np.array([ref(*q, jitter, seed, period) for q in p])
        f1, f2, cid = noise.cells3(p, jitter=jitter, seed=seed, period=period, precision="double")
        assert np.abs(f1 - r[:, 0]).max() < 1e-12 and np.abs(f2 - r[:, 1]).max() < 1e-12
        assert np.array_equal(cid, r[:, 2])
        s1, s2, sid = noise.cells3(p, jitter=jitter, seed=seed, period=period)
        assert s1.dtype == np.float32 and np.abs(s1 - r[:, 0]).max() < 1e-6
        assert np.array_equal(sid, r[:, 2].astype(np.float32))
    wide = np.array([ref(*q, 1.0, 0, reach=2) for q in p[:40]])  # F1 is exact with 27 cells
    assert np.abs(noise.cells3(p[:40], precision="double")[0] - wide[:, 0]).max() < 1e-12
    f1, f2, cid = noise.cells3(p)
    assert (f2 >= f1).all() and (cid >= 0).all() and (cid < 1).all()
    t1, t2, tid = noise.cells3(p + np.array([5.0, -10.0, 15.0]), period=5)
    assert np.abs(t1 - noise.cells3(p, period=5)[0]).max() < 1e-5
    assert np.array_equal(tid, noise.cells3(p, period=5)[2])
    big = np.random.default_rng(21).uniform(-1e7, 1e7, (30, 3))
    r = np.array([ref(*q, 1.0, 0) for q in big])
    assert np.abs(noise.cells3(big)[0] - r[:, 0]).max() < 1e-5


def test_shapes_dtypes_and_broadcasting():
    x = np.linspace(0, 3, 5)
    out = noise.perlin3(x[:, None], x[None, :], 0.5)
    assert out.shape == (5, 5) and out.dtype == np.float32
    assert noise.fbm3(np.zeros((2, 3, 3))).shape == (2, 3)
    assert noise.fbm4(np.zeros((4, 4))).shape == (4,)
    assert isinstance(noise.fbm3(0.1, 0.2, 0.3), np.float64)
    assert noise.perlin3(x, x, x, precision="double").dtype == np.float64
    assert noise.perlin3(0.5, 0.5, 0.5, precision="single").dtype == np.float32
    assert noise.cells3(x, x, x)[0].shape == (5,)
    with pytest.raises(ValueError):
        noise.perlin3(x, x)
    with pytest.raises(ValueError):
        noise.perlin3(x, x, x, seed=-1)
    with pytest.raises(ValueError):
        noise.fbm3(x, x, x, lacunarity=0.5)
    with pytest.raises(ValueError):
        noise.perlin3(np.zeros((3, 2)))


def test_concurrent_calls_match_sequential():
    rng = np.random.default_rng(22)
    inputs = [rng.uniform(-100, 100, (60_000, 3)) for _ in range(8)]
    expected = [noise.fbm3(p, octaves=5.5, seed=k) for k, p in enumerate(inputs)]
    got = [None] * 8

    def work(k):
        for _ in range(3):
            got[k] = noise.fbm3(inputs[k], octaves=5.5, seed=k)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for e, g in zip(expected, got, strict=True):
        assert np.array_equal(e, g)


def test_fractal_kernel_reads_rows_of_more_than_three_columns_alike():
    """The kernels take rows (N, >= 3): three columns are read as one flat slice, wider rows
    by row; both give the same bits, including a ragged last block and NaN coordinates."""
    from texgraph.kernels import gradient_noise as kn
    from texgraph.kernels.lowlevel import readonly

    rng = np.random.default_rng(5)
    n = 3 * kn.BLOCK + 17
    wide = rng.uniform(-40.0, 40.0, (n, 5))
    wide[9, 1] = np.nan
    xf = readonly(np.hstack([np.eye(3) * 1.7, np.full((3, 1), 0.3)]))
    outs = []
    for p in (np.ascontiguousarray(wide[:, :3]), wide):
        out = np.empty(n, np.float32)
        kn.fractal3(0, n, readonly(p), xf, readonly(np.zeros(1, np.float32)), kn.tables(0),
                    6.0, 2.0, 0.5, 1.0, 2.0, kn.TURBULENCE, 0, np.float32, out)
        outs.append(out)
    assert np.array_equal(outs[0].view(np.int32), outs[1].view(np.int32))
    assert np.isfinite(outs[0]).all()
