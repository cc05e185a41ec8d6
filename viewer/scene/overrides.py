"""Flags and keywords over a scene: the CLI's --shading, --size, --eye ... and the Python
API's keywords become a new frozen Scene, checked with the scene file's rules."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import numbers
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from viewer.errors import SceneError
from viewer.files import describe
from viewer.scene.cameracheck import EYE_ON_TARGET, UP_ZERO, fov_problem, same_point, up_is_zero
from viewer.scene.colors import parse_color
from viewer.scene.fieldflags import FIELD_FLAGS, add_field_flags, field_flag_values, field_overrides
from viewer.scene.orbit import (
    HELPERS,
    add_orbit_flags,
    helper_value,
    orbit_overrides,
    placed_with_helpers,
)
from viewer.scene.spec import (
    MATERIAL_KEYS,
    MAX_SIZE,
    NORMALS,
    OUTPUTS,
    PROJECTIONS,
    RENDER_KEYS,
    SHADINGS,
    VIEW_NAMES,
    Camera,
    Material,
    MeshSpec,
    Scene,
    load,
)

Vec3 = tuple[float, float, float]


def _shown(v: Any) -> str:
    text = repr(tuple(v)) if isinstance(v, list) else repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def vec3(name: str, v: Any) -> Vec3:
    """A keyword's vector: exactly 3 finite real numbers (a tuple, list or numpy array)."""
    if type(v) is tuple and len(v) == 3:  # an orbit's eye, every frame: only floats?
        a, b, c = v  # (numpy's float64 is a float: tuple(array) gives them)
        if isinstance(a, float) and isinstance(b, float) and isinstance(c, float):
            if math.isfinite(a) and math.isfinite(b) and math.isfinite(c):
                return (float(a), float(b), float(c))
    if isinstance(v, (str, bytes, dict, set)) or not hasattr(v, "__len__"):
        raise SceneError(f"{name}: expected 3 numbers, got {_shown(v)}")
    items = list(v)
    if len(items) != 3:
        raise SceneError(f"{name}: expected 3 numbers, got {_shown(v)}")
    out = []
    for x in items:
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise SceneError(f"{name}: expected 3 numbers, got {_shown(v)}")
        try:
            f = float(x)
        except OverflowError:  # an int beyond every float
            f = math.inf
        if not math.isfinite(f):
            raise SceneError(f"{name}: expected 3 finite numbers, got {_shown(v)}")
        out.append(f)
    return (out[0], out[1], out[2])


