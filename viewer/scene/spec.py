"""Scene description: TOML (and CLI flags) -> frozen dataclasses, parsed and validated once.

Everything downstream reads these and never mutates them; the window makes new scenes with
`dataclasses.replace`. Unknown keys and wrong types are errors naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from viewer.errors import SceneError
from viewer.scene.cameracheck import FOV_RANGE, UP_ZERO, VIEW_UNDEFINED, same_point, up_is_zero
from viewer.scene.colors import RGB, parse_color
from viewer.scene.fieldkeys import field_keys
from viewer.scene.labels import Label, parse_labels, text_value
from viewer.scene.orbit import HELPERS, helper_value, placed_with_helpers
from viewer.scene.tomlfile import read_toml, tomllib  # noqa: F401 (tomllib: re-exported)

if TYPE_CHECKING:
    import numpy as np

Vec3 = tuple[float, float, float]
SHADINGS = ("flat", "gouraud", "phong")
PROJECTIONS = ("perspective", "orthographic")
SUPPORTED_SAMPLES = (0, 1, 2, 4)  # validated against the context's maximum at render time
NORMALS = ("auto", "node", "file")  # see MeshSpec.normals
OUTPUTS = ("auto", "linear", "srgb")  # see Render.output
FILTERS = ("linear", "nearest")  # see Render.texture_filter
# Dihedral angle (degrees) above which "auto" normals split nodes (geometry/creases.py);
# 60 chosen by benchmarks/crease_sweep.py (docs/normals.md, "The default angle").
DEFAULT_CREASE_ANGLE = 60.0


@dataclass(frozen=True)
class Material:
    """The lecture's coefficients and colours: ka kd ks n, Ca Cd Cs, Ie."""

    ka: float = 0.1
    kd: float = 0.7
    ks: float = 0.5
    n: float = 32.0
    ambient_color: RGB = (0.8, 0.3, 0.2)
    diffuse_color: RGB = (0.8, 77 / 255, 0.2)  # "#cc4d33"
    specular_color: RGB = (1.0, 1.0, 1.0)
    emission: RGB = (0.0, 0.0, 0.0)
    file_colors: bool = True
    # The keys the user set (scene keys, keywords, flags), even to a default value: what the
    # user gives wins over the file's materials (docs/materials.md, "Precedence").
    given: frozenset[str] = field(default=frozenset(), repr=False)

    def user_keys(self) -> frozenset[str]:
        """The keys the user gave: those set, and those whose value is not the built-in
        default (a Material made in Python, the window's keys)."""
        default = _DEFAULT_MATERIAL
        return self.given | frozenset(
            f.name
            for f in dataclasses.fields(self)
            if f.name != "given" and getattr(self, f.name) != getattr(default, f.name)
        )


_DEFAULT_MATERIAL = Material()


@dataclass(frozen=True)
class Transform:
    """M = T * Rz * Ry * Rx * S (rotations in degrees about the world axes)."""

    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)
    scale: Vec3 = (1.0, 1.0, 1.0)

    @property
    def is_identity(self) -> bool:
        return self == Transform()

    def matrix(self) -> np.ndarray:  # (4, 4) float64
        import numpy as np

        ax, ay, az = (math.radians(a) for a in self.rotate)

        def rot(axis: int, a: float) -> np.ndarray:
            c, s = math.cos(a), math.sin(a)
            i, j = [(1, 2), (2, 0), (0, 1)][axis]
            m = np.eye(4)
            m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
            return m

        t = np.eye(4)
        t[:3, 3] = self.translate
        s = np.diag([*self.scale, 1.0])
        return t @ rot(2, az) @ rot(1, ay) @ rot(0, ax) @ s


