"""`texgraph warmup`: every cached numba kernel is reached by a job derived from the
declarations, no job fails, and what the examples need at other sizes, scenes and times
compiles nothing new once the warm-up has run."""

import json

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


def test_every_cached_kernel_is_reached_and_no_job_fails(report):
    kernels = warmup.cached_kernels()
    assert len(kernels) >= 40  # the walk really finds the kernel modules
    assert report.failures == []
    assert report.unreached == set(), sorted(report.unreached)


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