def apply_overrides(
    scene: Scene,
    *,
    shading: str | None = None,
    size: tuple[int, int] | None = None,
    samples: int | None = None,
    eye: Vec3 | None = None,
    target: Vec3 | None = None,
    up: Vec3 | str | None = None,
    fov: float | None = None,
    projection: str | None = None,
    background: Any = "keep",
    debug_nonfinite: bool | None = None,
    side_files: str | Path | None = None,
    normals: str | None = None,
    crease_angle: float | None = None,
    opacity: float | None = None,
    output: str | None = None,
    view: str | None = None,
    azimuth: float | None = None,
    elevation: float | None = None,
    roll: float | None = None,
    zoom: float | None = None,
    scalars: Any = None,
    cmap: str | None = None,
    clim: Any = None,
    log: bool | None = None,
    bands: int | None = None,
    nan_color: Any = None,
) -> Scene:
    """Flags override the scene (the CLI's --shading, --size, ... in Python; the field's,
    scene/fieldflags.py)."""
    render_kw: dict[str, Any] = {}
    if output is not None:
        if output not in OUTPUTS:
            raise SceneError(f"output: expected one of {', '.join(OUTPUTS)}, got {output!r}")
        render_kw["output"] = output
    if shading is not None:
        if shading not in SHADINGS:
            raise SceneError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
        render_kw["shading"] = shading
    if size is not None:
        render_kw["width"], render_kw["height"] = size_value(size)
    if samples is not None:
        if not _whole(samples) or not 0 <= samples <= 64:  # render.samples' range
            raise SceneError(f"samples: must be an integer in 0..64, got {_shown(samples)}")
        render_kw["samples"] = int(samples)
    if background != "keep":
        render_kw["background"] = (
            None if background in (None, "none") else parse_color(background, "background")
        )
    if projection is not None and projection not in PROJECTIONS:
        raise SceneError(
            f"projection: expected one of {', '.join(PROJECTIONS)}, got {projection!r}"
        )
    if debug_nonfinite is not None:
        if not isinstance(debug_nonfinite, bool):
            raise SceneError(
                f"debug_nonfinite: expected True or False, got {_shown(debug_nonfinite)}"
            )
        render_kw["debug_nonfinite"] = debug_nonfinite
    cam_kw: dict[str, Any] = {}
    if view is not None:
        if view not in VIEW_NAMES:
            raise SceneError(f"view: expected one of {', '.join(VIEW_NAMES)}, got {view!r}")
        cam_kw["view"] = view
    if fov is not None:
        if isinstance(fov, bool) or not isinstance(fov, numbers.Real):
            raise SceneError(f"fov: expected a number of degrees, got {_shown(fov)}")
        problem = fov_problem(float(fov))  # NaN fails too
        if problem:
            raise SceneError(f"fov: {problem}")
        cam_kw["fov"] = float(fov)
    if projection is not None:
        cam_kw["projection"] = projection
    for k, v in (("azimuth", azimuth), ("elevation", elevation), ("roll", roll), ("zoom", zoom)):
        if v is not None:
            cam_kw[k] = helper_value(k, v)
    camera = scene.camera
    if eye is not None or target is not None or up is not None:
        camera = moved_camera(camera, eye, target, up)
    if cam_kw:
        camera = dataclasses.replace(camera, **cam_kw)
    placed_with_helpers(camera)
    rend = dataclasses.replace(scene.render, **render_kw) if render_kw else scene.render
    meshes = scene.meshes
    if side_files is not None:  # one more folder every mesh's side files may come from
        if not isinstance(side_files, (str, os.PathLike)):
            raise SceneError(f"side_files: expected a folder path, got {_shown(side_files)}")
        folder = Path(side_files)
        if not folder.is_dir():
            raise SceneError(f"side_files: {describe(folder)}: not a folder")
        meshes = tuple(dataclasses.replace(m, side_files=folder.resolve()) for m in meshes)
    mesh_kw: dict[str, Any] = {}
    if normals is not None:
        if normals not in NORMALS:
            raise SceneError(f"normals: expected one of {', '.join(NORMALS)}, got {normals!r}")
        mesh_kw["normals"] = normals
    if crease_angle is not None:
        if isinstance(crease_angle, bool) or not isinstance(crease_angle, numbers.Real):
            raise SceneError(
                f"crease_angle: expected a number of degrees, got {_shown(crease_angle)}"
            )
        if not 0.0 <= float(crease_angle) <= 180.0:  # NaN fails this too
            raise SceneError(
                f"crease_angle: must be in 0..180 degrees, got {float(crease_angle):g}"
            )
        mesh_kw["crease_angle"] = float(crease_angle)
    if opacity is not None:
        if isinstance(opacity, bool) or not isinstance(opacity, numbers.Real):
            raise SceneError(f"opacity: expected a number in 0..1, got {_shown(opacity)}")
        if not 0.0 <= float(opacity) <= 1.0:  # NaN fails this too
            raise SceneError(f"opacity: must be in 0..1, got {float(opacity):g}")
        mesh_kw["opacity"] = float(opacity)
    if mesh_kw:
        meshes = tuple(dataclasses.replace(m, **mesh_kw) for m in meshes)
    out = dataclasses.replace(scene, camera=camera, render=rend, meshes=meshes)
    field = {"scalars": scalars, "cmap": cmap, "clim": clim, "log": log, "bands": bands}
    return field_overrides(out, {**field, "nan_color": nan_color})


