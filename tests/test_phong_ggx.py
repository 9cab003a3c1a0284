"""The Blinn-Phong -> GGX roughness mapping of the glTF export (issue 14, bench/phong_ggx.py).

With r = (2 / (n + 2))^(1/4) (texgraph.export.pbr.roughness_from_shininess) and the glTF
alpha = r^2, compare GGX's NDF D(h) = alpha^2 / (pi ((N.H)^2 (alpha^2 - 1) + 1)^2) with the
normalised Blinn-Phong NDF (n + 2) / (2 pi) cos^n(theta_h):

* the peaks D(0) are equal exactly: 1 / (pi alpha^2) = (n + 2) / (2 pi);
* the widths are not: the GGX NDF's half width at half maximum (in theta_h) is 0.826 (n = 4)
  down to 0.773 (n = 1000) of Blinn-Phong's, tending to sqrt((sqrt 2 - 1) / ln 2) = 0.7730;
* the curvature of ln D at theta_h = 0 is -2n for GGX against -n for Blinn-Phong (the mapping
  n = 2 / alpha^2 - 2 matches Beckmann's NDF, whose curvature is -(n - 2)).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from texgraph.export.pbr import roughness_from_shininess

NS = np.arange(4, 1001, dtype=np.float64)
LIMIT = math.sqrt((math.sqrt(2.0) - 1.0) / math.log(2.0))


def d_ggx(theta, a2):
    c = np.cos(theta)
    return a2 / (np.pi * (c * c * (a2 - 1.0) + 1.0) ** 2)


def d_blinn(theta, n):
    return (n + 2.0) / (2.0 * np.pi) * np.cos(theta) ** n


def d_beckmann(theta, a2):
    c = np.cos(theta)
    return np.exp(-np.tan(theta) ** 2 / a2) / (np.pi * a2 * c ** 4)


def alpha2(n):
    return roughness_from_shininess(n) ** 4           # alpha = r^2, alpha^2 = r^4


def test_peaks_are_equal():
    a2 = alpha2(NS)
    np.testing.assert_allclose(alpha2(NS), 2.0 / (NS + 2.0), rtol=1e-13)
    np.testing.assert_allclose(d_ggx(0.0, a2), d_blinn(0.0, NS), rtol=1e-12, atol=0)
    np.testing.assert_allclose(d_beckmann(0.0, a2), d_blinn(0.0, NS), rtol=1e-12, atol=0)


def _hwhm(f):
    return brentq(lambda t: f(t) - 0.5 * f(0.0), 0.0, math.pi / 2 - 1e-9, xtol=1e-14)


def test_half_widths_differ_by_the_measured_factor():
    ratios = []
    for n in NS[::7].tolist() + [1000.0]:
        a2 = float(alpha2(n))
        tg, tb = _hwhm(lambda t, a2=a2: d_ggx(t, a2)), _hwhm(lambda t, n=n: d_blinn(t, n))
        # the measured widths agree with the closed forms
        assert tg == pytest.approx(math.asin(math.sqrt((math.sqrt(2) - 1) * a2 / (1 - a2))),
                                   rel=1e-10)
        assert tb == pytest.approx(math.acos(0.5 ** (1.0 / n)), rel=1e-10)
        ratios.append(tg / tb)
    ratios = np.array(ratios)
    assert ratios[0] == pytest.approx(0.8262, abs=1e-4)          # n = 4
    assert np.all(np.diff(ratios) < 0)                           # narrowing towards the limit
    assert np.all((ratios > LIMIT) & (ratios < 0.827))           # tolerance: 0.773 .. 0.827
    assert ratios[-1] == pytest.approx(LIMIT, abs=5e-4)          # n = 1000: 0.7732


def test_curvature_at_the_peak():
    h = 1e-4
    for n in (4.0, 32.0, 1000.0):
        a2 = float(alpha2(n))

        def curv(f):
            return -(np.log(f(h)) - 2 * np.log(f(0.0)) + np.log(f(-h))) / h ** 2

        bp = curv(lambda t, n=n: d_blinn(t, n))
        assert bp == pytest.approx(n, rel=1e-5)
        assert curv(lambda t, a2=a2: d_ggx(t, a2)) == pytest.approx(2.0 * n, rel=1e-5)
        assert curv(lambda t, a2=a2: d_beckmann(t, a2)) == pytest.approx(n - 2.0, rel=1e-5)
