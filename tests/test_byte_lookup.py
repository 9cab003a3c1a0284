"""The 64-lane byte-table lookup (lowlevel.blut) and the noise kernels built on it, on both of
its code paths: vpermi2b where numba's target has AVX-512 VBMI, dword gathers elsewhere.

The in-process path is whatever this CPU has; the noise is also run in subprocesses whose
numba target drops features (``NUMBA_CPU_FEATURES``): none, ``-avx512vbmi`` (AVX-512F dword
gathers), every AVX-512 feature (AVX2 gathers), and AVX2 as well (scalar, the reference).
Every path must equal NumPy's indexing, and the noise must be the same bits on each (the
lookup is exact; the float code does not change with it).
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from texgraph.kernels import gradient_noise as kn
from texgraph.kernels.lowlevel import LANES, _target_has, blut, gfield8

HAS_VBMI = _target_has("avx512vbmi")


@njit(cache=False)
def _lookups(tab, t0, a, b, s):
    pair = np.empty(a.size, np.uint8)
    one = np.empty(a.size, np.uint8)
    for k in range(0, a.size, LANES):
        blut(tab, t0, a, b, pair, k)
        blut(tab, t0, a, s, one, k)
    inplace = a.copy()
    for k in range(0, a.size, LANES):
        blut(tab, t0, inplace, inplace, inplace, k)
    return pair, one, inplace


@njit(cache=False)
def _fields(c):
    r = np.empty((c.size, 4), np.float32)
    for i in range(c.size):
        r[i, 0] = gfield8(c[i], 0, np.float32)
        r[i, 1] = gfield8(c[i], 1, np.float32)
        r[i, 2] = gfield8(c[i], 2, np.float32)
        r[i, 3] = gfield8(c[i], 3, np.float32)
    return r


def _byte_cases():
    rng = np.random.default_rng(7)
    tab = rng.integers(0, 256, 1024 + 3).astype(np.uint8)
    a = rng.integers(0, 256, 4 * LANES).astype(np.uint8)
    a[:4] = (0, 127, 128, 255)  # the index's top bit selects the upper half of the table
    b = rng.integers(0, 256, 4 * LANES).astype(np.uint8)
    b[:4] = (255, 1, 127, 255)  # sums that wrap past 255
    return tab, a, b


@pytest.mark.parametrize("t0", [0, 256, 768])
def test_blut_is_numpy_indexing_mod_256(t0):
    tab, a, b = _byte_cases()
    pair, one, inplace = _lookups(tab, t0, a, b, 200)
    wide = a.astype(np.int64)
    np.testing.assert_array_equal(pair, tab[t0 + ((wide + b) & 255)])
    np.testing.assert_array_equal(one, tab[t0 + ((wide + 200) & 255)])
    np.testing.assert_array_equal(inplace, tab[t0 + ((2 * wide) & 255)])


def test_gfield8_decodes_every_byte():
    c = np.arange(256, dtype=np.uint8)
    want = np.stack([(c.astype(np.int64) >> (6 - 2 * k)) & 3 for k in range(4)], axis=1)
    np.testing.assert_array_equal(_fields(c), np.where(want >= 2, want - 4, want))


def test_tables_hold_the_documented_layout():
    t = kn.tables(0).astype(np.int64)
    perm = t[kn.T_PERM:kn.T_PERM + 256]
    assert perm[:3].tolist() == [151, 160, 137] and sorted(perm) == list(range(256))
    assert t[kn.T_SLICE] == 0  # T[0] = 0: the w = 0 slice is the 3-D noise
    # the 3-D code of entry i is the gradient of p[i] & 15 (Perlin's grad(): h = 0 is (1, 1, 0))
    i = int(np.flatnonzero((perm & 15) == 0)[0])
    assert t[kn.T_CODE3 + i] == (1 << 6) | (1 << 4)


_SCRIPT = """
import json, sys
import numpy as np
from texgraph.kernels import gradient_noise as kn
from texgraph.kernels.lowlevel import _target_has
rng = np.random.default_rng(3)
p = rng.uniform(-300.0, 300.0, (3000, 3))
p[:8] = np.floor(p[:8])  # lattice points
w = rng.uniform(-40.0, 40.0, 3000)
xf = np.eye(3, 4)
out = {"vbmi": _target_has("avx512vbmi")}
for seed in (0, 5):
    tab = kn.tables(seed)
    for mode, period in ((kn.FBM, 0), (kn.TURBULENCE, 0), (kn.RIDGED, 0), (kn.FBM, 7)):
        r3 = np.empty(len(p), np.float32)
        kn.fractal3(0, len(p), p, xf, np.zeros(1, np.float32), tab, 5.5, 2.0, 0.5, 1.0, 1.0,
                    mode, period, np.float32, r3)
        r4 = np.empty(len(p), np.float32)
        kn.fractal4(0, len(p), p, w, xf, np.zeros(1, np.float32), tab, 3.0, 2.0, 0.5, 1.0,
                    1.0, mode, period, np.float32, r4)
        out[f"{seed}-{mode}-{period}"] = [r3.view(np.uint32).tolist(), r4.view(np.uint32).tolist()]
json.dump(out, sys.stdout)
"""


def _run(features: str | None, cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env.pop("NUMBA_CPU_FEATURES", None)
    if features is not None:
        env["NUMBA_CPU_FEATURES"] = features
    r = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True,
                       text=True, timeout=600, check=True)
    return json.loads(r.stdout)


def _features(drop) -> str:
    import llvmlite.binding as ll

    flags = ll.get_host_cpu_features().flatten().split(",")
    return ",".join("-" + f[1:] if drop(f[1:]) else f for f in flags)


# The paths by the numba target features dropped: none (this CPU's own), VBMI (AVX-512F dword
# gathers where the CPU has AVX-512), every AVX-512 feature (AVX2 gathers). The reference drops
# AVX2 as well: scalar lookups, which every CPU has, so every path is compared on every CPU (on
# one without VBMI, "host" and "avx512f" are the same path, compared all the same).
PATHS = {"host": lambda f: False, "avx512f": lambda f: f == "avx512vbmi",
         "avx2": lambda f: f.startswith("avx512")}


def _scalar(f: str) -> bool:
    return f.startswith("avx512") or f == "avx2"


@pytest.fixture(scope="module")
def scalar_bits(tmp_path_factory):
    return _run(_features(_scalar), str(tmp_path_factory.mktemp("scalar")))


@pytest.mark.parametrize("path", sorted(PATHS))
def test_noise_is_the_same_bits_on_every_lookup_path(path, scalar_bits, tmp_path):
    got, ref = _run(_features(PATHS[path]), str(tmp_path)), dict(scalar_bits)
    assert got.pop("vbmi") is (HAS_VBMI and path == "host") and ref.pop("vbmi") is False
    assert got.keys() == ref.keys() and len(got) == 8
    for key in got:
        for a, b in zip(got[key], ref[key], strict=True):
            np.testing.assert_array_equal(np.array(a, np.uint32), np.array(b, np.uint32),
                                          err_msg=key)