def _whole(v: Any) -> bool:
    """An integer given as a number: 3 or 3.0, not True, 3.5, NaN or "3"."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return False
    if isinstance(v, numbers.Integral):  # 10**400 too: the range check names it
        return True
    try:
        f = float(v)
    except (OverflowError, ValueError):
        return False
    return math.isfinite(f) and f.is_integer()


def size_value(size: Any) -> tuple[int, int]:
    """The `size` keyword as `--size` takes it: (width, height) of two whole numbers, or the
    flag's text "WxH"; each in 1..MAX_SIZE. Anything else (64, (32, 24, 3), (32.5, 24)) is
    one line, never truncated."""
    if isinstance(size, str):
        try:
            return size_flag(size)
        except argparse.ArgumentTypeError as e:
            raise SceneError(f"size: {e}") from None
    wrong = f"size: expected (width, height) of two integers or 'WxH', got {_shown(size)}"
    if isinstance(size, (bytes, dict, set)) or not hasattr(size, "__len__"):
        raise SceneError(wrong)
    items = list(size)
    if len(items) != 2 or not all(_whole(x) for x in items):
        raise SceneError(wrong)
    w, h = int(items[0]), int(items[1])
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise SceneError(
            f"size: width and height must be in 1..{MAX_SIZE}, got {_shown(w)}x{_shown(h)}"
        )
    return w, h


def moved_camera(
    camera: Camera, eye: Vec3 | None, target: Vec3 | None, up: Vec3 | str | None = None
) -> Camera:
    """The camera with a new eye, target and/or up, checked as apply_overrides checks them
    (an orbit's frame: render(scene, eye=..., target=...) without remaking the scene)."""
    kw: dict[str, Any] = {}
    if isinstance(up, str) and up == "auto":
        kw["up_from"], up = "shape", None
    for k, v in (("eye", eye), ("target", target), ("up", up)):
        if v is not None:
            kw[k] = vec3(k, v)
    if up is not None:  # "auto": guessed from the shape (upright.world_up)
        if up_is_zero(kw["up"]):
            raise SceneError(f"up: {UP_ZERO}")
        kw["up_from"] = "given"
    if eye is not None:  # a placed eye: the helpers of the fitted view no longer apply
        kw.update(HELPERS)
    camera = dataclasses.replace(camera, **kw)
    if camera.eye is not None and camera.target is not None:
        if same_point(camera.eye, camera.target):
            raise SceneError(EYE_ON_TARGET)
    return camera


def _spec_of(item: Any, name: str) -> MeshSpec:
    from viewer.scene.memory import as_data

    data = as_data(item, name)
    if data is not None:
        material = getattr(data, "material", None) or Material()
        return MeshSpec(path=Path(name), data=data, material=material)
    if isinstance(item, (str, Path)):
        return MeshSpec(path=Path(item))
    raise SceneError(
        f"{name}: cannot draw a {type(item).__name__}; give a path, a trimesh object, "
        "(vertices, faces) arrays or a viewer.Mesh"
    )


# Keywords of the Python API beyond apply_overrides': every mesh's material, the lights.
MATERIAL_KEYWORDS = ("color", *MATERIAL_KEYS)  # color: Cd and Ca


def _toml_like(v: Any) -> Any:
    """Python values as the TOML parser gives them (tuples and arrays -> lists)."""
    if isinstance(v, (tuple, list)) or hasattr(v, "tolist"):
        items = v.tolist() if hasattr(v, "tolist") else list(v)
        return [_toml_like(x) for x in items] if isinstance(items, list) else items
    return v


@functools.cache
def _keywords() -> tuple[frozenset, frozenset, frozenset]:
    """apply_overrides' flags, the [render] keys beyond them, and every keyword allowed."""
    import inspect

    flags = frozenset(p for p in inspect.signature(apply_overrides).parameters if p != "scene")
    render_keys = frozenset(RENDER_KEYS) - flags  # wireframe, point_size, ...
    allowed = flags | frozenset(MATERIAL_KEYWORDS) | {"lights", "ambient"} | render_keys
    return flags, render_keys, allowed


def keyword_overrides(scene: Scene, keywords: dict[str, Any], where: str = "render") -> Scene:
    """The Python API's keywords over a scene, checked with the scene file's rules and
    messages: apply_overrides' flags, material keys for every mesh (`color=` sets Cd and
    Ca), `lights=[Light or {"type", "direction"|"position", "intensity"}]`, `ambient=`.
    An unknown keyword is one line naming it and listing the allowed ones."""
    from viewer.scene import spec as sc

    flags, render_keys, allowed = _keywords()
    unknown = sorted(set(keywords) - allowed)
    if unknown:
        import difflib

        near = difflib.get_close_matches(str(unknown[0]), sorted(allowed), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise SceneError(
            f"{where}(): unknown keyword {unknown[0]!r} ({hint}allowed: "
            f"{', '.join(sorted(allowed))})"
        )
    for k, v in keywords.items():
        if _huge(v):  # float() of it is an OverflowError in every check below
            raise SceneError(f"{k}: a number beyond 64 bits, got {_shown(v)}")
    kw = dict(keywords)
    mat = {k: kw.pop(k) for k in MATERIAL_KEYWORDS if k in kw}
    lights = kw.pop("lights", None)
    ambient = kw.pop("ambient", None)
    rend = {k: _toml_like(kw.pop(k)) for k in render_keys if k in kw}
    s = apply_overrides(scene, **kw)
    c = sc._Ctx(f"{where}()")
    if rend:  # each checked as the [render] table's key, then set on the scene's render
        got = sc._render(c, rend)
        s = s.replace(render=dataclasses.replace(s.render, **{k: getattr(got, k) for k in rend}))
    if mat:
        table = {k: _toml_like(v) for k, v in mat.items() if k != "color"}
        if "color" in mat:
            table.setdefault("diffuse_color", _toml_like(mat["color"]))
            table.setdefault("ambient_color", _toml_like(mat["color"]))
        meshes = tuple(
            dataclasses.replace(m, material=sc._material(c, table, "material", m.material))
            for m in s.meshes
        )
        s = dataclasses.replace(s, meshes=meshes)
    if lights is not None:
        if isinstance(lights, (sc.Light, dict)):
            lights = [lights]
        if not isinstance(lights, (list, tuple)):
            raise SceneError(
                f"{where}(): lights: expected a Light, a dict or a list of them, "
                f"got {type(lights).__name__}"
            )
        parsed = []
        for i, light in enumerate(lights):
            if isinstance(light, sc.Light):
                light = {
                    "type": light.type,
                    ("direction" if light.type == "directional" else "position"): light.vector,
                    "intensity": light.intensity,
                }
            if not isinstance(light, dict):
                raise SceneError(
                    f"{where}(): lights[{i}]: expected a viewer Light or a dict, "
                    f"got {type(light).__name__}"
                )
            t = {k: _toml_like(v) for k, v in light.items()}
            parsed.append(sc._light(c, t, f"lights[{i}]"))
        s = dataclasses.replace(s, lights=tuple(parsed))
    if ambient is not None:
        s = dataclasses.replace(s, ambient=c.color(_toml_like(ambient), "ambient", intensity=True))
    return s


def _huge(v: Any, depth: int = 0) -> bool:
    """An int no float holds (as TOML, which stops at 64 bits, never gives), in `v` or the
    lists, tuples and dicts in it."""
    if isinstance(v, int) and not isinstance(v, bool):
        return not -(2**63) <= v < 2**63
    if depth < 4 and isinstance(v, (list, tuple)):
        return any(_huge(x, depth + 1) for x in v)
    if depth < 4 and isinstance(v, dict):
        return any(_huge(x, depth + 1) for x in v.values())
    return False


def as_scene(scene: Any) -> Scene:
    """A Scene; a scene or mesh file path; None (the built-in scene); a mesh in memory
    (viewer.Mesh, (vertices, faces), a trimesh object); or a list of meshes."""
    if isinstance(scene, Scene):
        return scene
    if scene is None or isinstance(scene, (str, Path)):
        return load(scene)
    if isinstance(scene, list):
        if not scene:
            raise SceneError("scene: an empty list of meshes; nothing to draw")
        many = len(scene) > 1
        return Scene(
            meshes=tuple(
                _spec_of(x, f"<mesh {i}>" if many else "<mesh>") for i, x in enumerate(scene)
            )
        )
    return Scene(meshes=(_spec_of(scene, "<mesh>"),))


@contextmanager
def naming(scene: Scene) -> Iterator[None]:
    """Errors found after parsing (camera fit, MSAA support) still name the scene file."""
    try:
        yield
    except SceneError as e:
        src = scene.source
        if src is None or str(e).startswith(f"{src}:"):
            raise
        raise SceneError(f"{src}: {e}") from None


# apply_overrides' keywords -> the flags of `viewer shot` and `viewer show` that give them
FLAG_NAMES = {
    "shading": "--shading",
    "size": "--size",
    "samples": "--samples",
    "eye": "--eye",
    "target": "--target",
    "up": "--up",
    "view": "--view",
    "fov": "--fov",
    "azimuth": "--azimuth",
    "elevation": "--elevation",
    "roll": "--roll",
    "zoom": "--zoom",
    "normals": "--normals",
    "crease_angle": "--crease-angle",
    "opacity": "--opacity",
    "side_files": "--side-files",
    "output": "--encoding",
    "debug_nonfinite": "--debug-nonfinite",
    **FIELD_FLAGS,
}


@contextmanager
def as_flags() -> Iterator[None]:
    """apply_overrides called with the command line's flags: its errors name the flag the
    user typed (`--crease-angle: must be in 0..180 degrees`), not the keyword
    (`crease_angle:`), which is the Python API's and the scene file's name."""
    try:
        yield
    except SceneError as e:
        msg = str(e)
        key = msg.split(":", 1)[0]
        if key not in FLAG_NAMES:
            raise
        raise SceneError(FLAG_NAMES[key] + msg[len(key) :]) from None


def check_meshes(scene: Scene) -> None:
    """A missing mesh is a scene error: name the scene file, the key and the mesh path."""
    for i, spec in enumerate(scene.meshes):
        if spec.data is not None:
            continue  # in memory: checked when it is built
        p = Path(spec.path)
        problem = None
        try:
            if p.is_dir():
                problem = "is a directory, not a mesh file"
            else:
                p.stat()
        except FileNotFoundError:
            problem = "no such mesh file"
        except OSError as e:  # a symlink loop, a name too long, a folder we may not enter
            problem = f"cannot open: {e.strerror}"
        if problem:
            key = "mesh.path" if len(scene.meshes) == 1 else f"mesh[{i}].path"
            where = f"{scene.source}: {key}: " if scene.source is not None else ""
            raise SceneError(f"{where}{describe(p)}: {problem}")


def up_flag(text: str) -> tuple[float, float, float] | str:
    """`--up`: X,Y,Z, x, y, z (or +z, -z), or auto (guessed from the shape)."""
    return "auto" if text.lower() == "auto" else vec3_flag(text)


up_flag.takes_negative = True  # type: ignore[attr-defined]  # cli: `--up -z` is its value


def add_view_flags(p: argparse.ArgumentParser) -> None:
    """`--up` and `--view`, the same for `viewer shot` and `viewer show`."""
    p.add_argument(
        "--up",
        type=up_flag,
        metavar="X,Y,Z|x|y|z|auto",
        help="up direction (default: the format's, glTF +Y, 3MF and STL +Z, COLLADA its "
        "up_axis, else +Y); y frames Y-up STL upright, z (+z) Z-up (CAD) meshes, -z upside "
        "down; auto guesses it from the shape (a flat part lies flat)",
    )
    p.add_argument(
        "--view",
        choices=VIEW_NAMES,
        help="where the framed eye looks from, relative to the up axis (default auto: turned "
        "30 degrees right of the front and raised 20)",
    )
    add_orbit_flags(p)


def view_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """apply_overrides' keywords from the flags `add_view_flags` added."""
    return {"up": getattr(args, "up", None), "view": getattr(args, "view", None)} | (
        orbit_overrides(args)
    )


def vec3_flag(text: str) -> tuple[float, float, float]:
    """X,Y,Z, or an axis: x, y, z, with an optional sign (f3d's `--up +z`, `--up -z`)."""
    axes = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    axis = text.lower().removeprefix("+")
    sign = -1.0 if axis.startswith("-") else 1.0
    axis = axis.removeprefix("-")
    if axis in axes and len(text) <= 2:
        return tuple(sign * c + 0.0 for c in axes[axis])  # type: ignore[return-value]
    parts = text.split(",")
    try:
        v = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, got {text!r}") from None
    if len(v) != 3 or not all(abs(x) < float("inf") for x in v):
        raise argparse.ArgumentTypeError(f"expected three finite numbers X,Y,Z, got {text!r}")
    return v


vec3_flag.takes_negative = True  # type: ignore[attr-defined]  # cli: `--eye -1,0,2` too


def size_flag(text: str) -> tuple[int, int]:
    try:
        w, h = (int(p) for p in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH (e.g. 800x600), got {text!r}") from None
    if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
        raise argparse.ArgumentTypeError(f"width and height must be in 1..{MAX_SIZE}, got {text!r}")
    return w, h


def add_mesh_flags(p: argparse.ArgumentParser) -> None:
    """The flags `viewer shot` and `viewer show` share about the meshes and the output
    encoding (see apply_overrides; `mesh_overrides` reads them back)."""
    p.add_argument(
        "--normals",
        choices=NORMALS,
        help="node normals: auto = the file's, else split at creases (default); "
        "node = the mean of all adjacent cells (the lecture's); file = the file's own",
    )
    p.add_argument(
        "--crease-angle",
        type=float,
        metavar="DEG",
        help="with --normals auto: split nodes where cells meet at more than DEG degrees",
    )
    p.add_argument(
        "--opacity",
        type=float,
        metavar="A",
        help="every mesh's opacity, 0..1 (below 1: drawn transparent, depth-peeled)",
    )
    p.add_argument(
        "--encoding",
        choices=OUTPUTS,
        help="pixel encoding: linear (the model's value), srgb, or auto (srgb for glTF)",
    )
    p.add_argument(
        "--side-files",
        type=Path,
        metavar="DIR",
        help="a folder the meshes' materials, textures and buffers may also come from "
        "(default: only each mesh file's own folder and below)",
    )
    add_field_flags(p)


def mesh_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """apply_overrides' keywords from the flags `add_mesh_flags` added."""
    return {
        "side_files": args.side_files,
        "normals": args.normals,
        "crease_angle": args.crease_angle,
        "opacity": getattr(args, "opacity", None),  # (a namespace made without the flag)
        "output": args.encoding,
        **field_flag_values(args),
    }
