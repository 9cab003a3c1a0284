"""`texgraph warmup`: every cached numba kernel is reached by a default job derived from the
declarations, or is declared lazy and reached by a `--all` job; no job fails; lazy kernels
compile on first use and give the same images; what the examples need at other sizes, scenes
and times compiles nothing new once the warm-up has run."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from texgraph import api, warmup
from texgraph.cli import main
from texgraph.core.engine import Engine
from texgraph.core.spec import REGISTRY
from texgraph.resources import example_graphs

pytestmark = pytest.mark.xdist_group("warmup")  # one process compiles what is missing


@pytest.fixture(scope="module")
def report():
    return warmup.warm_up(1)


@pytest.fixture(scope="module")
def report_all(report):
    return warmup.warm_up(1, everything=True)


def test_every_cached_kernel_is_reached_and_no_job_fails(report, report_all):
    kernels = warmup.cached_kernels()
    assert len(kernels) >= 40  # the walk really finds the kernel modules
    assert report.failures == [] and report_all.failures == []
    # the default warm-up reaches every kernel but the declared lazy ones, --all every one
    assert report.unreached == set(), sorted(report.unreached)
    assert report_all.unreached == set(), sorted(report_all.unreached)
    assert report_all.jobs > report.jobs == len(warmup.all_jobs())


def test_cache_coverage_is_full_after_the_warm_up(report):
    # (0.0 on a fresh cache: tests/test_compile_claims.py, the service's helper)
    assert warmup.cache_coverage() == 1.0


def test_lazy_declaration_names_real_kernels_and_only_mesh_jobs_are_left_out():
    lazy = warmup.lazy_kernels()
    for module in warmup.LAZY_MODULES:  # a stale entry (module renamed, kernels moved) fails
        assert any(n.startswith(module + ".") for n in lazy), module
    assert lazy < set(warmup.cached_kernels())
    assert "kernels.gradient_noise.fractal" not in lazy
    everything, default = warmup.all_jobs(True), warmup.all_jobs()
    left_out = [j.label for j in everything if j not in default]
    assert left_out and all(lab.startswith("render mesh") for lab in left_out), left_out
    assert not any(warmup.lazy(j) for j in default)


def test_schedule_is_a_permutation_fbm_render_and_mesh_first_and_spreads_node_types():
    jobs = warmup.all_jobs(True)
    order = warmup.schedule(jobs)
    assert sorted(j.label for j in order) == sorted(j.label for j in jobs)
    assert order[0].label == "fbm defaults" and order[1].label.startswith("render ")
    assert warmup.lazy(order[2]) and not warmup.lazy(order[1])
    # then the first round takes one job of every group: no two of the same node type
    groups = {warmup._group(j) for j in jobs}
    first = [warmup._group(j) for j in order[3:3 + len(groups)]]
    assert len(set(first)) == len(groups)
    # without the lazy jobs (the default warm-up) the round starts after two
    order = warmup.schedule(warmup.all_jobs())
    groups = {warmup._group(j) for j in warmup.all_jobs()}
    assert "lazy" not in groups and not any(warmup.lazy(j) for j in order)
    assert len({warmup._group(j) for j in order[2:2 + len(groups)]}) == len(groups)


_LAZY_CHILD = """
import json, sys
import numpy as np
from texgraph import api, warmup
renders = [api.render(api.load(j.graph), j.scene, 16, 12, 0.0, "linear",
                      supersample=j.supersample)
           for j in warmup.all_jobs(True) if warmup.lazy(j)]
np.save(sys.argv[1], np.stack(renders))
ks = warmup.cached_kernels()
print(json.dumps(sorted(n for n in warmup.lazy_kernels()
                        if sum(ks[n].stats.cache_misses.values()))))
"""


def test_lazy_kernels_compile_on_first_use_and_render_the_same(report_all, tmp_path):
    """A cache holding everything but the lazy kernels (what the default warm-up leaves):
    the mesh renders compile them in a fresh process, and the images equal the ones from
    the kernels the full warm-up compiled (held to references in test_render_mesh*.py)."""
    from texgraph.kernels.compile_cache import cache_dir

    cache = tmp_path / "cache"
    shutil.copytree(cache_dir(), cache)
    kernels = warmup.cached_kernels()
    for name in warmup.lazy_kernels():
        c = kernels[name]._cache
        stem = c._cache_file._index_name.removesuffix(".nbi")
        folder = cache / os.path.relpath(c._cache_path, cache_dir())
        for f in folder.glob(stem + ".*"):
            f.unlink()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    out = tmp_path / "renders.npy"
    p = subprocess.run([sys.executable, "-c", _LAZY_CHILD, str(out)], env=env,
                       capture_output=True, text=True, timeout=900,
                       cwd=Path(__file__).resolve().parent.parent)
    assert p.returncode == 0, p.stderr[-3000:]
    compiled = set(json.loads(p.stdout.strip().splitlines()[-1]))
    assert {"kernels.bvh.cast_bvh", "kernels.tangents.weld_kernel"} <= compiled, compiled
    here = np.stack([api.render(api.load(j.graph), j.scene, 16, 12, 0.0, "linear",
                                supersample=j.supersample)
                     for j in warmup.all_jobs(True) if warmup.lazy(j)])
    there = np.load(out)
    assert np.isfinite(here).all() and here[..., 3].max() > 0.5  # the mesh is on screen
    np.testing.assert_array_equal(there, here)


def test_jobs_cover_every_node_type_and_choice():
    labels = [j.label for j in warmup.node_jobs()]
    for spec in REGISTRY.values():
        assert f"{spec.type} defaults" in " ".join(labels)
        for p in spec.params:
            for choice in p.choices:
                if choice != p.default:
                    assert any(lab.startswith(f"{spec.type} {p.name}={choice}")
                               for lab in labels), (spec.type, p.name, choice)
    assert any(lab.startswith("perlin dims=4d") and lab.endswith("animated") for lab in labels)


def _signatures() -> dict[str, int]:
    return {name: len(d.signatures) for name, d in warmup.cached_kernels().items()}


def test_examples_compile_nothing_new_after_the_warm_up(report):
    before = _signatures()
    engine = Engine(cache_bytes=32 << 20)
    scenes = [None, {"geometry": "plane"}, {"geometry": "torus", "model": "phong"}]
    for data in example_graphs().values():
        g = api.load(data)
        api.bake(g, 33, 17, 0.5, engine=engine)
        api.bake(g, 9, 9, supersample=2, engine=engine)
        for scene in scenes:
            api.render(g, scene, 40, 24, 0.25, "srgb8", engine=engine)
    grown = {k: (before[k], n) for k, n in _signatures().items() if n > before.get(k, 0)}
    assert grown == {}, f"kernels compiled after the warm-up: {grown}"


def test_cli_warmup_json_summary(capsys):
    assert main(["warmup", "--jobs", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and summary["unreached"] == [] and summary["failures"] == []
    assert summary["jobs"] == len(warmup.all_jobs()) and summary["cache_dir"]
    assert summary["everything"] is False
    assert main(["warmup", "--jobs", "1", "--all", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and summary["unreached"] == [] and summary["everything"] is True
    assert summary["jobs"] == len(warmup.all_jobs(True))
