"""Viewing: eye/target/up/fov -> view and projection matrices, in float64, with no GL.

Camera-relative rendering: nodes are uploaded relative to a scene origin (float64), and the
view matrix is composed with that offset on the CPU, so a unit mesh at 1e7 renders as well
as one at the origin. A framed eye is kept as the target plus an exact float64 offset, so it
never rounds onto a far-out target. Near and far are fitted to the scene's bounding sphere;
values float32 depth cannot draw are refused (docs/stiff.md, "Hostile values").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from viewer.errors import SceneError, warn
from viewer.geometry.normals import MERGE_BITS
from viewer.scene.spec import Camera, Light

# Default framing: the bounding sphere fills the narrower field of view with this margin.
FRAME_MARGIN = 1.05
# Perspective depth: a point at distance D from the eye gets the window depth 1 - near/D
# (far >> near), which the 24-bit depth buffer (and float32 clip z) rounds to the cleared
# 1.0 once D > about 2**24 near: it is then not drawn at all (measured on llvmpipe: a sphere
# whose far side is beyond 2**24 near loses its back, beyond 2**25 near all of it).
DEPTH_RATIO = 2.0**24
# An orthographic view height below this share of the scene radius is smaller than what
# float32 node positions (relative error 2**-24) can place: 2**-8 of the view.
MIN_HEIGHT_SHARE = 2.0**-16


def unit_rows(v: np.ndarray) -> np.ndarray:
    """v / |v| along the last axis in float64, for any finite non-zero rows: where |v| would
    under- or overflow (components of 1e-200 or 1e200) the row is divided by its largest
    |component| first, so the direction survives; elsewhere it is the plain v / |v|,
    bit-identical to it. Zero rows give NaN (callers refuse them before)."""
    v = np.asarray(v, np.float64)
    with np.errstate(over="ignore", under="ignore"):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = (n > 1e-150) & (n < 1e150)
    out = v / np.where(ok, n, 1.0)
    if not ok.all():
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.abs(v).max(axis=-1, keepdims=True)
            s = v / m
            out = np.where(ok, out, s / np.linalg.norm(s, axis=-1, keepdims=True))
    return out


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
    # eye - target, exact in float64, where the eye was framed: far from the world origin
    # `eye` itself is rounded (at 1e20 doubles are 16384 apart) and may even equal target.
    offset: np.ndarray | None = None

    def _exact_offset(self) -> np.ndarray | None:
        """The offset, where it says more than eye - target (and is not stale: a
        dataclasses.replace of eye or target leaves it behind)."""
        o = self.offset
        if o is None:
            return None
        if not np.array_equal(self.target + o, self.eye):
            return None  # eye or target replaced since: the offset is stale
        if np.array_equal(self.eye - self.target, o):
            return None  # lossless: the plain difference is the same number
        return o

    def eye_relative(self, origin: np.ndarray | None = None) -> np.ndarray:
        """eye - origin in float64, from the exact offset where the eye was rounded."""
        o = self._exact_offset()
        if origin is None:
            origin = np.zeros(3)
        if o is not None:
            return (self.target - origin) + o
        return self.eye - origin

    @property
    def forward(self) -> np.ndarray:
        o = self._exact_offset()
        f = -o if o is not None else self.target - self.eye
        return f / np.linalg.norm(f)

    def view_matrix(self, origin: np.ndarray | None = None) -> np.ndarray:
        """World (relative to `origin`) -> eye space, float64."""
        return look_at(
            self.eye_relative(origin),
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


def _check_position(centre: np.ndarray, radius: float) -> None:
    """Refuse a scene whose node coordinates float64 cannot hold where it lies."""
    pos = float(np.abs(np.asarray(centre, np.float64)).max()) + radius
    step = float(np.spacing(pos))
    if step > radius * 2.0**-MERGE_BITS:
        raise SceneError(
            f"mesh.transform.translate: the scene (radius {radius:.3g}) lies {pos:.3g} from "
            f"the world origin, where float64 coordinates are {step:.3g} apart (more than "
            f"2^-{MERGE_BITS} of its radius): its nodes were rounded in the mesh file or the "
            "transform and its shape is lost; move it nearer the origin"
        )


def frame(cam: Camera, centre: np.ndarray, radius: float, aspect: float) -> View:
    """Resolve a Camera against the scene's bounding sphere.

    Framing rule: target = sphere centre; the eye looks along the default direction from
    a distance at which the sphere, enlarged by FRAME_MARGIN, fills the narrower field of view.
    Near/far bracket the sphere: near = 0.99 (d - r), far = 1.01 (d + r), with near kept at
    least 1e-4 of far (the eye inside the sphere) so the depth buffer keeps its precision.

    Refused (one line naming the key): a scene float64 cannot place (see _check_position);
    with the framed eye, a given far in front of the scene or a given near beyond it (a given
    eye may look anywhere: nothing_visible warns); a near so small that the scene reaches
    beyond DEPTH_RATIO * near (float32 depth draws nothing there); an orthographic height
    below MIN_HEIGHT_SHARE of the radius.
    """
    if not math.isfinite(aspect) or aspect <= 0:
        raise SceneError("camera: the image size must be positive")
    radius = float(radius) if radius > 0 else 1.0
    _check_position(centre, radius)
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
    offset = None  # eye - target, exact, for the framed eye
    if cam.eye is not None:
        eye = np.asarray(cam.eye, np.float64)
        if np.array_equal(eye, target) or not np.linalg.norm(eye - target) > 0:
            raise SceneError("camera: eye equals target; the view direction is undefined")
        rel = eye - target
    else:
        dist = FRAME_MARGIN * radius / math.sin(half_min)
        offset = default_direction(up) * dist
        eye = target + offset  # rounded far from the origin; the offset stays exact
        lossless = np.array_equal(eye - target, offset)
        rel = eye - target if lossless else offset
    forward = -rel / np.linalg.norm(rel)
    up = orthonormal_up(forward, up)
    c = np.asarray(centre, np.float64)
    to_centre = c - eye if cam.eye is not None or lossless else (c - target) - offset
    d = float(np.dot(to_centre, forward))  # sphere centre depth
    framed = cam.eye is None
    fitted_far = 1.01 * (d + radius)
    fitted_near = 0.99 * (d - radius)
    if framed and cam.far is not None and cam.far <= d - radius:
        raise SceneError(
            f"camera.far: {cam.far:g} is in front of the scene, which begins {d - radius:.6g} "
            f"from the framed eye (the fitted near is {fitted_near:.6g}); nothing would be "
            "drawn"
        )
    if framed and cam.near is not None and cam.near >= d + radius:
        raise SceneError(
            f"camera.near: {cam.near:g} is beyond the scene, which ends {d + radius:.6g} from "
            f"the framed eye (the fitted far is {fitted_far:.6g}); nothing would be drawn"
        )
    far = cam.far if cam.far is not None else fitted_far
    if far <= 0:
        far = radius  # the scene is behind the eye: nothing to see, but valid matrices
    if cam.near is not None:
        near = float(cam.near)
        if cam.far is None and far <= near:
            far = 2.0 * near  # a near plane beyond the scene: nothing to see, valid matrices
    else:
        # A given far beyond the scene does not push near past it (far = 1e30: near 1e26).
        reach = min(far, fitted_far) if fitted_far > 0 else far
        near = max(fitted_near, reach * 1e-4)
        if near >= far:  # a given far plane in front of the scene
            near = far * 1e-4
    if near >= far:
        raise SceneError(f"camera: near ({near:g}) must be less than far ({far:g})")
    if cam.projection != "orthographic":
        reach = min(far, d + radius)
        if reach > DEPTH_RATIO * near:
            raise SceneError(
                f"camera.near: {near:g} is too small for the depth buffer: the scene reaches "
                f"{reach:.6g} from the eye, beyond 2^24 near ({DEPTH_RATIO * near:.3g}), where "
                f"float32 depth rounds to the far plane and nothing is drawn; give near >= "
                f"{reach / DEPTH_RATIO:.3g}"
            )
    if cam.height is not None:
        height = float(cam.height)
    else:
        # The orthographic framing shows what the perspective framing shows at the target.
        dist_t = float(np.linalg.norm(rel))
        height = (
            2.0 * FRAME_MARGIN * radius / min(1.0, aspect)
            if cam.eye is None
            else 2.0 * dist_t * math.tan(half_v)
        )
    if cam.projection == "orthographic" and not height >= MIN_HEIGHT_SHARE * radius:
        given = "" if cam.height is not None else " (fitted: 2 |target - eye| tan(fov/2))"
        raise SceneError(
            f"camera.height: {height:g}{given} is below 2^-16 of the scene radius "
            f"({radius:.3g}): float32 node positions cannot be placed within such a view; "
            f"give height >= {MIN_HEIGHT_SHARE * radius:.3g}"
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
        offset=offset,
    )


def default_lights(view: View) -> tuple[Light, ...]:
    """One white directional light over the eye's shoulder: it travels along (-1,-1,-1) in
    eye coordinates (from the upper right, behind the viewer, towards the scene)."""
    f = view.forward
    r = np.cross(f, view.up)
    d = -r - view.up + f
    d = d / np.linalg.norm(d)
    return (Light("directional", tuple(float(x) for x in d), (1.0, 1.0, 1.0)),)


def nothing_visible(
    view: View,
    spheres: list[tuple[np.ndarray, float]],
    pixels_high: int | None = None,
) -> str | None:
    """Why no pixel can show the scene, or None: every bounding sphere (centre, radius) lies
    wholly behind the eye, in front of near, beyond far or outside a side plane, or (with
    `pixels_high`, the image height) projects to less than a pixel. One line, for a warning
    ("nothing visible: ..."); None says only that something may be visible."""
    reasons = []
    for centre, radius in spheres:
        r = float(radius)
        c = np.asarray(centre, np.float64)
        x, y, z = view.view_matrix(c)[:3, 3]  # the centre in eye space (camera-relative)
        depth = -float(z)
        why = None
        if depth + r <= 0:
            why = f"the scene is behind the eye ({-depth:.3g} behind it, radius {r:.3g})"
        elif depth + r <= view.near:
            why = f"the scene ends {depth + r:.3g} from the eye, before near ({view.near:g})"
        elif depth - r >= view.far:
            why = f"the scene begins {depth - r:.3g} from the eye, beyond far ({view.far:g})"
        elif view.projection == "orthographic":
            hh, hw = view.height / 2.0, view.height * view.aspect / 2.0
            if abs(x) - hw >= r or abs(y) - hh >= r:
                why = "the scene is outside the view (orthographic sides)"
            elif pixels_high and 2.0 * r / view.height * pixels_high < 1.0:
                px = 2.0 * r / view.height * pixels_high
                why = f"the scene is {px:.3g} pixels across (height {view.height:g})"
        else:
            hv = math.radians(view.fov) / 2.0
            hh = math.atan(math.tan(hv) * view.aspect)
            zz = float(z)
            outside = (
                float(y) * math.cos(hv) + zz * math.sin(hv) >= r
                or -float(y) * math.cos(hv) + zz * math.sin(hv) >= r
                or float(x) * math.cos(hh) + zz * math.sin(hh) >= r
                or -float(x) * math.cos(hh) + zz * math.sin(hh) >= r
            )
            if outside:
                why = "the scene is outside the field of view"
            elif pixels_high and depth > r:
                px = math.tan(math.asin(r / depth)) / math.tan(hv) * pixels_high
                if px < 1.0:
                    why = f"the scene is {px:.3g} pixels across ({depth:.3g} from the eye)"
        if why is None:
            return None
        reasons.append(why)
    if not reasons:
        return None
    return "nothing visible: " + reasons[0] + ("" if len(reasons) == 1 else " (every mesh)")
