"""Image-texture nodes: ``image``, ``normal_map``, ``height_to_normal``.

``image`` samples a PNG/JPEG (texgraph.images.imageio) with MIP-mapped filtering. Its uv
transform is uv' = R(rotation) (scale_u * u, scale_v * v) + (offset_u, offset_v): scale
counts repeats over the uv square, rotation is counter-clockwise in degrees about uv (0, 0),
offset is in image units (after scaling). The context footprint goes through the same
linear part, so a tiled image is filtered for its tiled size.

Tangent space (for both normal nodes): +x along +u, +y along +v, +z out of the surface;
(0, 0, 1) is the unperturbed normal.

``source`` is a ``file`` param (texgraph.core.spec): the service confines it to data: URIs and its
texture folder, and the node's ``cache_token`` puts the file's identity in the cache key.
``height_to_normal`` declares ``height`` a differential input whose step is its ``step``.

Failures name their field: an image that cannot be loaded is ``params.source``, a height
field of the wrong shape ``inputs.height`` (``errors.FieldError``).
"""

from __future__ import annotations

import numpy as np

from texgraph.core.errors import FieldError
from texgraph.core.spec import InputSpec, NodeSpec, OutputSpec, ParamSpec, register
from texgraph.images.imageio import ImageError, file_identity, load_image, resolve_path
from texgraph.kernels import pointwise as kpw
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.kernels.parallel import run
from texgraph.kernels.sample import FILTERS, WRAPS, sample

F32 = np.float32


def _uv_matrix(params) -> np.ndarray:
    a = np.radians(params["rotation"])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return rot * np.array([params["scale_u"], params["scale_v"]])[None, :]


def _image(ctx, inputs, params):
    source = params["source"]
    if not source:
        raise FieldError("params.source", "the image node needs a 'source': a "
                         "data:image/png;base64,... URI or a path relative to the graph's folder")
    try:
        img = load_image(source, params["colorspace"])
    except ImageError as e:  # a bad, missing or refused file: the source's fault
        raise FieldError("params.source", str(e)) from e
    uv = ctx.uv if inputs.get("uv") is None else np.asarray(inputs["uv"], np.float64)[:, :2]
    m = _uv_matrix(params)
    uvt = uv @ m.T + np.array([params["offset_u"], params["offset_v"]])
    dx = ctx.duv_dx.astype(np.float64) @ m.T
    dy = ctx.duv_dy.astype(np.float64) @ m.T
    border = (*params["default_color"], params["default_alpha"])
    rgba = sample(img, uvt, dx, dy, params["filter"], params["wrap"], border=border)
    return {"color": np.ascontiguousarray(rgba[:, :3]), "alpha": rgba[:, 3].copy(),
            "r": rgba[:, 0].copy(), "g": rgba[:, 1].copy(), "b": rgba[:, 2].copy(),
            "a": rgba[:, 3].copy()}


def _file_token(params):
    """A file source's ``imageio.file_identity`` (the one load_image's cache uses) joins the
    cache key, so overwriting or replacing the file invalidates cached results (data: URIs
    are covered by the param itself)."""
    source = params["source"]
    if not source or source.startswith("data:"):
        return None
    try:
        return list(file_identity(resolve_path(source)))
    except (OSError, ValueError):
        return None  # evaluation reports the problem


