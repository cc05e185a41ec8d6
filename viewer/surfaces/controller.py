"""The window's camera controller: orbit, pan and zoom about a target, in float64, no GL.

A turntable: orbiting turns the eye about the scene camera's `up` axis through the target
and tilts it about the view's right axis, stopping short of the poles so `up` never becomes
parallel to the view direction. Every view it makes goes through `camera.frame` with an
explicit eye and target, so near and far are fitted to the bounding sphere by the very rule
`viewer shot` uses. `reset` returns the framing view object itself: bit-identical pixels.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pyrr import quaternion as quat

from viewer.rendering import camera as cam
from viewer.scene.spec import Camera

ORBIT_RAD_PER_PX = math.radians(0.4)
ZOOM_STEP = 1.1  # one scroll notch moves the eye 1/1.1 of the way (or 1.1x away)
POLE_MARGIN = math.radians(0.5)  # the tilt stops this far from the up axis
MIN_DISTANCE = 1e-4  # of the bounding radius


def _turn(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by `angle` about the unit `axis`, as a float64 quaternion (pyrr)."""
    return quat.create_from_axis_rotation(axis, angle, dtype=np.float64)


class Controller:
    """Holds the current view and the framing it resets to; every method returns the view."""

    def __init__(
        self,
        camera: Camera,
        centre: np.ndarray,
        radius: float,
        aspect: float,
        bounds: tuple | None = None,
        points: list | None = None,
    ) -> None:
        self.camera = camera
        self.centre = np.asarray(centre, np.float64)
        self.radius = float(radius) if radius > 0 else 1.0
        self.bounds = bounds  # the scene's (lo, hi): the home view fits it as shot's does
        self.points = points  # its nodes: the home view fits their projection as shot's does
        self.home = cam.frame(camera, self.centre, self.radius, aspect, bounds, points)
        self.view = self.home

    @property
    def world_up(self) -> np.ndarray:
        up = np.asarray(self.camera.up, np.float64)
        return up / np.linalg.norm(up)

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.view.eye - self.view.target))

    def _make(
        self,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        projection: str | None = None,
        height: float | None = None,
        aspect: float | None = None,
    ) -> cam.View:
        v = self.view
        c = dataclasses.replace(
            self.camera,
            eye=tuple(eye),
            target=tuple(target),
            up=tuple(self.world_up),
            projection=projection or v.projection,
            height=v.height if height is None else height,
        )
        self.view = cam.frame(c, self.centre, self.radius, v.aspect if aspect is None else aspect)
        return self.view

    def orbit(self, dx_px: float, dy_px: float) -> cam.View:
        """Drag the scene: right turns it right (the eye goes left), down shows its top."""
        v, up = self.view, self.world_up
        turn = _turn(up, -dx_px * ORBIT_RAD_PER_PX)
        offset = quat.apply_to_vector(turn, v.eye - v.target)
        cos_polar = float(np.dot(offset, up)) / float(np.linalg.norm(offset))
        polar = math.acos(max(-1.0, min(1.0, cos_polar)))
        new = max(POLE_MARGIN, min(math.pi - POLE_MARGIN, polar - dy_px * ORBIT_RAD_PER_PX))
        # cross(view up, offset) equals cross(world up, offset) and never vanishes.
        axis = np.cross(quat.apply_to_vector(turn, v.up), offset)
        if new != polar:
            offset = quat.apply_to_vector(_turn(axis / np.linalg.norm(axis), new - polar), offset)
        return self._make(v.target + offset, v.target)

    def world_per_pixel(self, viewport_h: float) -> float:
        """World units per window pixel at the target's depth."""
        v = self.view
        if v.projection == "orthographic":
            return v.height / viewport_h
        return 2.0 * self.distance * math.tan(math.radians(v.fov) / 2.0) / viewport_h

    def pan(self, dx_px: float, dy_px: float, viewport_h: float) -> cam.View:
        """The point under the cursor at the target's depth follows the cursor."""
        v = self.view
        right = np.cross(v.forward, v.up)
        shift = (-dx_px * right + dy_px * v.up) * self.world_per_pixel(viewport_h)
        return self._make(v.eye + shift, v.target + shift)

    def zoom(self, steps: float) -> cam.View:
        """Positive steps move the eye towards the target (and narrow an orthographic view)."""
        v = self.view
        f = ZOOM_STEP ** (-steps)
        d = max(self.distance * f, MIN_DISTANCE * self.radius)
        f = d / self.distance
        return self._make(v.target - v.forward * d, v.target, height=v.height * f)

    def toggle_projection(self) -> cam.View:
        """Orthographic keeps what perspective shows at the target's depth (and back)."""
        v = self.view
        if v.projection == "orthographic":
            return self._make(v.eye, v.target, projection="perspective")
        h = 2.0 * self.distance * math.tan(math.radians(v.fov) / 2.0)
        return self._make(v.eye, v.target, projection="orthographic", height=h)

    def resize(self, aspect: float) -> cam.View:
        """A new window shape: same eye and vertical extent; the framing is redone for it."""
        if aspect != self.view.aspect:
            at_home = self.view is self.home
            self.home = cam.frame(
                self.camera, self.centre, self.radius, aspect, self.bounds, self.points
            )
            self.view = self.home if at_home else dataclasses.replace(self.view, aspect=aspect)
        return self.view

    def rebound(
        self,
        camera: Camera,
        centre: np.ndarray,
        radius: float,
        bounds: tuple | None = None,
        points: list | None = None,
    ) -> cam.View:
        """The scene was reloaded: keep the view, refit near/far, reframe the home view."""
        self.camera, self.centre = camera, np.asarray(centre, np.float64)
        self.radius = float(radius) if radius > 0 else 1.0
        self.bounds, self.points = bounds, points
        self.home = cam.frame(camera, self.centre, self.radius, self.view.aspect, bounds, points)
        return self._make(self.view.eye, self.view.target)

    def reset(self) -> cam.View:
        self.view = self.home
        return self.view
