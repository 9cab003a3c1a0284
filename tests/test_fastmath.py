"""texgraph.kernels.fastmath against NumPy's libm (float64): the documented error bounds,
exact cases and the edge handling (NaN, infinities, clamps)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from texgraph.kernels import fastmath as fm


def _vectorised(fn):
    @njit(error_model="numpy")
    def apply(x, out):
        for i in range(x.shape[0]):
            out[i] = fn(x[i])
    return lambda x: (lambda a, o: (apply(a, o), o)[1])(np.asarray(x, np.float64).ravel(),
                                                        np.empty(np.size(x)))


sin, sin_coarse = _vectorised(fm.sin), _vectorised(fm.sin_coarse)
cos = _vectorised(fm.cos)
log2 = _vectorised(fm.log2)
exp2_coarse = _vectorised(fm.exp2_coarse)


@njit(error_model="numpy")
def _sinc2(a, b, out):
    for i in range(a.shape[0]):
        out[i] = fm.sinc2(a[i], b[i])


def sinc(x):
    """sinc2(x, 0): exactly sin(x) / x as the filter computes it (the 0 factor is 1 / 1)."""
    x = np.asarray(x, np.float64).ravel()
    out = np.empty_like(x)
    _sinc2(x, np.zeros_like(x), out)
    return out


RNG = np.random.default_rng(11)


def _over_the_range():
    """Arguments over sin's and cos's range: small, large, near the limit, the multiples of
    pi / 2 (where the reduction switches), signed zeros, subnormals and the limits."""
    return np.concatenate([RNG.uniform(-10, 10, 200_000), RNG.uniform(-1e4, 1e4, 100_000),
                           RNG.uniform(-fm.SIN_LIMIT, fm.SIN_LIMIT, 100_000),
                           np.arange(-2000, 2001) * (np.pi / 2),
                           [0.0, -0.0, 5e-324, 1e-300, fm.SIN_LIMIT, -fm.SIN_LIMIT]])


def test_sin_is_within_1e15_of_libm_over_its_range():
    x = _over_the_range()
    assert np.abs(sin(x) - np.sin(x)).max() <= 1e-15
    assert sin([0.0])[0] == 0.0 and sin([1e-300])[0] == 1e-300  # exact where sin x = x


def test_cos_is_within_1e15_of_libm_over_its_range():
    x = _over_the_range()
    assert np.abs(cos(x) - np.cos(x)).max() <= 1e-15
    assert cos([0.0])[0] == 1.0 and cos([1e-300])[0] == 1.0
    assert np.isnan(cos([np.nan])[0])


def test_coarse_sine_and_exp_meet_their_filter_bounds():
    x = RNG.uniform(-1e3, 1e3, 200_000)
    assert np.abs(sin_coarse(x) - np.sin(x)).max() <= 4e-6
    z = RNG.uniform(-1000, 1000, 200_000)
    assert np.abs(exp2_coarse(z) / np.exp2(z) - 1.0).max() <= 2e-7


def test_log2_is_within_1e12_and_exact_at_powers_of_two():
    y = np.concatenate([np.exp(RNG.uniform(-700, 700, 300_000)), RNG.uniform(0.5, 2.0, 100_000),
                        [np.nextafter(1.0, 2.0), np.nextafter(1.0, 0.0), 1.4142135623730951,
                         np.finfo(np.float64).max, np.finfo(np.float64).tiny]])
    assert np.abs(log2(y) - np.log2(y)).max() <= 1e-12
    k = np.arange(-1022, 1024, dtype=np.float64)
    assert (log2(np.exp2(k)) == k).all()
    assert log2([5e-324])[0] == -1022.0  # subnormals read as the smallest normal number


def test_exp2_coarse_is_within_2e7_relative_exact_at_integers_and_clamps():
    z = np.concatenate([RNG.uniform(-1000, 1000, 300_000), RNG.uniform(-1, 1, 100_000)])
    assert np.abs(exp2_coarse(z) / np.exp2(z) - 1.0).max() <= 2e-7
    k = np.arange(-1000, 1001, dtype=np.float64)
    assert (exp2_coarse(k) == np.exp2(k)).all()
    got = exp2_coarse([2000.0, np.inf, -np.inf, np.nan, -5000.0])
    assert got.tolist() == [2.0 ** 1000, 2.0 ** 1000, 2.0 ** -1000, 2.0 ** -1000, 2.0 ** -1000]
    assert np.isfinite(got).all()


def test_sinc_edges_and_the_one_division_product():
    x = np.concatenate([RNG.uniform(0, 50, 100_000), [1e-5, 1e-4, 3e-4]])
    ref = np.sin(x) / x
    assert np.abs(sinc(x) - ref).max() <= 5e-6
    assert sinc([0.0, np.nan, np.inf, 1e30, 2.0 * fm.SIN_LIMIT]).tolist() == [1.0, 0.0, 0.0,
                                                                              0.0, 0.0]
    a, b = RNG.uniform(0, 20, 10_000), RNG.uniform(0, 20, 10_000)
    a[:3], b[:3] = 0.0, [0.0, np.inf, 1e-6]
    out = np.empty_like(a)
    _sinc2(a, b, out)
    assert np.abs(out - sinc(a) * sinc(b)).max() <= 1e-15
    assert out[0] == 1.0 and out[1] == 0.0


@pytest.mark.parametrize("x", [math.pi, 2 * math.pi, 1e8 * math.pi])
def test_sin_at_multiples_of_pi_matches_libm(x):
    assert abs(sin([x])[0] - math.sin(x)) <= 1e-15 * max(1.0, x / 1e8)