register(NodeSpec(
    type="image",
    doc="An image texture (PNG or JPEG) sampled with MIP-mapped filtering. `source` is "
        "required: a data:image/png;base64,... URI or a path relative to the graph's folder. "
        "Use colorspace `srgb` for colour maps and `linear` for data maps (normals, roughness, "
        "masks, heights). uv (0, 0) is the image's lower-left corner.",
    category="texture",
    inputs=(InputSpec(name="uv", socket="vector", default=None,
                      doc="texture coordinates (x, y used); unconnected: the context uv. The "
                          "context footprint is used for filtering either way"),),
    outputs=(OutputSpec(name="color", socket="color", doc="RGB, linear"),
             OutputSpec(name="alpha", socket="float", doc="alpha (1 when the image has none)"),
             OutputSpec(name="r", socket="float", doc="red channel (packed maps)"),
             OutputSpec(name="g", socket="float", doc="green channel"),
             OutputSpec(name="b", socket="float", doc="blue channel"),
             OutputSpec(name="a", socket="float", doc="alpha channel")),
    params=(
        ParamSpec(name="source", kind="file", default="",
                  doc="data: URI or path relative to the graph folder (required)"),
        ParamSpec(name="colorspace", kind="enum", default="srgb",
                  doc="how the file's RGB is decoded: srgb (colour) or linear (data); alpha "
                      "is always linear", choices=("srgb", "linear")),
        ParamSpec(name="filter", kind="enum", default="trilinear",
                  doc="nearest, bilinear (no MIP maps), trilinear (MIP-mapped) or anisotropic "
                      "(several trilinear probes along the footprint)", choices=tuple(FILTERS)),
        ParamSpec(name="wrap", kind="enum", default="repeat",
                  doc="outside [0, 1]: repeat, clamp to the edge, mirror, or clip (use the "
                      "default colour)", choices=tuple(WRAPS)),
        ParamSpec(name="scale_u", kind="float", default=1.0, doc="repeats of the image along u",
                  min=-1e4, max=1e4, soft_max=16.0),
        ParamSpec(name="scale_v", kind="float", default=1.0, doc="repeats of the image along v",
                  min=-1e4, max=1e4, soft_max=16.0),
        ParamSpec(name="rotation", kind="float", default=0.0,
                  doc="counter-clockwise rotation of the scaled uv", min=-360000.0,
                  max=360000.0, unit="degrees", advanced=True),
        ParamSpec(name="offset_u", kind="float", default=0.0,
                  doc="shift along u after scale and rotation", min=-1e6, max=1e6,
                  soft_max=1.0, unit="image widths"),
        ParamSpec(name="offset_v", kind="float", default=0.0,
                  doc="shift along v after scale and rotation", min=-1e6, max=1e6,
                  soft_max=1.0, unit="image heights"),
        # the border value is read only where clip leaves [0, 1] (or for a non-finite uv,
        # which the validated params and the engine's +-1e30 input clamp never produce)
        ParamSpec(name="default_color", kind="color", default=(0.0, 0.0, 0.0),
                  doc="colour outside [0, 1] with wrap clip", min=0.0, max=1e30, soft_max=1.0,
                  active_if=(("wrap", "==", "clip"),), advanced=True),
        ParamSpec(name="default_alpha", kind="float", default=0.0,
                  doc="alpha outside [0, 1] with wrap clip", min=0.0, max=1.0,
                  active_if=(("wrap", "==", "clip"),), advanced=True)),
    fn=_image, cache_token=_file_token, uses_uv="uv"))


def _normalize(n: np.ndarray) -> np.ndarray:
    """Unit rows of n (N, 3); non-finite components read as 0, (0, 0, 1) when degenerate."""
    n = np.ascontiguousarray(n, np.float64)
    out = np.empty_like(n)
    run(kpw.normalize3, n.shape[0], ro(n), out)
    return out


def _normal_map(ctx, inputs, params):
    n = 2.0 * np.asarray(inputs["in"], np.float64) - 1.0
    if params["convention"] == "directx":
        n[:, 1] = -n[:, 1]
    n[:, :2] *= params["strength"]
    return {"normal": _normalize(n)}


register(NodeSpec(
    type="normal_map",
    doc="Decode a tangent-space normal map: n = 2 c - 1 from colour c, x and y scaled by "
        "`strength`, renormalised. Load the image with colorspace `linear`. DirectX maps store "
        "green = -y.",
    category="texture",
    inputs=(InputSpec(name="in", socket="color", default=(0.5, 0.5, 1.0),
                      doc="encoded normal (N + 1) / 2, linear"),),
    outputs=(OutputSpec(name="normal", socket="vector",
                        doc="unit tangent-space normal ((0, 0, 1) when degenerate)"),),
    params=(
        ParamSpec(name="strength", kind="float", default=1.0,
                  doc="scale of the x and y components (0 = flat)", min=0.0, max=100.0,
                  soft_max=4.0),
        ParamSpec(name="convention", kind="enum", default="opengl",
                  doc="green channel: opengl (+y up) or directx (+y down)",
                  choices=("opengl", "directx"), active_if=(("strength", "!=", 0.0),))),
    fn=_normal_map))


def _height_to_normal(ctx, inputs, params):
    h = np.ascontiguousarray(inputs["height"], np.float32)
    n = ctx.n
    if h.shape != (3 * n,):
        raise FieldError("inputs.height", f"expected the stacked (3N,) height, got {h.shape}")
    step = float(params["step"])
    s = np.array([step]) if step > 0 else ctx.differential_step(step)
    out = np.empty((n, 3))
    run(kpw.height_normal, n, ro(h), ro(s), float(params["strength"]), out)
    return {"normal": out}


register(NodeSpec(
    type="height_to_normal",
    doc="Tangent-space normal of a height field by forward differences: slope = strength * "
        "dh/duv (height units per uv unit; strength 1 means heights are in uv units), normal = "
        "normalize(-dh/du, -dh/dv, 1).",
    category="texture",
    inputs=(InputSpec(name="height", socket="float", default=0.0,
                      doc="height field (evaluated at the sample and at +step in u, v)"),),
    outputs=(OutputSpec(name="normal", socket="vector", doc="unit tangent-space normal"),),
    params=(
        ParamSpec(name="strength", kind="float", default=1.0, doc="multiplies the slope",
                  min=-100.0, max=100.0, soft_max=10.0),
        ParamSpec(name="step", kind="float", default=0.0,
                  doc="difference step in uv; 0 = the sample footprint", min=0.0, max=1.0,
                  soft_max=0.05, unit="uv", active_if=(("strength", "!=", 0.0),))),
    fn=_height_to_normal, differential_inputs=("height",), differential_step="step"))
