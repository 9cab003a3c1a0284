"""Blend nodes: ``blend`` (one layer over a base) and ``layers`` (an image-editor layer stack).

Both use ``texgraph.kernels.blend``: the W3C Compositing and Blending Level 1 blend functions
plus add/subtract, result = base + opacity * mask * (B(base, layer) - base). See that module
for how colours outside [0, 1] are treated.

The ``layers`` param is a ``stack`` whose entry fields ``LAYER_ENTRY`` declares (``input``
and ``mask`` hold links or literals, ``mode`` and ``opacity`` are constants); the node's
``expand`` hook, ``expand_layers``, validates the entries and turns entry k's links into
the inputs ``layers[k].input`` (colour) and ``layers[k].mask`` (float).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from texgraph.core.errors import Problem
from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register
from texgraph.core.values import describe, finite_number, suggest
from texgraph.kernels.blend import BLEND_MODES, UNBOUNDED_MODES, blend, blend_into

_MODES_DOC = (
    "Blend modes (W3C Compositing and Blending Level 1, B(Cb = base, Cs = layer)): "
    + ", ".join(BLEND_MODES) + ". add = Cb + Cs, subtract = Cb - Cs. "
    + ", ".join(UNBOUNDED_MODES) + " use values as they are (emission above 1 stays above 1); "
    "the other modes evaluate their [0, 1] formulas on inputs clamped to [0, 1]."
)

_MODE_PARAM_DOC = "How the layer combines with the base. " + _MODES_DOC


def _blend_fn(ctx, inputs, params):
    return {"color": blend(inputs["base"], inputs["layer"], inputs["mask"], params["mode"],
                           params["opacity"])}


LAYER_ENTRY = (
    InputSpec(name="input", socket="color", default=None,
              doc="the layer: a link (\"moss\", \"node.output\") or an RGB literal "
                  "(required)"),
    InputSpec(name="mask", socket="float", default=1.0,
              doc="per-sample coverage: a link to a float output or a number in 0..1"),
    ParamSpec(name="mode", kind="enum", default="normal", doc="the blend mode",
              choices=BLEND_MODES),
    ParamSpec(name="opacity", kind="float", default=1.0, doc="layer opacity", min=0.0, max=1.0),
)
_FIELDS = tuple(f.name for f in LAYER_ENTRY)
_INPUTS = tuple(f for f in LAYER_ENTRY if isinstance(f, InputSpec))
_MODE, _OPACITY = (f for f in LAYER_ENTRY if isinstance(f, ParamSpec))


def expand_layers(node_id: str, params: dict[str, Any],
                  resolve: Callable[[Any, str, str], Any], problems: list[Problem]
                  ) -> tuple[dict[str, Any], dict[str, tuple[Any, str]]]:
    """The ``layers`` node's ``expand`` hook (texgraph.core.spec.NodeSpec): each entry checked
    against ``LAYER_ENTRY`` (problems name ``params.layers[k].<field>``); returns the params
    with each entry reduced to its constants ``{mode, opacity}`` and the references
    ``{"layers[k].input": (ref, "color"), "layers[k].mask": (ref, "float")}``."""
    entries = params.get("layers")
    if not isinstance(entries, list):  # refused by the param check already
        return params, {}
    layers, refs = [], {}
    for k, entry in enumerate(entries):
        where = f"params.layers[{k}]"
        if not isinstance(entry, dict):
            problems.append(Problem(node_id, where, f"expected an object, got {describe(entry)}"))
            continue
        for key in entry:
            if key not in _FIELDS:
                problems.append(Problem(node_id, f"{where}.{key}", "unknown layer field"
                                        + suggest(key, _FIELDS)))
        for f in _INPUTS:
            if f.name not in entry and f.default is None:
                problems.append(Problem(node_id, f"{where}.{f.name}",
                                        f"missing: each layer needs an {f.name}"))
                continue
            r = resolve(entry.get(f.name, f.default), f.socket, f"{where}.{f.name}")
            if r is not None:
                refs[f"layers[{k}].{f.name}"] = (r, f.socket)
        mode = entry.get(_MODE.name, _MODE.default)
        if mode not in _MODE.choices:
            problems.append(Problem(node_id, f"{where}.{_MODE.name}", f"unknown blend mode "
                                    f"{describe(mode)}{suggest(str(mode), _MODE.choices)}"))
        op = entry.get(_OPACITY.name, _OPACITY.default)
        try:
            op = finite_number(op)
            if not _OPACITY.min <= op <= _OPACITY.max:
                raise ValueError(f"{op:g} is outside [{_OPACITY.min:g}, {_OPACITY.max:g}]")
        except ValueError as e:
            problems.append(Problem(node_id, f"{where}.{_OPACITY.name}", str(e)))
        layers.append({_MODE.name: mode, _OPACITY.name: op})
    return dict(params, layers=layers), refs


def _layers_fn(ctx, inputs, params):
    # One accumulator blended in place, bottom layer first: O(N) memory for any stack depth.
    acc = np.array(inputs["base"], dtype=np.float32, order="C", copy=True)
    for i, entry in enumerate(params["layers"]):
        key = f"layers[{i}].input"
        if key not in inputs:
            raise KeyError(f"layers: missing resolved input {key!r}")
        blend_into(acc, inputs[key], inputs.get(f"layers[{i}].mask"), entry["mode"],
                   entry["opacity"])
    return {"color": acc}


register(NodeSpec(
    type="blend",
    doc="Blend a layer colour over a base colour: base + opacity * mask * "
        "(B(base, layer) - base), with B the chosen blend mode. " + _MODES_DOC,
    category="composite",
    inputs=(
        InputSpec(name="base", socket="color", default=[0.0, 0.0, 0.0],
                  doc="The backdrop colour (Cb)."),
        InputSpec(name="layer", socket="color", default=[1.0, 1.0, 1.0],
                  doc="The colour blended on top (Cs)."),
        InputSpec(name="mask", socket="float", default=1.0,
                  doc="Per-sample coverage of the layer, clamped to [0, 1]; 0 leaves the base."),
    ),
    outputs=(OutputSpec(name="color", socket="color", doc="The blended colour (linear RGB)."),),
    params=(
        # opacity 0 returns the base bit-exactly (kernels/blend.py), whatever the mode
        ParamSpec(name="mode", kind="enum", default="normal", doc=_MODE_PARAM_DOC,
                  choices=BLEND_MODES, active_if=(("opacity", ">", 0.0),)),
        ParamSpec(name="opacity", kind="float", default=1.0,
                  doc="Layer opacity: 0 keeps the base, 1 applies the blend fully.",
                  min=0.0, max=1.0),
    ),
    fn=_blend_fn,
))

register(NodeSpec(
    type="layers",
    doc="An image-editor layer stack: starting from the base, each entry of the 'layers' "
        "param is blended on top in order (first entry = bottom layer), exactly as a chain "
        "of blend nodes would. " + _MODES_DOC,
    category="composite",
    inputs=(InputSpec(name="base", socket="color", default=[0.0, 0.0, 0.0],
                      doc="The bottom of the stack."),),
    outputs=(OutputSpec(name="color", socket="color",
                        doc="The flattened stack (linear RGB)."),),
    params=(
        ParamSpec(
            name="layers", kind="stack", default=[], entry=LAYER_ENTRY,
            doc="The layers, bottom first. Each entry is an object with 'input' (a link such as "
            "\"moss\" or \"node.output\", or an RGB literal [r, g, b]), 'mode' (a blend mode, "
            "default \"normal\"), 'opacity' (0..1, default 1) and optional 'mask' (a link to a "
            "float output or a number in 0..1, default 1). Example: "
            "\"params\": {\"layers\": [{\"input\": \"moss\", \"mode\": \"multiply\", "
            "\"opacity\": 0.8, \"mask\": \"moss_mask\"}, {\"input\": [0.2, 0.1, 0.05], "
            "\"mode\": \"overlay\"}]}. " + _MODES_DOC,
        ),
    ),
    fn=_layers_fn,
    expand=expand_layers,
))