@dataclass(frozen=True)
class MeshSpec:
    path: Path
    # "node": the lecture's mean of all adjacent cell normals; "file": the file's own (computed
    # where it has none); "auto": the file's where it has them at every node, else node
    # normals split where adjacent cells meet at more than `crease_angle` degrees.
    normals: str = "auto"
    crease_angle: float = DEFAULT_CREASE_ANGLE
    # 0..1: 1 opaque (the default), below 1 drawn transparent (depth peeling: docs/figures.md).
    opacity: float = 1.0
    material: Material = field(default_factory=Material)
    transform: Transform = field(default_factory=Transform)
    # A folder beyond the mesh's own from which its side files (materials, textures,
    # buffers) may be read too; None: only the mesh file's folder and below.
    side_files: Path | None = None
    # A scalar field drawn through a colour map (docs/fields.md): its name ("NAME",
    # "NAME:x|y|z|magnitude|K"), the map, the range (None: the data's finite range), log
    # scale, discrete bands (0: continuous) and the colour of NaN values.
    scalars: str | None = None
    cmap: str = "viridis"
    clim: tuple[float, float] | None = None
    log: bool = False
    bands: int = 0
    nan_color: RGB = (0.5, 0.5, 0.5)
    # A mesh given in memory (viewer.Mesh, a trimesh object) instead of a file: `path` then
    # only names it in messages ("<mesh>"). See scene/memory.py.
    data: object | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Camera:
    """None means "fitted from the scene's bounding box" (see camera.frame)."""

    eye: Vec3 | None = None
    target: Vec3 | None = None
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 30.0
    projection: str = "perspective"
    near: float | None = None
    far: float | None = None
    height: float | None = None  # orthographic view height in world units
    # Without an eye: where it looks from (VIEWS, relative to the up axis; "auto": turned and
    # raised, docs/scene.md) and what the frame fits ("box": the nodes' projection, centred;
    # "sphere": the bounding sphere, with view "front" the framing before issue 14).
    view: str = "auto"
    fit: str = "box"
    # Where `up` comes from: "given" (the scene or --up), "format" (none given: the format's,
    # glTF +Y, 3MF and STL +Z, COLLADA its up_axis, else +Y) or "shape" (up = "auto":
    # guessed from the bounding box).
    up_from: str = "format"
    # Helpers relative to the fitted view (scene/orbit.py): degrees, and a factor.
    azimuth: float = 0.0
    elevation: float = 0.0
    roll: float = 0.0
    zoom: float = 1.0


@dataclass(frozen=True)
class Light:
    type: str  # "directional" or "point"
    vector: Vec3  # direction of travel (directional) or position (point)
    intensity: RGB = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Render:
    shading: str = "phong"
    width: int = 800
    height: int = 600
    background: RGB | None = (0.0, 0.0, 0.0)  # None: transparent
    samples: int = 4
    wireframe: bool = False
    node_normals: bool = False
    cull_back: bool = False
    debug_nonfinite: bool = False
    # "linear": the model's value is the pixel (the lecture); "srgb": encoded with the sRGB
    # transfer function (glTF colours and textures are authored for it); "auto": "srgb" when
    # any mesh of the scene is glTF, else "linear" (see Scene.output).
    output: str = "auto"
    point_size: float = 3.0  # point clouds: disc diameter in framebuffer pixels
    texture_filter: str = "linear"  # "linear" (bilinear) or "nearest"; never mipmapped
    # The window's frame budget: while the camera moves it draws the level of detail that
    # fits (rendering/lod.py); 0 = always the full scene. Never changes a still frame.
    frame_budget_ms: float = 33.0
    # Figures drawn over the scene (rendering/figures.py, docs/figures.md): the axes triad,
    # the bounding box with ticks, a title at the top centre, the scalar bar of a field.
    axes: bool = False
    bounds: bool = False
    title: str = ""
    scalar_bar: bool = False


GLTF_SUFFIXES = (".gltf", ".glb")


@dataclass(frozen=True)
class Scene:
    meshes: tuple[MeshSpec, ...]
    camera: Camera = field(default_factory=Camera)
    ambient: RGB = (1.0, 1.0, 1.0)
    lights: tuple[Light, ...] | None = None  # None: the default light kit (key and fill)
    render: Render = field(default_factory=Render)
    source: Path | None = None
    labels: tuple[Label, ...] = ()  # [[label]] tables

    def replace(self, **changes: Any) -> Scene:
        return dataclasses.replace(self, **changes)

    @property
    def output(self) -> str:
        """The output encoding in effect: render.output, with "auto" resolved."""
        out = self.render.output
        if out != "auto":
            return out
        gltf = any(Path(m.path).suffix.lower() in GLTF_SUFFIXES for m in self.meshes)
        return "srgb" if gltf else "linear"


# --------------------------------------------------------------------------- parsing helpers


