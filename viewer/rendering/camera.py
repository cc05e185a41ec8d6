"""Viewing: eye/target/up/fov -> view and projection matrices, in float64, with no GL.

Camera-relative rendering: nodes are uploaded relative to a scene origin (float64), and the
view matrix is composed with that offset on the CPU, so a unit mesh at 1e7 renders as well
as one at the origin. Near and far are fitted to the scene's bounding sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from viewer.errors import SceneError, warn
from viewer.scene.spec import Camera, Light

# Default framing: the bounding sphere fills the narrower field of view with this margin.
FRAME_MARGIN = 1.05


@dataclass(frozen=True)
class View:
    """A fully resolved camera, float64 throughout."""

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov: float
    projection: str
    near: float
    far: float
    height: float  # orthographic view height (world units)
    aspect: float

    @property
    def forward(self) -> np.ndarray:
        f = self.target - self.eye
        return f / np.linalg.norm(f)

    def view_matrix(self, origin: np.ndarray | None = None) -> np.ndarray:
        """World (relative to `origin`) -> eye space, float64."""
        return look_at(
            self.eye - (origin if origin is not None else 0.0),
            self.target - (origin if origin is not None else 0.0),
            self.up,
        )

    def projection_matrix(self) -> np.ndarray:
        if self.projection == "orthographic":
            return orthographic(self.height, self.aspect, self.near, self.far)
        return perspective(self.fov, self.aspect, self.near, self.far)


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n == 0.0:
        raise SceneError(f"camera: {what} is zero or not finite")
    return v / n


def orthonormal_up(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """`up` made perpendicular to `forward`; if they are parallel, a fallback axis is used."""
    u = up - forward * float(np.dot(up, forward))
    if np.linalg.norm(u) <= 1e-9 * np.linalg.norm(up):
        for axis in (
            np.array([0.0, 1.0, 0.0]),
            np.array([0.0, 0.0, 1.0]),
            np.array([1.0, 0.0, 0.0]),
        ):
            u = axis - forward * float(np.dot(axis, forward))
            if np.linalg.norm(u) > 0.5:
                warn(
                    "camera: up is parallel to the view direction; using "
                    f"[{axis[0]:g}, {axis[1]:g}, {axis[2]:g}] instead"
                )
                break
    return u / np.linalg.norm(u)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    f = _unit(np.asarray(target, np.float64) - eye, "the view direction (target - eye)")
    u = orthonormal_up(f, np.asarray(up, np.float64))
    r = np.cross(f, u)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = t / aspect
    m[1, 1] = t
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(height: float, aspect: float, near: float, far: float) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = 2.0 / (height * aspect)
    m[1, 1] = 2.0 / height
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def default_direction(up: np.ndarray) -> np.ndarray:
    """From the target towards the eye: +z for y-up scenes, -y (a front view) for z-up."""
    up = up / np.linalg.norm(up)
    if abs(up[2]) > 0.9:
        return np.array([0.0, -1.0, 0.0]) * (1.0 if up[2] > 0 else -1.0)
    d = np.array([0.0, 0.0, 1.0])
    d = d - up * float(np.dot(d, up))
    if np.linalg.norm(d) < 1e-6:
        d = np.array([1.0, 0.0, 0.0]) - up * float(up[0])
    return d / np.linalg.norm(d)


def frame(cam: Camera, centre: np.ndarray, radius: float, aspect: float) -> View:
    """Resolve a Camera against the scene's bounding sphere.

    Framing rule: target = sphere centre; the eye looks along the default direction from
    a distance at which the sphere, enlarged by FRAME_MARGIN, fills the narrower field of view.
    Near/far bracket the sphere: near = 0.99 (d - r), far = 1.01 (d + r), with near kept at
    least 1e-4 of far (the eye inside the sphere) so the depth buffer keeps its precision.
    """
    if not math.isfinite(aspect) or aspect <= 0:
        raise SceneError("camera: the image size must be positive")
    radius = float(radius) if radius > 0 else 1.0
    up = _unit(np.asarray(cam.up, np.float64), "up")
    target = (
        np.asarray(cam.target, np.float64)
        if cam.target is not None
        else np.asarray(centre, np.float64)
    )
    fov = float(cam.fov)
    if not 0.0 < fov < 180.0:
        raise SceneError(f"camera: fov must be in (0, 180) degrees, got {fov:g}")
    half_v = math.radians(fov) / 2.0
    half_min = min(half_v, math.atan(math.tan(half_v) * aspect))
    if cam.eye is not None:
        eye = np.asarray(cam.eye, np.float64)
    else:
        dist = FRAME_MARGIN * radius / math.sin(half_min)
        eye = target + default_direction(up) * dist
    if np.array_equal(eye, target) or not np.linalg.norm(eye - target) > 0:
        if cam.eye is None:
            raise SceneError(
                "camera: the target is too far out to place the eye from "
                "(float64 cannot separate them)"
            )
        raise SceneError("camera: eye equals target; the view direction is undefined")
    forward = (target - eye) / np.linalg.norm(target - eye)
    up = orthonormal_up(forward, up)
    d = float(np.dot(np.asarray(centre, np.float64) - eye, forward))  # sphere centre depth
    far = cam.far if cam.far is not None else 1.01 * (d + radius)
    if far <= 0:
        far = radius  # the scene is behind the eye: nothing to see, but valid matrices
    if cam.near is not None:
        near = float(cam.near)
        if cam.far is None and far <= near:
            far = 2.0 * near  # a near plane beyond the scene: nothing to see, valid matrices
    else:
        near = max(0.99 * (d - radius), far * 1e-4)
        if near >= far:  # a given far plane in front of the scene
            near = far * 1e-4
    if near >= far:
        raise SceneError(f"camera: near ({near:g}) must be less than far ({far:g})")
    if cam.height is not None:
        height = float(cam.height)
    else:
        # The orthographic framing shows what the perspective framing shows at the target.
        dist_t = float(np.linalg.norm(target - eye))
        height = (
            2.0 * FRAME_MARGIN * radius / min(1.0, aspect)
            if cam.eye is None
            else 2.0 * dist_t * math.tan(half_v)
        )
    return View(
        eye=eye,
        target=target,
        up=up,
        fov=fov,
        projection=cam.projection,
        near=float(near),
        far=float(far),
        height=height,
        aspect=aspect,
    )


def default_lights(view: View) -> tuple[Light, ...]:
    """One white directional light over the eye's shoulder: it travels along (-1,-1,-1) in
    eye coordinates (from the upper right, behind the viewer, towards the scene)."""
    f = view.forward
    r = np.cross(f, view.up)
    d = -r - view.up + f
    d = d / np.linalg.norm(d)
    return (Light("directional", tuple(float(x) for x in d), (1.0, 1.0, 1.0)),)
