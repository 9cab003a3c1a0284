"""Scene description for the preview renderer: pydantic v2 models and JSON loading.

Conventions
-----------
* World space is right-handed, y up; the default camera sits on +z and looks along -z.
* Colours and intensities are linear RGB triples (a single number means grey).
* Angles are degrees. ``rotation`` = (rx, ry, rz): the object is turned about z, then y, then
  x (world = Rx @ Ry @ Rz @ object). Rotations are rigid, so object-space and world-space
  lengths agree (bump gradients and footprints rely on that).
* ``exposure`` is in EV stops (pixel values are multiplied by 2**exposure).

Every model forbids unknown keys and non-finite numbers; :func:`load_scene` turns a pydantic
error into a :class:`SceneError` whose lines name the offending field, e.g.
``scene.lights[1].intensity[0]: Input should be greater than or equal to 0``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal, Self, get_args

from pydantic import BeforeValidator, Field, PrivateAttr, Strict, ValidationError, model_validator

from texgraph.core.channels import MAX_SHININESS
from texgraph.renderer._base import MAX_LIGHTS, RGB, RGB01, NonNeg, Unit, Vec3, _Model, _nonzero
from texgraph.renderer.lights import Ambient, Directional, Light

# --------------------------------------------------------------------------- geometry

class CellOverride(_Model):
    """Channel values forced on one sphere of a ``sphere_grid`` (unset = the graph's value)."""

    diffuse: RGB01 | None = None
    specular: RGB01 | None = None
    ambient: RGB01 | None = None
    emission: RGB | None = None
    shininess: Annotated[float, Strict(), Field(ge=0.0, le=MAX_SHININESS)] | None = None
    opacity: Unit | None = None
    reflectivity: Unit | None = None


class Sphere(_Model):
    """Unit sphere at the origin, lat-long uv (u = 0.5 faces +z, v = 1 at the +y pole)."""

    type: Literal["sphere"] = "sphere"
    rotation: Vec3 = (0.0, 0.0, 0.0)


class Plane(_Model):
    """The square [-1, 1]^2 at z = 0 facing +z; uv = ((x + 1) / 2, (y + 1) / 2). Two-sided."""

    type: Literal["plane"] = "plane"
    rotation: Vec3 = (0.0, 0.0, 0.0)


class Cube(_Model):
    """The cube [-1, 1]^3, each face mapped to the whole [0, 1]^2 uv square."""

    type: Literal["cube"] = "cube"
    rotation: Vec3 = (25.0, -35.0, 0.0)


class Torus(_Model):
    """Torus around the object y axis: ``major_radius`` to the tube centre, ``minor_radius``
    of the tube. u runs around the y axis (u = 0.5 at +z), v around the tube (v = 0.5 outside)."""

    type: Literal["torus"] = "torus"
    major_radius: Annotated[float, Strict(), Field(gt=0.0, le=100.0)] = 1.0
    minor_radius: Annotated[float, Strict(), Field(gt=0.0, le=100.0)] = 0.4
    rotation: Vec3 = (50.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _radii(self) -> Torus:
        if self.minor_radius >= self.major_radius:
            raise ValueError("minor_radius must be smaller than major_radius")
        return self


class SphereGrid(_Model):
    """``rows`` x ``cols`` unit spheres in the z = 0 plane, ``spacing`` apart (row 0 at the top).
    Every sphere has the same object-space p and uv as ``sphere``; ``cells[r][c]`` overrides
    channels of one sphere (for parameter sweeps)."""

    type: Literal["sphere_grid"] = "sphere_grid"
    rows: Annotated[int, Strict(), Field(ge=1, le=32)] = 4
    cols: Annotated[int, Strict(), Field(ge=1, le=32)] = 4
    spacing: Annotated[float, Strict(), Field(ge=2.0, le=100.0)] = 2.4
    cells: list[list[CellOverride]] | None = None
    rotation: Vec3 = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _shape(self) -> SphereGrid:
        if self.cells is not None:
            if len(self.cells) != self.rows or any(len(r) != self.cols for r in self.cells):
                raise ValueError(f"cells must be a {self.rows} x {self.cols} list of lists")
        return self


class Mesh(_Model):
    """A triangle mesh loaded from ``source`` (OBJ, glTF 2.0 .glb / .gltf or PLY; a path
    relative to the scene file's folder / the asset root, or a data: URI) by
    ``texgraph.renderer.mesh.load_mesh``. ``uv_set``: the glTF TEXCOORD_n to use; ``normalize``
    centres the mesh and scales it into the unit sphere (else the file's units); ``name``: the
    glTF mesh (default the first). uv and tangents come from the file (tangents generated with
    MikkTSpace when missing). ``uv_projection``: ``auto`` uses the file's uv, and a spherical
    projection when it has none; ``spherical`` / ``box`` project uv from the position
    whatever the file has (meshpass module doc); see docs/scene.md, "Meshes"."""

    type: Literal["mesh"] = "mesh"
    source: Annotated[str, Strict(), Field(min_length=1)]
    uv_set: Annotated[int, Strict(), Field(ge=0, le=1024)] = 0
    normalize: Annotated[bool, Strict()] = True
    name: Annotated[str, Strict(), Field(min_length=1)] | None = None
    rotation: Vec3 = (0.0, 0.0, 0.0)
    uv_projection: Literal["auto", "spherical", "box"] = "auto"
    _mesh: Any = PrivateAttr(default=None)  # a MeshData given directly (meshpass.with_mesh)
    _base_dir: str | None = PrivateAttr(default=None)  # the scene file's folder

    def __repr_args__(self):  # a data: URI source can be megabytes long
        for k, v in super().__repr_args__():
            yield k, (v[:60] + "...") if k == "source" and len(v) > 64 else v


def _geometry_tag(v: Any) -> Any:
    return {"type": v} if isinstance(v, str) else v


Geometry = Annotated[Sphere | Plane | Cube | Torus | SphereGrid | Mesh,
                     Field(discriminator="type"), BeforeValidator(_geometry_tag)]


# --------------------------------------------------------------------------- camera

class Camera(_Model):
    """Pinhole (``perspective``, vertical ``fov`` degrees) or ``orthographic`` (``extent`` =
    half width, half height of the view in world units). Unset ``position``/``extent`` frame the
    geometry: the camera sits on +z looking at ``target``; an orthographic plane view is exactly
    [-1, 1]^2 whatever the aspect ratio, other objects keep square pixels."""

    projection: Literal["perspective", "orthographic"] = "perspective"
    position: Vec3 | None = None
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: Annotated[float, Strict(), Field(gt=0.5, lt=170.0)] = 30.0
    extent: tuple[Annotated[float, Strict(), Field(gt=0.0, le=1e6)],
                  Annotated[float, Strict(), Field(gt=0.0, le=1e6)]] | None = None

    @model_validator(mode="after")
    def _check(self) -> Camera:
        _nonzero(self.up, "up")
        return self


# --------------------------------------------------------------------------- environment

class _EnvBase(_Model):
    intensity: NonNeg = 1.0
    rotation: Annotated[float, Strict(), Field(ge=-3600.0, le=3600.0)] = 0.0  # degrees about +y


class _ImageEnv(_EnvBase):
    """An environment read from ``image`` or given as an array (``from_array``)."""

    type: str  # each subclass's tag (declared here so it stays before ``image``)
    image: str | None = None
    colorspace: Literal["srgb", "linear"] = "srgb"
    _array: Any = PrivateAttr(default=None)

    @classmethod
    def from_array(cls, array, **kw) -> Self:
        """From an (H, W, 3|4) linear float array laid out as ``image`` (Python API only)."""
        env = cls(**kw)
        env._array = array
        return env


class LatLong(_ImageEnv):
    """Equirectangular panorama: column centre (u = 0.5) looks along -z, +x to the right,
    row 0 is straight up (+y). ``image`` is an imageio source (a data: URI, or a path relative
    to the scene file's folder / the current image root)."""

    type: Literal["latlong"] = "latlong"


class CubeMap(_ImageEnv):
    """A cube cross image (4:3 horizontal or 3:4 vertical, faces as seen from inside; the
    layout of texgraph.images.envmap, see docs/scene.md)."""

    type: Literal["cubemap"] = "cubemap"


class Sky(_EnvBase):
    """Built-in procedural sky: zenith/horizon/ground gradient plus a sun disc."""

    type: Literal["sky"] = "sky"
    zenith: RGB = (0.12, 0.3, 0.75)
    horizon: RGB = (0.75, 0.82, 0.9)
    ground: RGB = (0.18, 0.16, 0.14)
    sun_direction: Vec3 = (0.4, 0.7, 0.6)  # towards the sun
    sun_color: RGB = (30.0, 28.0, 24.0)
    sun_size: Annotated[float, Strict(), Field(ge=0.0, le=45.0)] = 2.0

    @model_validator(mode="after")
    def _check(self) -> Sky:
        _nonzero(self.sun_direction, "sun_direction")
        return self


Environment = Annotated[LatLong | CubeMap | Sky, Field(discriminator="type")]


# --------------------------------------------------------------------------- scene

DEFAULT_BACKGROUND = (0.05, 0.05, 0.05)


def _default_lights() -> list:
    return [Ambient(), Directional()]


class Scene(_Model):
    """A preview scene. ``background`` (if set) is drawn behind the object; otherwise the
    environment (if any), otherwise DEFAULT_BACKGROUND. ``bump_strength`` scales the height
    channel; ``bump_step`` is the uv step of its differentials (0 = the pixel footprint)."""

    geometry: Geometry = Field(default_factory=Sphere)
    camera: Camera = Field(default_factory=Camera)
    model: Literal["phong", "blinn-phong"] = "blinn-phong"
    lights: Annotated[list[Light], Field(max_length=MAX_LIGHTS)] = Field(
        default_factory=_default_lights)
    background: RGB | None = None
    environment: Environment | None = None
    exposure: Annotated[float, Strict(), Field(ge=-60.0, le=60.0)] = 0.0
    tonemap: Literal["none", "reinhard", "aces-fitted"] = "none"
    bump_strength: Annotated[float, Strict(), Field(ge=-1e3, le=1e3)] = 1.0
    bump_step: Annotated[float, Strict(), Field(ge=0.0, le=0.25)] = 0.0
    _base_dir: str | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _one_ambient(self) -> Scene:
        if sum(isinstance(light, Ambient) for light in self.lights) > 1:
            raise ValueError("lights: at most one ambient light (it stays outside the sum)")
        return self

    @property
    def base_dir(self) -> str | None:
        return self._base_dir

    def image_sources(self) -> list[tuple[str, str]]:
        """(field path below the scene, source) of each image the scene names: the
        environment's ``image`` (a data: URI or a file name), for a service to check."""
        env = self.environment
        if isinstance(env, _ImageEnv) and env.image is not None:
            return [("environment.image", env.image)]
        return []

    def background_rgb(self) -> tuple[float, float, float] | None:
        """The constant background, or None when the environment is drawn behind."""
        if self.background is not None:
            return self.background
        return None if self.environment is not None else DEFAULT_BACKGROUND


class SceneError(ValueError):
    """An invalid scene; ``errors`` is a list of (field path, message)."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = errors
        super().__init__("invalid scene:\n" + "\n".join(f"  {p}: {m}" for p, m in errors))


def _type_tags(*unions) -> set[str]:
    """The ``type`` defaults of the models in Annotated discriminated unions."""
    return {m.model_fields["type"].default for u in unions for m in get_args(get_args(u)[0])}


# loc entries pydantic adds for a union member: the type tags, and the Decay union's tags
_TAGS = _type_tags(Geometry, Light, Environment) | {"name", "coefficients"}
_UNION_FIELDS = {"geometry", "environment", "decay"}


def _path(loc: tuple) -> str:
    out = "scene"
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif part in _TAGS and i > 0 and (isinstance(loc[i - 1], int)
                                          or loc[i - 1] in _UNION_FIELDS):
            continue  # a discriminated-union tag, not a field
        else:
            out += f".{part}"
    return out


def _errors(e: ValidationError) -> SceneError:
    return SceneError([(_path(tuple(er["loc"])), er["msg"].replace("Value error, ", ""))
                       for er in e.errors()])


def validate_scene(data: dict, base_dir: str | None = None) -> Scene:
    if not isinstance(data, dict):
        raise SceneError([("scene", f"expected a JSON object, got {type(data).__name__}")])
    try:
        scene = Scene.model_validate(data)
    except ValidationError as e:
        raise _errors(e) from None
    scene._base_dir = base_dir
    if isinstance(scene.geometry, Mesh):
        scene.geometry._base_dir = base_dir
    return scene


def _reject_constant(name: str):
    raise ValueError(f"{name} is not allowed (numbers must be finite)")


def load_scene(source: Scene | dict | str | Path | None, base_dir: str | None = None) -> Scene:
    """A validated Scene from a Scene, a dict, JSON text or a path to a JSON file (whose folder
    becomes the base for environment images). ``None`` gives the default scene."""
    if source is None:
        return Scene()
    if isinstance(source, Scene):
        return source
    if not isinstance(source, (str, Path)):
        return validate_scene(source, base_dir)
    text = str(source)
    if isinstance(source, Path) or not text.lstrip().startswith("{"):
        path = Path(text)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            raise SceneError([("scene", f"cannot read {path}: {e.strerror or e}")]) from None
        base_dir = base_dir or str(path.resolve().parent)
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise SceneError([("scene", f"invalid JSON at line {e.lineno} column {e.colno}: "
                                    f"{e.msg}")]) from None
    except ValueError as e:
        raise SceneError([("scene", str(e))]) from None
    return validate_scene(data, base_dir)