class _Ctx:
    """Carries the file name so every error can name it."""

    def __init__(self, file: str) -> None:
        self.file = file

    def err(self, key: str, problem: str) -> SceneError:
        msg = f"{self.file}: {key}: {problem}"  # one line even for a key with a newline
        return SceneError(msg.replace("\n", "\\n").replace("\r", "\\r"))

    def table(self, value: Any, key: str, allowed: Collection[str]) -> dict:
        if not isinstance(value, dict):
            raise self.err(key, f"expected a table, got {type(value).__name__}")
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise self.err(
                f"{key}.{unknown[0]}" if key else unknown[0],
                f"unknown key (allowed: {', '.join(sorted(allowed))})",
            )
        return value

    def number(
        self,
        value: Any,
        key: str,
        *,
        lo: float | None = None,
        lo_open: bool = False,
        hi: float | None = None,
        hi_open: bool = False,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.err(key, f"expected a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.err(key, f"must be finite, got {value!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.err(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise self.err(key, f"must be {'<' if hi_open else '<='} {hi:g}, got {value!r}")
        return v

    def integer(self, value: Any, key: str, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.err(key, f"expected an integer, got {type(value).__name__} {value!r}")
        if not lo <= value <= hi:
            raise self.err(key, f"must be in {lo}..{hi}, got {value}")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.err(key, f"expected true or false, got {value!r}")
        return value

    def vec3(self, value: Any, key: str) -> Vec3:
        if (
            not isinstance(value, list)
            or len(value) != 3
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in value)
        ):
            raise self.err(key, f"expected [x, y, z] of three numbers, got {value!r}")
        v = tuple(float(c) for c in value)
        if not all(math.isfinite(c) for c in v):
            raise self.err(key, f"must be finite, got {value!r}")
        return v  # type: ignore[return-value]

    def choice(self, value: Any, key: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            raise self.err(key, f"expected one of {', '.join(options)}, got {value!r}")
        return value

    def color(self, value: Any, key: str, *, intensity: bool = False) -> RGB:
        try:
            return parse_color(value, key, allow_above_one=intensity)
        except SceneError as e:
            raise SceneError(f"{self.file}: {e}") from None


def field_names(cls: type, *leave_out: str) -> tuple[str, ...]:
    """A scene dataclass's field names in order: the keys of its table and keywords, so the
    class is the one list of them (`leave_out`: fields no table sets)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.name not in leave_out)


MATERIAL_KEYS = field_names(Material, "given")  # given: which keys the user set
_MESH_KEYS = field_names(MeshSpec, "data")  # data: a mesh given in memory
_CAMERA_KEYS = field_names(Camera)
VIEW_NAMES = ("auto", "front", "back", "left", "right", "top", "bottom", "iso")
FITS = ("box", "sphere")
UP_FROM = ("given", "format", "shape")
_LIGHT_KEYS = (*field_names(Light, "vector"), "direction", "position")  # vector: by type
RENDER_KEYS = field_names(Render)
_TOP_KEYS = {"mesh", "camera", "material", "ambient", "light", "render", "label"}
FIGURE_ONLY = (
    "a figure of panels: `viewer shot` and `viewer show` draw it (a batch draws one scene)"
)
MAX_SIZE = 16384
# camera.near, far and height: beyond, float32 matrices hold 0 or inf (1/height, near/far);
# within, camera.frame refuses what the depth buffer cannot draw relative to the scene.
CAMERA_RANGE = (1e-30, 1e30)


def _material(c: _Ctx, t: dict, key: str, base: Material) -> Material:
    t = c.table(t, key, MATERIAL_KEYS)
    kw: dict[str, Any] = {}
    for k in ("ka", "kd", "ks"):
        if k in t:
            kw[k] = c.number(t[k], f"{key}.{k}", lo=0.0)
    if "n" in t:
        kw["n"] = c.number(t["n"], f"{key}.n", lo=0.0)
    for k in ("ambient_color", "diffuse_color", "specular_color", "emission"):
        if k in t:
            kw[k] = c.color(t[k], f"{key}.{k}", intensity=(k == "emission"))
    if "file_colors" in t:
        kw["file_colors"] = c.boolean(t["file_colors"], f"{key}.file_colors")
    return dataclasses.replace(base, **kw, given=base.given | frozenset(kw))


def _transform(c: _Ctx, t: dict, key: str) -> Transform:
    t = c.table(t, key, {"translate", "rotate", "scale"})
    kw: dict[str, Any] = {}
    if "translate" in t:
        kw["translate"] = c.vec3(t["translate"], f"{key}.translate")
    if "rotate" in t:
        kw["rotate"] = c.vec3(t["rotate"], f"{key}.rotate")
    if "scale" in t:
        s = t["scale"]
        if isinstance(s, (int, float)) and not isinstance(s, bool):
            v = c.number(s, f"{key}.scale")
            sc = (v, v, v)
        else:
            sc = c.vec3(s, f"{key}.scale")
        if any(abs(x) == 0.0 for x in sc):
            raise c.err(f"{key}.scale", f"a zero scale collapses the mesh, got {s!r}")
        kw["scale"] = sc
    return Transform(**kw)


def _mesh(
    c: _Ctx, t: dict, key: str, base_dir: Path, material: Material, default_mesh: Path | None
) -> MeshSpec:
    t = c.table(t, key, _MESH_KEYS)
    path = None  # required: a table without it is refused below, never the built-in mesh
    if "path" in t:
        p = t["path"]
        if not isinstance(p, str) or not p:
            raise c.err(f"{key}.path", f"expected a file path string, got {p!r}")
        path = Path(p).expanduser()
        if not path.is_absolute():
            path = base_dir / path
    kw: dict[str, Any] = {"path": path}
    if "side_files" in t:
        s = t["side_files"]
        if not isinstance(s, str) or not s:
            raise c.err(f"{key}.side_files", f"expected a folder path string, got {s!r}")
        folder = Path(s).expanduser()
        kw["side_files"] = folder if folder.is_absolute() else base_dir / folder
    if "normals" in t:
        kw["normals"] = c.choice(t["normals"], f"{key}.normals", NORMALS)
    if "crease_angle" in t:
        kw["crease_angle"] = c.number(t["crease_angle"], f"{key}.crease_angle", lo=0.0, hi=180.0)
    if "opacity" in t:
        kw["opacity"] = c.number(t["opacity"], f"{key}.opacity", lo=0.0, hi=1.0)
    kw["material"] = (
        _material(c, t["material"], f"{key}.material", material) if "material" in t else material
    )
    if "transform" in t:
        kw["transform"] = _transform(c, t["transform"], f"{key}.transform")
    kw.update(field_keys(c, t, key))  # scalars, cmap, clim, log, bands, nan_color
    if path is None:
        raise c.err(f"{key}.path", "missing: a [mesh] table must name its mesh file")
    return MeshSpec(**kw)


def _camera(c: _Ctx, t: dict) -> Camera:
    t = c.table(t, "camera", _CAMERA_KEYS)
    kw: dict[str, Any] = {}
    if t.get("up") == "auto":
        kw["up_from"] = "shape"
    elif "up" in t:
        kw["up"] = c.vec3(t["up"], "camera.up")
        kw["up_from"] = "given"
    for k in ("eye", "target"):
        if k in t:
            kw[k] = c.vec3(t[k], f"camera.{k}")
    if "up" in kw and up_is_zero(kw["up"]):
        raise c.err("camera.up", UP_ZERO)
    if "view" in t:
        kw["view"] = c.choice(t["view"], "camera.view", VIEW_NAMES)
    if "fit" in t:
        kw["fit"] = c.choice(t["fit"], "camera.fit", FITS)
    if "up_from" in t:
        kw["up_from"] = c.choice(t["up_from"], "camera.up_from", UP_FROM)
    if "fov" in t:
        kw["fov"] = c.number(t["fov"], "camera.fov", lo=FOV_RANGE[0], hi=FOV_RANGE[1])
    if "projection" in t:
        kw["projection"] = c.choice(t["projection"], "camera.projection", PROJECTIONS)
    for k in HELPERS:  # azimuth, elevation, roll, zoom: checked as the flags are
        if k in t:
            try:
                kw[k] = helper_value(k, t[k])
            except SceneError as e:
                raise c.err(f"camera.{k}", str(e).split(": ", 1)[1]) from None
    if "eye" in kw:
        try:
            placed_with_helpers(Camera(**kw))
        except SceneError as e:
            key, problem = str(e).split(": ", 1)
            raise c.err(f"camera.{key}", problem) from None
    for k in ("near", "far", "height"):
        if k in t:
            v = c.number(t[k], f"camera.{k}", lo=0.0, lo_open=True)
            if not CAMERA_RANGE[0] <= v <= CAMERA_RANGE[1]:
                raise c.err(
                    f"camera.{k}",
                    f"must be in {CAMERA_RANGE[0]:g} .. {CAMERA_RANGE[1]:g} (what the float32 "
                    f"projection and depth buffer resolve), got {t[k]!r}",
                )
            kw[k] = v
    if "near" in kw and "far" in kw and kw["far"] <= kw["near"]:
        raise c.err("camera.far", f"must be greater than near ({kw['near']:g}), got {kw['far']:g}")
    if "eye" in kw and "target" in kw and same_point(kw["eye"], kw["target"]):
        raise c.err("camera.eye", f"equals camera.target: {VIEW_UNDEFINED}")
    return Camera(**kw)


def _light(c: _Ctx, t: dict, key: str) -> Light:
    t = c.table(t, key, _LIGHT_KEYS)
    kind = c.choice(t.get("type", "directional"), f"{key}.type", ("directional", "point"))
    intensity = c.color(t.get("intensity", [1.0, 1.0, 1.0]), f"{key}.intensity", intensity=True)
    if kind == "directional":
        if "position" in t:
            raise c.err(f"{key}.position", "a directional light has a direction, not a position")
        d = c.vec3(t.get("direction", [-1.0, -1.0, -1.0]), f"{key}.direction")
        if all(x == 0.0 for x in d):
            raise c.err(f"{key}.direction", "must not be the zero vector")
        return Light("directional", d, intensity)
    if "direction" in t:
        raise c.err(f"{key}.direction", "a point light has a position, not a direction")
    if "position" not in t:
        raise c.err(f"{key}.position", "missing (a point light needs a position)")
    return Light("point", c.vec3(t["position"], f"{key}.position"), intensity)


def _render(c: _Ctx, t: dict) -> Render:
    t = c.table(t, "render", RENDER_KEYS)
    kw: dict[str, Any] = {}
    if "shading" in t:
        kw["shading"] = c.choice(t["shading"], "render.shading", SHADINGS)
    for k in ("width", "height"):
        if k in t:
            kw[k] = c.integer(t[k], f"render.{k}", 1, MAX_SIZE)
    if "background" in t:
        bg = t["background"]
        kw["background"] = None if bg == "none" else c.color(bg, "render.background")
    if "samples" in t:
        kw["samples"] = c.integer(t["samples"], "render.samples", 0, 64)
    for k in ("wireframe", "node_normals", "cull_back", "debug_nonfinite", "axes", "bounds"):
        if k in t:
            kw[k] = c.boolean(t[k], f"render.{k}")
    if "scalar_bar" in t:
        kw["scalar_bar"] = c.boolean(t["scalar_bar"], "render.scalar_bar")
    if "title" in t:
        kw["title"] = text_value(c, t["title"], "render.title")
    if "output" in t:
        kw["output"] = c.choice(t["output"], "render.output", OUTPUTS)
    if "texture_filter" in t:
        kw["texture_filter"] = c.choice(t["texture_filter"], "render.texture_filter", FILTERS)
    if "point_size" in t:
        kw["point_size"] = c.number(
            t["point_size"], "render.point_size", lo=0.0, lo_open=True, hi=256.0
        )
    if "frame_budget_ms" in t:
        kw["frame_budget_ms"] = c.number(
            t["frame_budget_ms"], "render.frame_budget_ms", lo=0.0, hi=60_000.0
        )
    return Render(**kw)


def parse_scene(
    data: dict,
    file: str = "<scene>",
    base_dir: Path | None = None,
    default_mesh: Path | None = None,
) -> Scene:
    """Validate a TOML document (already parsed) into a Scene."""
    c = _Ctx(file)
    base_dir = base_dir or Path.cwd()
    for k in ("panel", "grid"):  # a figure file (scene/panels.py): `viewer shot` draws it
        if k in data:
            raise c.err(k, FIGURE_ONLY)
    c.table(data, "", _TOP_KEYS)
    material = (
        _material(c, data["material"], "material", Material()) if "material" in data else Material()
    )
    raw = data.get("mesh")
    if raw is None:
        if default_mesh is None:
            raise c.err("mesh", "missing: give a [mesh] table with a path")
        meshes: tuple[MeshSpec, ...] = (MeshSpec(path=default_mesh, material=material),)
    elif isinstance(raw, dict):
        meshes = (_mesh(c, raw, "mesh", base_dir, material, default_mesh),)
    elif isinstance(raw, list) and raw:
        meshes = tuple(
            _mesh(c, m, f"mesh[{i}]", base_dir, material, default_mesh) for i, m in enumerate(raw)
        )
    else:
        raise c.err("mesh", "expected a [mesh] table or [[mesh]] entries")
    kw: dict[str, Any] = {"meshes": meshes, "source": Path(file) if file != "<scene>" else None}
    if "camera" in data:
        kw["camera"] = _camera(c, data["camera"])
    if "ambient" in data:
        a = c.table(data["ambient"], "ambient", {"intensity"})
        kw["ambient"] = c.color(a.get("intensity", [1, 1, 1]), "ambient.intensity", intensity=True)
    if "light" in data:
        lights = data["light"]
        if isinstance(lights, dict):
            lights = [lights]
        if not isinstance(lights, list):
            raise c.err("light", "expected [[light]] entries")
        kw["lights"] = tuple(_light(c, t, f"light[{i}]") for i, t in enumerate(lights))
    if "render" in data:
        kw["render"] = _render(c, data["render"])
    if "label" in data:
        kw["labels"] = parse_labels(c, data["label"])
    return Scene(**kw)


def default_scene_path() -> Path:
    from viewer.files import installed

    return installed("viewer.assets", "default.toml")


def load_scene(path: str | Path) -> Scene:
    """Read a scene TOML file. Errors name the file (and the line, where TOML gives one)."""
    p = Path(path)
    data = read_toml(p)
    from viewer.files import installed

    default_mesh = installed("viewer.assets", "default.ply")
    return parse_scene(data, str(p), p.resolve().parent, default_mesh)


def scene_for_mesh(path: str | Path) -> Scene:
    """A bare mesh path gets every default."""
    return Scene(meshes=(MeshSpec(path=Path(path)),))


def load(path: str | Path | None = None) -> Scene:
    """Scene file, mesh file or nothing (the built-in default scene)."""
    if path is None:
        return load_scene(default_scene_path())
    p = Path(path)
    if p.suffix.lower() == ".toml":
        return load_scene(p)
    return scene_for_mesh(p)


_DEFAULT_FIELDS = MeshSpec(Path())


# --------------------------------------------------------------------------- writing


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_fmt(float(x) if isinstance(x, int) else x) for x in v) + "]"
    raise TypeError(v)


def to_toml(scene: Scene) -> str:
    """The whole scene as TOML that load_scene reads back to an equal scene (paths absolute)."""
    out: list[str] = []
    for m in scene.meshes:
        if m.data is not None:
            raise SceneError(
                f"{m.path}: a mesh given in memory has no file to name; save the scene with "
                "viewer.save_scene(scene, 'scene.toml'), which writes it beside as PLY"
            )
        out.append("[[mesh]]")
        out.append(f"path = {_fmt(str(Path(m.path).resolve()))}")
        out.append(f"normals = {_fmt(m.normals)}")
        out.append(f"crease_angle = {_fmt(float(m.crease_angle))}")
        if m.opacity != 1.0:
            out.append(f"opacity = {_fmt(float(m.opacity))}")
        if m.side_files is not None:
            out.append(f"side_files = {_fmt(str(Path(m.side_files).resolve()))}")
        for k in ("scalars", "cmap", "clim", "log", "bands", "nan_color"):  # docs/fields.md
            if getattr(m, k) != getattr(_DEFAULT_FIELDS, k):
                out.append(f"{k} = {_fmt(getattr(m, k))}")
        out.append("[mesh.material]")  # the keys the user gave: the file's fill the rest
        given = m.material.user_keys()
        for f in dataclasses.fields(Material):
            if f.name in given:
                out.append(f"{f.name} = {_fmt(getattr(m.material, f.name))}")
        if not m.transform.is_identity:
            out.append("[mesh.transform]")
            for f in dataclasses.fields(Transform):
                out.append(f"{f.name} = {_fmt(getattr(m.transform, f.name))}")
        out.append("")
    cam = scene.camera
    out.append("[camera]")
    for f in dataclasses.fields(Camera):
        v = getattr(cam, f.name)
        if v is not None:
            out.append(f"{f.name} = {_fmt(v)}")
    out += ["", "[ambient]", f"intensity = {_fmt(scene.ambient)}", ""]
    for light in scene.lights or ():
        out.append("[[light]]")
        out.append(f"type = {_fmt(light.type)}")
        key = "direction" if light.type == "directional" else "position"
        out.append(f"{key} = {_fmt(light.vector)}")
        out.append(f"intensity = {_fmt(light.intensity)}")
        out.append("")
    out.append("[render]")
    for f in dataclasses.fields(Render):
        v = getattr(scene.render, f.name)
        out.append(f"{f.name} = {_fmt(v) if v is not None else _fmt('none')}")
    for label in scene.labels:
        out += ["", "[[label]]", f"text = {_fmt(label.text)}"]
        out += [f"position = {_fmt(label.position)}", f"color = {_fmt(label.color)}"]
    return "\n".join(out) + "\n"
