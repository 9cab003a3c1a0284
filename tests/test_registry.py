"""Walk every registered node: each evaluates at 16 x 16 to finite arrays of the declared
shape and dtype, and every declaration is complete (docs, defaults inside ranges)."""

import numpy as np
import pytest

import texgraph
from texgraph.core.context import grid_context
from texgraph.core.engine import Engine
from texgraph.core.spec import REGISTRY
from texgraph.core.values import check_param


def _png_data_uri():
    from texgraph.images import imageio

    img = np.linspace(0, 1, 4 * 4 * 3, dtype=np.float32).reshape(4, 4, 3)
    return imageio.encode_data_uri(img)


# Params a node cannot do without (everything else uses its declared default).
REQUIRED = {"image": lambda: {"source": _png_data_uri()}}

DTYPES = {"float": (np.float32, 1), "color": (np.float32, 2), "vector": (np.float64, 2)}


def public_nodes():
    return sorted(t for t in REGISTRY if not t.startswith("_"))


def test_registry_has_the_issue_nodes():
    expected = {"perlin", "fbm", "turbulence", "ridged", "cells", "wood", "marble", "checker",
                "gradient", "bricks", "constant", "uv", "position", "time", "math", "clamp",
                "remap", "invert", "mix", "color_ramp", "combine", "separate", "transform",
                "domain_warp", "blend", "layers", "image", "normal_map", "height_to_normal"}
    assert expected <= set(REGISTRY), sorted(expected - set(REGISTRY))


@pytest.mark.parametrize("node_type", public_nodes())
def test_declaration_is_complete(node_type):
    spec = REGISTRY[node_type]
    assert spec.doc and spec.category
    for p in spec.params:
        assert p.doc, f"{node_type}.{p.name} has no doc"
        check_param(p, p.default)  # the default is valid for its own declaration
    for s in spec.inputs + spec.outputs:
        assert s.doc, f"{node_type}.{s.name} has no doc"


@pytest.mark.parametrize("node_type", public_nodes())
def test_every_node_evaluates_finite_with_declared_shapes(node_type):
    spec = REGISTRY[node_type]
    params = REQUIRED.get(node_type, dict)()
    g = texgraph.load({"texgraph": 1, "nodes": {"n": {"type": node_type, "params": params}}})
    for t in (0.0, 1.5):
        ctx = grid_context(16, 16, time=t)
        out, _ = Engine().evaluate_node(g, "n", ctx)
        assert set(out) == {o.name for o in spec.outputs}
        for o in spec.outputs:
            arr = out[o.name]
            dtype, ndim = DTYPES[o.socket]
            assert arr.dtype == dtype and arr.ndim == ndim and arr.shape[0] == 256
            assert np.isfinite(arr).all(), f"{node_type}.{o.name} not finite"
