"""The library surface: what the CLI does, in one call from Python."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from . import renderer as _r
from .errors import SceneError
from .scene import SHADINGS, Scene, load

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
        if not (1 <= w <= 16384 and 1 <= h <= 16384):
            raise SceneError(f"size: width and height must be in 1..16384, got {w}x{h}")
        render_kw["width"], render_kw["height"] = int(w), int(h)
    if samples is not None:
        if samples < 0:
            raise SceneError(f"samples: must be >= 0, got {samples}")
        render_kw["samples"] = int(samples)
    if background != "keep":
        render_kw["background"] = background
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


class Renderer(_r.Renderer):
    """A headless renderer that keeps its context: render many scenes or frames to arrays.

        with Renderer() as r:
            img = r.render("mesh.ply", shading="flat", size=(640, 480))
    """

    def render(self, scene: Scene | str | Path | None = None, shading: str | None = None,
               frame: _r.Frame | None = None, **overrides: Any) -> np.ndarray:
        s = apply_overrides(as_scene(scene), **overrides)
        return super().render(s, shading=shading, frame=frame)

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def render(scene: Scene | str | Path | None = None, *, backend: str = "auto",
           **overrides: Any) -> np.ndarray:
    """Scene, scene file or mesh file -> (H, W, 3) uint8 pixels, row 0 at the top."""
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
