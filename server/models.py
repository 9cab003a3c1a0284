"""Request and response models (they make the OpenAPI schema at /docs).

Request bodies are parsed by the service itself (texgraph.core.graph.parse_json refuses NaN,
Infinity and duplicate keys) and then validated with these models. ``graph`` and ``scene``
stay plain dicts here: texgraph.core.graph.validate and texgraph.renderer.load_scene check them and
give messages that name the node and field; the OpenAPI schema still shows their full
structure (components ``TexGraph`` and ``Scene``).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, WithJsonSchema

from texgraph.core.channels import CHANNELS

ChannelName = Literal[tuple(CHANNELS)]  # type: ignore[valid-type]
Side = Annotated[int, Field(ge=1, le=16384, description="pixels (the server's max_side and "
                                                        "max_pixels limits apply)")]
Time = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False, description="seconds")]
# {"x-component": name} is replaced by a $ref to that component when the OpenAPI document is
# built (server.main), since pydantic only follows refs to the models it generated itself.
GraphBody = Annotated[dict[str, Any], WithJsonSchema({
    "allOf": [{"x-component": "TexGraph"}], "description": "a texgraph/1 graph"})]
SceneBody = Annotated[dict[str, Any] | None, WithJsonSchema({
    "anyOf": [{"x-component": "Scene"}, {"type": "null"}],
    "description": "preview scene; null: the default sphere"})]


class _Request(BaseModel):
    # strict: no coercion (false is not 0, "8" is not 8), as the published schema says
    model_config = ConfigDict(extra="forbid", strict=True)


class BakeRequest(_Request):
    """Bake channels of a graph over a width x height uv grid."""

    graph: GraphBody
    width: Side = 256
    height: Side = 256
    time: Time = 0.0
    channels: Annotated[list[ChannelName], Field(max_length=len(CHANNELS))] | None = Field(
        None, description="channels to bake; null: those the graph sets")
    node: Annotated[str, Field(max_length=200, pattern=r"^[^\W\d][\w\-]{0,63}(\.\w+)?$")] \
        | None = Field(None, description="bake this node output ('id' = its first output, "
                       "or 'id.output') instead of channels, e.g. for an editor's node "
                       "thumbnails; answered under the key 'id.output'; not with channels")
    format: Literal["json", "png", "npy"] = Field(
        "json", description="json: every channel as base64 PNG; png / npy: exactly one "
                            "channel as an image/png or a float32 .npy body")


class RenderRequest(_Request):
    """Render a Phong / Blinn-Phong preview of a graph."""

    graph: GraphBody
    scene: SceneBody = None
    width: Side = 256
    height: Side = 256
    time: Time = 0.0
    format: Literal["png", "json"] = Field("png", description="png: the image; json: base64 "
                                                              "PNG plus stats")
    coarse: Annotated[int, Field(ge=1, le=8)] = Field(
        1, description="progressive preview: 1 = the full pass (an ordinary render); f = "
                       "2..8 = a coarse pass, ceil(width / f) x ceil(height / f) points with "
                       "the same framing and coarse-pixel footprints; stats.pass says which")
    upsample: bool = Field(
        True, description="coarse passes: true = answered upsampled (bilinear) as a width x "
                          "height image; false = answered as the coarse grid itself, "
                          "ceil(width / f) x ceil(height / f) pixels, for the client to scale "
                          "up by f (stats.coarse_grid, stats.coarse_offset place it; much "
                          "cheaper to encode). No effect on the full pass")


class ExportRequest(_Request):
    """Export a graph as glTF 2.0, MaterialX or a texture set (docs/export.md)."""

    graph: GraphBody
    format: Literal["glb", "gltf", "mtlx", "textures"] = Field(
        "glb", description="glb: the .glb body; gltf / mtlx / textures: a zip of the files")
    size: Side = 1024
    time: Time = 0.0
    geometry: Literal["sphere", "plane", "cube", "torus"] = Field(
        "sphere", description="the glTF mesh (the preview scene's shapes)")
    normal: Literal["opengl", "directx"] = Field(
        "opengl", description="texture sets: the normal map's green axis")
    flavour: Literal["baked", "procedural"] = Field(
        "baked", description="MaterialX: baked textures, or a nodegraph where nodes map")
    tileable: bool | None = Field(None, description="null: detected from the graph")


class ProblemModel(BaseModel):
    node: str | None = Field(description="node id, or null")
    field: str | None = Field(description="param / input / request field path, or null")
    message: str
    text: str = Field(description="node, field and message on one line")


class ErrorResponse(BaseModel):
    error: str
    problems: list[ProblemModel]


class ChannelImage(BaseModel):
    png: str = Field(description="base64 PNG (no data: prefix)")
    encoding: str = Field(description="srgb, linear or (N+1)/2")
    bits: int
    offset: float | None = Field(None, description="value = offset + pixel * scale")
    scale: float | None = None


_WARNINGS = ("the graph's warnings: set params or inputs that have no effect (their "
             "active_if does not hold), naming node and field; the text is also in "
             "stats.warnings")


class BakeResponse(BaseModel):
    width: int
    height: int
    time: float
    channels: dict[str, ChannelImage]
    stats: dict[str, Any]
    warnings: list[ProblemModel] = Field(description=_WARNINGS)


class RenderResponse(BaseModel):
    width: int
    height: int
    time: float
    image: str = Field(description="base64 8-bit sRGB RGBA PNG")
    stats: dict[str, Any]
    warnings: list[ProblemModel] = Field(description=_WARNINGS)


class ExampleInfo(BaseModel):
    name: str
    title: str
    description: str = ""


class ExampleList(BaseModel):
    examples: list[ExampleInfo]


class NodeList(BaseModel):
    nodes: list[dict[str, Any]] = Field(description="NodeSpec.describe() of every node type")
    channels: list[dict[str, Any]] = Field(description="material channels")


class PluginLoaded(BaseModel):
    name: str = Field(description="entry point name (group texgraph.nodes)")
    module: str = Field(description="the module the entry point names")
    distribution: str = Field(description="the distribution declaring it: name version")
    nodes: list[str] = Field(description="the node types it registered")


class PluginFailed(BaseModel):
    name: str = Field(description="entry point name (group texgraph.nodes)")
    module: str = Field(description="the module the entry point names")
    distribution: str = Field(description="the distribution declaring it: name version")
    error: str = Field(description="why it failed to load, or was withdrawn")


class Plugins(BaseModel):
    enabled: bool = Field(description="false when TEXGRAPH_PLUGINS=0 disables loading")
    loaded: list[PluginLoaded]
    failed: list[PluginFailed] = Field(description="plugins that failed to import, clashed "
                                                   "or declared what the service cannot "
                                                   "honour; their node types are absent")


class Editor(BaseModel):
    canvas_library: str = Field(description="the node-canvas library the web editor loads "
                                            "from /node_modules/: name and installed version "
                                            "(the name alone when it is not installed)")
    installed: bool = Field(description="the web folder's node_modules holds it (`make run` "
                                        "or `npm ci` in web/ installs it)")
    message: str | None = Field(None, description="when not installed: how to install it")


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    warm: bool = Field(description="the background kernel warm-up has finished")
    textures: bool = Field(description="texture file names resolve (a texture folder or a "
                                       "workspace is configured)")
    workspace: bool = Field(False, description="a workspace is configured: /api/files, "
                                               "/api/assets and /api/thumbnails answer")
    busy: int = Field(description="bakes/renders running or queued")
    cache: dict[str, int]
    limits: dict[str, int | float]
    plugins: Plugins = Field(description="node-type plugins (docs/plugins.md)")
    editor: Editor = Field(description="the web editor's canvas library (docs/editor.md)")


class MeshInfo(BaseModel):
    """A mesh the service can render: uploaded (POST /api/meshes) or bundled."""

    id: str = Field(description="'sha256:<hex>' of the uploaded bytes, or 'bundled:<name>'")
    source: str = Field(description="what to put in a scene's geometry: {'type': 'mesh', "
                                    "'source': this} (the same as id)")
    name: str = Field(description="the file name (uploaded: the filename query param, if any)")
    format: Literal["obj", "glb", "gltf", "ply"]
    bytes: int = Field(description="size of the file")
    triangles: int
    vertices: int = Field(description="after splitting at uv / normal / tangent seams")
    has_uv: bool
    has_normals: bool = Field(description="false: flat shading (face normals)")
    tangents: Literal["file", "mikktspace", "none"] = Field(
        description="file: the file's; mikktspace: generated from the uv; none: no uv")
    bounds: list[list[float]] = Field(description="[lowest corner, highest corner] of the "
                                                  "bounding box, in the file's units")
    radius: float = Field(description="the farthest vertex from the box centre, file units "
                                      "(the scene's normalize divides by it)")
    warnings: list[str] = Field(description="the loader's repairs (dropped degenerate "
                                            "triangles, replaced normals...)")
    cached: bool = Field(False, description="uploads: these bytes were already stored (not "
                                            "parsed again)")


class FileInfo(BaseModel):
    path: str = Field(description="relative to the workspace, / separated")
    size: int = Field(description="bytes")
    modified: float = Field(description="modification time, seconds since the epoch")
    etag: str = Field(description="its version (the ETag GET answers)")


class FileList(BaseModel):
    root: str = Field(description="the workspace folder")
    files: list[FileInfo] = Field(description="its *.json graph files, by path")


class AssetInfo(FileInfo):
    path: str = Field(description="relative to the workspace's assets/ folder")
    name: str = Field(description="what graphs and scenes call it: assets/<path>")
    kind: Literal["texture", "mesh"]


class AssetList(BaseModel):
    files: list[AssetInfo] = Field(description="the uploaded textures and meshes, by path")


class AssetSaved(BaseModel):
    path: str
    name: str = Field(description="what graphs and scenes call it: assets/<path>")
    kind: Literal["texture", "mesh"]
    etag: str
    created: bool
    mesh: MeshInfo | None = Field(None, description="meshes: the parsed mesh (its id is a "
                                                    "scene source too)")


class MeshList(BaseModel):
    bundled: list[MeshInfo] = Field(description="the meshes shipped with texgraph")
    uploaded: list[MeshInfo] = Field(description="uploads still in the store, newest first")
