"""The library surface: what the CLI does, in one call from Python."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from . import renderer as _r
from .errors import SceneError
from .colors import parse_color
from .scene import MAX_SIZE, PROJECTIONS, SHADINGS, Scene, load

Vec3 = tuple[float, float, float]


def apply_overrides(scene: Scene, *, shading: str | None = None, size: tuple[int, int] | None = None,
                    samples: int | None = None, eye: Vec3 | None = None,
                    target: Vec3 | None = None, up: Vec3 | None = None, fov: float | None = None,
                    projection: str | None = None, background: Any = "keep",
                    debug_nonfinite: bool | None = None) -> Scene:
    """Flags override the scene (the CLI's --shading, --size, ... in Python)."""
    render_kw: dict[str, Any] = {}
    if shading is not None:
        if shading not in SHADINGS:
            raise SceneError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
        render_kw["shading"] = shading
    if size is not None:
        w, h = size
        if not (1 <= w <= MAX_SIZE and 1 <= h <= MAX_SIZE):
            raise SceneError(f"size: width and height must be in 1..{MAX_SIZE}, got {w}x{h}")
        render_kw["width"], render_kw["height"] = int(w), int(h)
    if samples is not None:
        if isinstance(samples, bool) or int(samples) != samples or samples < 0:
            raise SceneError(f"samples: must be an integer >= 0, got {samples!r}")
        render_kw["samples"] = int(samples)
    if background != "keep":
        render_kw["background"] = None if background in (None, "none") else \
            parse_color(background, "background")
    if projection is not None and projection not in PROJECTIONS:
        raise SceneError(f"projection: expected one of {', '.join(PROJECTIONS)}, "
                         f"got {projection!r}")
    if debug_nonfinite is not None:
        render_kw["debug_nonfinite"] = debug_nonfinite
    cam_kw: dict[str, Any] = {}
    for k, v in (("eye", eye), ("target", target), ("up", up), ("fov", fov),
                 ("projection", projection)):
        if v is not None:
            cam_kw[k] = tuple(float(x) for x in v) if isinstance(v, (tuple, list)) else v
    if fov is not None and not 0.0 < float(fov) < 180.0:
        raise SceneError(f"fov: must be in (0, 180) degrees, got {fov:g}")
    if up is not None and not any(up):
        raise SceneError("up: must not be the zero vector")
    camera = dataclasses.replace(scene.camera, **cam_kw) if cam_kw else scene.camera
    if camera.eye is not None and camera.target is not None and camera.eye == camera.target:
        raise SceneError("camera: eye equals target; the view direction is undefined")
    rend = dataclasses.replace(scene.render, **render_kw) if render_kw else scene.render
    return dataclasses.replace(scene, camera=camera, render=rend)


def as_scene(scene: Scene | str | Path | None) -> Scene:
    return scene if isinstance(scene, Scene) else load(scene)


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


def check_meshes(scene: Scene) -> None:
    """A missing mesh is a scene error: name the scene file, the key and the mesh path."""
    for i, spec in enumerate(scene.meshes):
        p = Path(spec.path)
        problem = "no such mesh file" if not p.exists() else \
            "is a directory, not a mesh file" if p.is_dir() else None
        if problem:
            key = "mesh.path" if len(scene.meshes) == 1 else f"mesh[{i}].path"
            where = f"{scene.source}: {key}: " if scene.source is not None else ""
            raise SceneError(f"{where}{p}: {problem}")


class Renderer(_r.Renderer):
    """A headless renderer that keeps its context: render many scenes or frames to arrays.

        with Renderer() as r:
            img = r.render("mesh.ply", shading="flat", size=(640, 480))

    Programs are compiled once per variant (`r.programs.compiled`), meshes uploaded once.
    A frame drawn again with unchanged material and lights uses a program with those values
    compiled in (`freeze_after` draws in a row; 0: never), which is faster per pixel.
    """

    def __init__(self, ctx=None, backend: str = "auto", freeze_after: int = 2) -> None:
        self._owns_ctx = ctx is None  # a context we made is ours to release
        super().__init__(ctx, backend, freeze_after=freeze_after)

    def release(self) -> None:
        """Free the uploads and targets, and the context too if this renderer made it."""
        super().release()
        ctx, self._owns_ctx = (self.ctx if self._owns_ctx else None), False
        if ctx is not None:
            loader = (getattr(ctx, "extra", None) or {}).get("osmesa_loader")
            ctx.release()
            if loader is not None:
                loader.release()

    def make_current(self) -> None:
        """Several renderers may live in one process: draw into this one's context."""
        self.ctx.__enter__()  # moderngl makes the context current; we never "exit" it

    def check_scene(self, scene: Scene, samples_flag: bool = False) -> None:
        """What only the context can say: is the MSAA count supported?"""
        try:
            self.check_samples(scene.render.samples)
        except SceneError as e:
            if samples_flag:
                raise SceneError(str(e).replace("render.samples:", "--samples:", 1)) from None
            with naming(scene):
                raise

    def render(self, scene: Scene | str | Path | None = None, shading: str | None = None,
               frame: _r.Frame | None = None, **overrides: Any) -> np.ndarray:
        """(H, W, 3) uint8, row 0 at the top; (H, W, 4) when the background is "none"."""
        s = apply_overrides(as_scene(scene), shading=shading, **overrides)
        self.make_current()
        with naming(s):
            check_meshes(s)
            self.check_scene(s, samples_flag="samples" in overrides)
            return super().render(s, frame=frame)

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def render(scene: Scene | str | Path | None = None, *, backend: str = "auto",
           **overrides: Any) -> np.ndarray:
    """Scene, scene file or mesh file -> (H, W, 3) uint8 pixels, row 0 at the top.

    Creates and releases a context per call; keep a `Renderer` for many frames.
    """
    with Renderer(backend=backend) as r:
        return r.render(scene, **overrides)


def resolved_scene(scene: Scene, frame: _r.Frame) -> Scene:
    """The scene with its camera and lights made explicit: re-renders to the same pixels."""
    from .scene import Camera

    v = frame.view
    camera = Camera(eye=tuple(map(float, v.eye)), target=tuple(map(float, v.target)),
                    up=tuple(map(float, v.up)), fov=v.fov, projection=v.projection,
                    near=v.near, far=v.far, height=v.height)
    meshes = scene.meshes
    if frame.materials:
        meshes = tuple(dataclasses.replace(m, material=mat)
                       for m, mat in zip(scene.meshes, frame.materials))
    return dataclasses.replace(scene, camera=camera, lights=tuple(frame.lights), meshes=meshes,
                               render=dataclasses.replace(scene.render, shading=frame.shading))
