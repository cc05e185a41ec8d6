"""Viewing: eye/target/up/fov -> view and projection matrices, in float64, with no GL.

Camera-relative rendering: nodes are uploaded relative to a scene origin (float64), and the
view matrix is composed with that offset on the CPU, so a unit mesh at 1e7 renders as well
as one at the origin. A framed eye is kept as the target plus an exact float64 offset, so it
never rounds onto a far-out target. Near and far are fitted to the scene's bounding sphere;
values float32 depth cannot draw are refused (docs/stiff.md, "Hostile values").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from viewer.errors import SceneError
from viewer.geometry.normals import MERGE_BITS
from viewer.rendering.framing import (
    FRAME_MARGIN,
    box_fit,
    centred_shift,
    corners_of,
    resolve_view,
    support_nodes,
)
from viewer.rendering.matrices import (
    look_at,
    norm3,
    orthographic,
    orthonormal_up,
    perspective,
)
from viewer.rendering.matrices import same3 as _same
from viewer.rendering.matrices import unit3 as _unit
from viewer.rendering.orbit import turned
from viewer.scene.cameracheck import EYE_ON_TARGET, fov_problem, same_point
from viewer.scene.spec import Camera

# The node fit keeps the farthest node within this multiple of the nearest's distance from
# the eye (a cube in the default view: 1.6; a cone seen apex-on would put the eye on it).
DEPTH_SPREAD = 3.0
# Perspective depth: a point at distance D from the eye gets the window depth 1 - near/D
# (far >> near), which the 24-bit depth buffer (and float32 clip z) rounds to the cleared
# 1.0 once D > about 2**24 near: it is then not drawn at all (measured on llvmpipe: a sphere
# whose far side is beyond 2**24 near loses its back, beyond 2**25 near all of it).
DEPTH_RATIO = 2.0**24
# An orthographic view height below this share of the scene radius is smaller than what
# float32 node positions (relative error 2**-24) can place: 2**-8 of the view.
MIN_HEIGHT_SHARE = 2.0**-16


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
    # (scale, dx, dy): the projected image scaled and moved in NDC, x' = scale x + dx,
    # y' = scale y + dy, to leave room for a figure (rendering/figures.py: the scalar bar)
    shrink: tuple[float, float, float] | None = None

    def _exact_offset(self) -> np.ndarray | None:
        """The offset, where it says more than eye - target (and is not stale: a
        dataclasses.replace of eye or target leaves it behind)."""
        o = self.offset
        if o is None:
            return None
        if not _same(self.target + o, self.eye):
            return None  # eye or target replaced since: the offset is stale
        if _same(self.eye - self.target, o):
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
        return f / norm3(f)

    def view_matrix(self, origin: np.ndarray | None = None) -> np.ndarray:
        """World (relative to `origin`) -> eye space, float64."""
        return look_at(
            self.eye_relative(origin),
            self.target - (origin if origin is not None else 0.0),
            self.up,
        )

    def projection_matrix(self) -> np.ndarray:
        if self.projection == "orthographic":
            m = orthographic(self.height, self.aspect, self.near, self.far)
        else:
            m = perspective(self.fov, self.aspect, self.near, self.far)
        if self.shrink is not None:
            s, dx, dy = self.shrink
            post = np.array([[s, 0, 0, dx], [0, s, 0, dy], [0, 0, 1, 0], [0, 0, 0, 1]], float)
            m = post @ m
        return m


def _check_position(centre: np.ndarray, radius: float) -> None:
    """Refuse a scene whose node coordinates float64 cannot hold where it lies."""
    pos = max(abs(x) for x in np.asarray(centre, np.float64).tolist()) + radius
    step = math.ulp(pos) if math.isfinite(pos) else float(np.spacing(pos))  # 0.2 us, not 3
    if step > radius * 2.0**-MERGE_BITS:
        raise SceneError(
            f"mesh.transform.translate: the scene (radius {radius:.3g}) lies {pos:.3g} from "
            f"the world origin, where float64 coordinates are {step:.3g} apart (more than "
            f"2^-{MERGE_BITS} of its radius): its nodes were rounded in the mesh file or the "
            "transform and its shape is lost; move it nearer the origin"
        )


def frame(
    cam: Camera,
    centre: np.ndarray,
    radius: float,
    aspect: float,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    points: Sequence[np.ndarray] | None = None,
) -> View:
    """Resolve a Camera against the scene's bounding box (`bounds`, (lo, hi)) and sphere,
    and with `points` (the meshes' nodes, float64 world) against what is drawn.

    Framing rule: target = the centre; the eye looks along the camera's view (resolve_view)
    from the nearest distance at which every node (`points`; without them every corner of the
    bounding box) lies in the view with FRAME_MARGIN (`fit = "box"`), the target moved across
    the view so that their projection is centred, or at which the sphere, enlarged by
    FRAME_MARGIN, fills the narrower field of view (`fit = "sphere"`, and always without
    `bounds`: with view "front" today's framing exactly). Near/far bracket the sphere, near =
    0.99 (d - r) and far = 1.01 (d + r), tightened to the fitted nodes or the box's corners
    (0.99 and 1.01 of their nearest and farthest depths), with near kept at least 1e-4 of far
    so the depth buffer keeps its precision.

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
    problem = fov_problem(fov)
    if problem:
        raise SceneError(f"camera: fov {problem}")
    half_v = math.radians(fov) / 2.0
    half_min = min(half_v, math.atan(math.tan(half_v) * aspect))
    offset = None  # eye - target, exact, for the framed eye
    corners = None  # the bounding box's corners relative to the target, when fitted to them
    box_height = 2.0 * FRAME_MARGIN * float(radius) / min(1.0, aspect)  # the sphere's
    if cam.eye is not None:
        eye = np.asarray(cam.eye, np.float64)
        if same_point(eye.tolist(), target.tolist()) or not norm3(eye - target) > 0:
            raise SceneError(EYE_ON_TARGET)
        rel = eye - target
    else:
        boxed = bounds is not None and cam.fit == "box"
        corners = corners_of(*bounds, target) if boxed and bounds is not None else None
        direction, up = resolve_view(cam, up, corners, aspect, bounds is not None, half_v)
        direction, up = turned(cam, direction, up, np.asarray(cam.up, np.float64))
        dist = FRAME_MARGIN * radius / math.sin(half_min)  # the sphere's
        fitted_nodes = False
        if corners is not None and points is not None:
            # Fit what is drawn, not its box: a cone's or an L's projected box is not
            # centred where the box's corners' projection is.
            free, ortho = cam.target is None, cam.projection == "orthographic"
            support = support_nodes(points, direction, up, half_v, aspect, free, ortho)
            if len(support):
                corners, fitted_nodes = support - target, True
        if corners is not None:
            # The box's fit where it is the tighter (the scene lies in both the box and the
            # sphere, so either keeps it in view; a sphere's box is looser than the sphere).
            free = cam.target is None  # a given target stays where it is
            d_box, shift, h_box, _, o_shift = box_fit(corners, direction, up, half_v, aspect, free)
            ortho = cam.projection == "orthographic"
            if fitted_nodes and not ortho:
                # Nodes on the view's axis fit at any depth in front of the eye (a cone's
                # apex turned to it would put the eye on the apex): the farthest node stays
                # within DEPTH_SPREAD times the nearest node's distance from the eye.
                z = corners @ direction
                z_near, z_far = float(z.max()), float(z.min())
                d_box = max(d_box, (DEPTH_SPREAD * z_near - z_far) / (DEPTH_SPREAD - 1.0))
                if free and 0.0 < d_box < dist:
                    assert points is not None  # fitted_nodes is set only with points
                    shift = centred_shift(
                        points, corners + target, target, direction, up, d_box, shift
                    )
            if ortho:
                shift = o_shift
            tighter = h_box < box_height if ortho else 0.0 < d_box < dist
            if not (tighter and d_box > 1e-9 * radius):
                corners = None
            else:
                if free:
                    target = target + shift
                    corners = corners - shift
                if ortho:
                    box_height = h_box
                else:
                    dist = d_box
        dist /= cam.zoom  # 1.0: exact
        box_height /= cam.zoom
        offset = direction * dist
        eye = target + offset  # rounded far from the origin; the offset stays exact
        lossless = _same(eye - target, offset)
        rel = eye - target if lossless else offset
    forward = -rel / norm3(rel)
    up = orthonormal_up(forward, up)
    c = np.asarray(centre, np.float64)
    # offset is set in the framed branch (cam.eye None), the only one that reads it
    to_centre = (
        c - eye if cam.eye is not None or lossless else (c - target) - cast(np.ndarray, offset)
    )
    d = float(np.dot(to_centre, forward))  # sphere centre depth
    framed = cam.eye is None
    fitted_far = 1.01 * (d + radius)
    fitted_near = 0.99 * (d - radius)
    if framed and corners is not None:  # the box's corners bracket the scene tighter
        depth = dist - corners @ direction
        fitted_far = min(fitted_far, 1.01 * float(depth.max()))
        fitted_near = max(fitted_near, 0.99 * float(depth.min()))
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
        dist_t = norm3(rel)
        if cam.eye is not None:
            height = 2.0 * dist_t * math.tan(half_v)
        elif corners is not None:  # the box's orthographic projection, with the margin
            height = box_height
        else:
            height = 2.0 * FRAME_MARGIN * radius / min(1.0, aspect) / cam.zoom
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
