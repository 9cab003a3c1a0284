"""Blend nodes: ``blend`` (one layer over a base) and ``layers`` (an image-editor layer stack).

Both use ``texgraph.kernels.blend``: the W3C Compositing and Blending Level 1 blend functions
plus add/subtract, result = base + opacity * mask * (B(base, layer) - base). See that module
for how colours outside [0, 1] are treated.
"""

from __future__ import annotations

import numpy as np

from texgraph.kernels.blend import BLEND_MODES, UNBOUNDED_MODES, blend, blend_into
from texgraph.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register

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
        InputSpec("base", "color", [0.0, 0.0, 0.0], "The backdrop colour (Cb)."),
        InputSpec("layer", "color", [1.0, 1.0, 1.0], "The colour blended on top (Cs)."),
        InputSpec("mask", "float", 1.0,
                  "Per-sample coverage of the layer, clamped to [0, 1]; 0 leaves the base."),
    ),
    outputs=(OutputSpec("color", "color", "The blended colour (linear RGB)."),),
    params=(
        # opacity 0 returns the base bit-exactly (kernels/blend.py), whatever the mode
        ParamSpec("mode", "enum", "normal", _MODE_PARAM_DOC, choices=BLEND_MODES,
                  active_if=(("opacity", ">", 0.0),)),
        ParamSpec("opacity", "float", 1.0,
                  "Layer opacity: 0 keeps the base, 1 applies the blend fully.",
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
    inputs=(InputSpec("base", "color", [0.0, 0.0, 0.0], "The bottom of the stack."),),
    outputs=(OutputSpec("color", "color", "The flattened stack (linear RGB)."),),
    params=(
        ParamSpec(
            "layers", "stack", [],
            "The layers, bottom first. Each entry is an object with 'input' (a link such as "
            "\"moss\" or \"node.output\", or an RGB literal [r, g, b]), 'mode' (a blend mode, "
            "default \"normal\"), 'opacity' (0..1, default 1) and optional 'mask' (a link to a "
            "float output or a number in 0..1, default 1). Example: "
            "\"params\": {\"layers\": [{\"input\": \"moss\", \"mode\": \"multiply\", "
            "\"opacity\": 0.8, \"mask\": \"moss_mask\"}, {\"input\": [0.2, 0.1, 0.05], "
            "\"mode\": \"overlay\"}]}. " + _MODES_DOC,
        ),
    ),
    fn=_layers_fn,
))
