"""Frame state: what may change from frame to frame (`Frame`: view, lights, shading,
toggled terms), resolved from a scene and its loaded meshes. No GL: the window, the
screenshot and the checking tools resolve frames here and hand them to the renderer.
The meshes a frame is resolved from (`Loaded`) come from viewer/geometry/loading.py.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from viewer.rendering import camera as cam
from viewer.rendering.lights import default_lights
from viewer.rendering.plan import Terms
from viewer.rendering.upright import world_up
from viewer.scene.spec import Camera, Light, Scene, Vec3

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded


@dataclass(frozen=True)
class Frame:
    """Everything that may change from frame to frame (the window's state)."""

    view: cam.View
    lights: tuple[Light, ...]
    shading: str
    terms: Terms = Terms()
    materials: tuple | None = None  # per-mesh Material override (window's n, ks keys)


def resolve_frame(
    scene: Scene, loaded: Loaded, shading: str | None = None, camera: Camera | None = None
) -> Frame:
    """The scene's initial frame: its camera's up made concrete (the format's, or guessed),
    framed on the bounding box and its lights resolved. `camera`: instead of the scene's
    (the scene with it, without making that scene)."""
    r = scene.render
    camera = scene.camera if camera is None else camera
    camera = world_up(camera, [m.path for m in scene.meshes], loaded.bounds)
    points, radius = loaded.points, loaded.radius
    if r.bounds and loaded.bounds is not None:  # --bounds: the whole box in view too, by
        lo, hi = loaded.bounds  # both fits: its corners with the nodes, a sphere about them
        corners = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)])
        points = [*points, corners]
        radius = max(radius, float(np.linalg.norm(corners - loaded.centre, axis=1).max()))
    view = cam.frame(camera, loaded.centre, radius, r.width / r.height, loaded.bounds, points)
    lights = scene.lights if scene.lights is not None else default_lights(view)
    return Frame(view=view, lights=tuple(lights), shading=shading or r.shading)


def resolved_scene(scene: Scene, frame: Frame) -> Scene:
    """The scene with its camera and lights made explicit: re-renders to the same pixels."""
    v = frame.view
    camera = Camera(  # the view's eye, target and up are 3-vectors
        eye=cast(Vec3, tuple(map(float, v.eye))),
        target=cast(Vec3, tuple(map(float, v.target))),
        up=cast(Vec3, tuple(map(float, v.up))),
        fov=v.fov,
        projection=v.projection,
        near=v.near,
        far=v.far,
        height=v.height,
        up_from="given",  # the resolved up, not the format's again
    )
    meshes = scene.meshes
    if frame.materials:
        meshes = tuple(
            dataclasses.replace(m, material=mat)
            for m, mat in zip(scene.meshes, frame.materials, strict=True)
        )
    return dataclasses.replace(
        scene,
        camera=camera,
        lights=tuple(frame.lights),
        meshes=meshes,
        render=dataclasses.replace(scene.render, shading=frame.shading),
    )
