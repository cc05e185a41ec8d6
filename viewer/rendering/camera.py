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

import numpy as np

from viewer.errors import SceneError, warn
from viewer.geometry.normals import MERGE_BITS

# Named here too: callers outside rendering/ (and tests) read them as camera's.
from viewer.rendering.lights import FILL_LIGHT, KEY_LIGHT, default_lights  # noqa: F401
from viewer.rendering.upright import FORMAT_UP, guess_up, world_up  # noqa: F401
from viewer.rendering.visible import nothing_visible  # noqa: F401
from viewer.scene.spec import FOV_RANGE, Camera

# Default framing: the bounding box's projection (or, with fit = "sphere", the bounding
# sphere) fills the field of view with this margin.
FRAME_MARGIN = 1.05
# The default view ("auto"): turned this far from the front towards the right and raised
# this far above the horizon, both about the up axis (docs/scene.md, "camera.view").
DEFAULT_AZIMUTH = 30.0
DEFAULT_ELEVATION = 20.0
# "auto" turns further where the default leaves the box's projection under this share of the
# frame (a long rod seen from the side fills ~8%): azimuths and elevations, searched in order.
AUTO_MIN_FILL = 0.25
AUTO_AZIMUTHS = (30.0, 45.0, 55.0, 65.0, 75.0, -30.0, -45.0, -55.0, -65.0, -75.0)
AUTO_ELEVATIONS = (20.0, 30.0, 40.0, 50.0, 60.0)
# Named views: (azimuth, elevation) about the up axis; top and bottom look along it.
VIEWS = {
    "front": (0.0, 0.0),
    "back": (180.0, 0.0),
    "right": (90.0, 0.0),
    "left": (-90.0, 0.0),
    "top": (0.0, 90.0),
    "bottom": (0.0, -90.0),
    "iso": (45.0, math.degrees(math.atan(1.0 / math.sqrt(2.0)))),  # along a cube's diagonal
}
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
            return orthographic(self.height, self.aspect, self.near, self.far)
        return perspective(self.fov, self.aspect, self.near, self.far)


def norm3(v: np.ndarray) -> float:
    """np.linalg.norm of a vector, bit for bit (it is sqrt(v.dot(v))), without its general
    machinery: 0.4 against 1.7 us, a dozen times a frame on an orbit."""
    return math.sqrt(v.dot(v))


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """np.array_equal of two 3-vectors, as Python floats compare them (the same IEEE
    equality: -0.0 equals 0.0, NaN nothing): 0.6 against 2.5 us, several a frame."""
    return a.tolist() == b.tolist()


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = norm3(v)
    if not math.isfinite(n) or n == 0.0:
        raise SceneError(f"camera: {what} is zero or not finite")
    return v / n


def orthonormal_up(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """`up` made perpendicular to `forward`; if they are parallel, a fallback axis is used."""
    u = up - forward * float(np.dot(up, forward))
    if norm3(u) <= 1e-9 * norm3(up):
        for axis in (
            np.array([0.0, 1.0, 0.0]),
            np.array([0.0, 0.0, 1.0]),
            np.array([1.0, 0.0, 0.0]),
        ):
            u = axis - forward * float(np.dot(axis, forward))
            if norm3(u) > 0.5:
                warn(
                    "camera: up is parallel to the view direction; using "
                    f"[{axis[0]:g}, {axis[1]:g}, {axis[2]:g}] instead"
                )
                break
    return u / norm3(u)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of two 3-vectors, bit for bit (the same products and differences in
    float64), without its general-shape machinery: 2 us against 30 us a call, once per
    frame on an orbit."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


_IDENTITY4 = np.eye(4)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    f = _unit(np.asarray(target, np.float64) - eye, "the view direction (target - eye)")
    u = orthonormal_up(f, np.asarray(up, np.float64))
    r = cross3(f, u)
    m = _IDENTITY4.copy()  # np.eye(4) is 4 us, a copy 0.5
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


def view_direction(up: np.ndarray, azimuth: float, elevation: float) -> tuple:
    """(from the target towards the eye, the picture's up), unit, for a view turned `azimuth`
    degrees from the front (default_direction) towards the right and raised `elevation`
    degrees towards `up`. Straight above or below, the picture's up is the back (the front
    of the scene at the bottom of the picture) or the front."""
    u = up / np.linalg.norm(up)
    f = default_direction(u)
    if azimuth == 0.0 and elevation == 0.0:
        return f, up  # the front, bit for bit today's framed direction
    r = np.cross(u, f)
    if abs(elevation) >= 90.0:
        return (u, -f) if elevation > 0 else (-u, f)
    a, e = math.radians(azimuth), math.radians(elevation)
    d = math.cos(e) * (math.cos(a) * f + math.sin(a) * r) + math.sin(e) * u
    return d / np.linalg.norm(d), u


def _corners(lo: np.ndarray, hi: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The bounding box's 8 corners relative to the target (float64)."""
    a, b = np.asarray(lo, np.float64) - target, np.asarray(hi, np.float64) - target
    return np.array([[x, y, z] for x in (a[0], b[0]) for y in (a[1], b[1]) for z in (a[2], b[2])])


def _hull_area(p: np.ndarray) -> float:
    """Area of the convex hull of a few 2-D points (monotone chain)."""
    pts = sorted(set(map(tuple, np.round(p, 12))))
    if len(pts) < 3:
        return 0.0

    def half(seq: list) -> list:
        out: list = []
        for q in seq:
            while len(out) >= 2:
                (x1, y1), (x2, y2) = out[-2], out[-1]
                if (x2 - x1) * (q[1] - y1) - (y2 - y1) * (q[0] - x1) > 0:
                    break
                out.pop()
            out.append(q)
        return out

    hull = half(pts)[:-1] + half(pts[::-1])[:-1]
    x, y = np.array(hull).T
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _basis(d: np.ndarray, pic_up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(right, up) of the picture for a view from direction `d` (target towards the eye)."""
    u = orthonormal_up(d, pic_up) if abs(float(np.dot(d, pic_up))) < 1 - 1e-9 else pic_up
    return np.cross(u, d), u


def box_fit(
    corners: np.ndarray,
    d: np.ndarray,
    pic_up: np.ndarray,
    half_v: float,
    aspect: float,
    free: bool = True,
) -> tuple[float, np.ndarray, float, float, np.ndarray]:
    """Fit the view from direction `d` to the box's corners (relative to the target):
    (eye distance, the target's shift across the view, the orthographic height, the share of
    the frame the perspective projection covers, the orthographic projection's shift). The
    distance is the nearest at which every corner lies in the frustum with FRAME_MARGIN: with
    the target `free` to move, once the
    projection is centred (per axis D >= (max(x + t z) - min(x - t z)) / 2t, and the shift
    the middle of what is then allowed); else about the target (D >= z + |x| / t). The
    orthographic height and its shift likewise centre the orthographic projection."""
    r, u = _basis(d, pic_up)
    x, y, z = corners @ r, corners @ u, corners @ d
    tv = math.tan(half_v) / FRAME_MARGIN
    th = tv * aspect
    if free:
        hi_x, lo_x = float((x + th * z).max()), float((x - th * z).min())
        hi_y, lo_y = float((y + tv * z).max()), float((y - tv * z).min())
        dist = max((hi_x - lo_x) / (2.0 * th), (hi_y - lo_y) / (2.0 * tv))
        a = 0.5 * ((hi_x - th * dist) + (lo_x + th * dist))
        b = 0.5 * ((hi_y - tv * dist) + (lo_y + tv * dist))
        ox, oy = 0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())
        height = FRAME_MARGIN * max(float(np.ptp(y)), float(np.ptp(x)) / aspect)
    else:
        dist = float(np.max(np.maximum(z + np.abs(x) / th, z + np.abs(y) / tv)))
        a = b = ox = oy = 0.0
        height = 2.0 * FRAME_MARGIN * max(float(np.abs(y).max()), float(np.abs(x).max()) / aspect)
    depth = dist - z
    fill = 0.0
    if dist > 0 and depth.min() > 0:
        px, py = (x - a) / depth, (y - b) / depth
        fill = _hull_area(np.stack([px, py], 1)) / (4.0 * th * tv * FRAME_MARGIN**2)
    return dist, a * r + b * u, height, fill, ox * r + oy * u


def support_nodes(
    points: Sequence[np.ndarray],
    d: np.ndarray,
    pic_up: np.ndarray,
    half_v: float,
    aspect: float,
    free: bool = True,
    ortho: bool = False,
) -> np.ndarray:
    """The few nodes (at most 6 a mesh, float64 world) that fix what frame() takes from
    box_fit for the view from direction `d` exactly as all of `points` would: it reads only
    the largest or smallest values of linear functions of the points, each attained at a node:
    the depth z always; perspective with the target `free` to move x + t z (max), x - t z
    (min), y + t z (max), y - t z (min); about a given target z +- x/t, z +- y/t (max);
    orthographic x and y (max and min). One (k, 3) x (3, N) product and the arg-extremes of
    its rows (docs/scene.md, "Framing", gives the cost)."""
    r, u = _basis(d, pic_up)
    tv = math.tan(half_v) / FRAME_MARGIN
    th = tv * aspect
    if ortho:
        rows, top, low = [d, r, u], [0, 1, 2], [0, 1, 2]
    elif free:
        rows, top, low = [d, r + th * d, r - th * d, u + tv * d, u - tv * d], [0, 1, 3], [0, 2, 4]
    else:
        rows = [d, d + r / th, d - r / th, d + u / tv, d - u / tv]
        top, low = [0, 1, 2, 3, 4], [0]
    g = np.stack(rows)
    picked = []
    for p in points:
        p = np.asarray(p, np.float64)
        if len(p) == 0:
            continue
        f = g @ p.T  # (k, N), rows contiguous: their arg-extremes are plain scans
        ids = {int(f[k].argmax()) for k in top} | {int(f[k].argmin()) for k in low}
        picked.append(p[sorted(ids)])
    return np.concatenate(picked) if picked else np.zeros((0, 3))


def centred_shift(
    points: Sequence[np.ndarray],
    support: np.ndarray,
    target: np.ndarray,
    d: np.ndarray,
    pic_up: np.ndarray,
    dist: float,
    shift: np.ndarray,
) -> np.ndarray:
    """The shift across the view (from `target`, the eye `dist` along `d`) that centres the
    perspective projection of every node: per picture axis e, the root a of
    max_i p_i(a) + min_i p_i(a) = 0 with p_i(a) = (x_i - a) / (dist - z_i). box_fit's shift
    (the middle of the shifts that keep every node in view) is that root only on the axis the
    fit is tight on; on the other, nodes at different depths leave the projection off-centre
    (a leaning mast: 13% of the frame). The root lies between box_fit's allowed shifts, where
    every node stays in view. Solved on `support` (bisection), then checked against every node:
    a node beyond the projected extremes found (the largest of x + s z for the extreme's
    slope s) joins the support and the root is solved again (one or two passes of two
    functions over the nodes for the loose side; the tight side is left as it is)."""
    r, u = _basis(d, pic_up)
    axes = (r, u)
    rel = support - target
    a = [float(shift @ e) for e in axes]
    # On the side the fit is tight on, box_fit's shift centres already: the support holds
    # that side's extremes (every node within them), at exactly -t and +t. Only the others.
    active = []
    for k, e in enumerate(axes):
        p = (rel @ e - a[k]) / (dist - rel @ d)
        if abs(float(p.max() + p.min())) > 1e-12 * float(p.max() - p.min()):
            active.append(k)
    for _ in range(8):
        if not active:
            break
        depth = dist - rel @ d
        rows, bound = [], []
        for k in active:
            xs = rel @ axes[k]
            # F(a) = max + min decreases in a: F >= 0 at the smallest x (every p_i >= 0),
            # F <= 0 at the largest.
            lo, hi = float(xs.min()), float(xs.max())
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if mid in (lo, hi):
                    break
                p = (xs - mid) / depth
                if p.max() + p.min() > 0:
                    lo = mid
                else:
                    hi = mid
            a[k] = 0.5 * (lo + hi)
            p = (xs - a[k]) / depth
            # Every node's p_i is within [s_lo, s_hi] iff x + s_hi z <= a + s_hi dist and
            # x + s_lo z >= a + s_lo dist.
            for s_ in (float(p.max()), float(p.min())):
                rows.append(axes[k] + s_ * d)
                bound.append(a[k] + s_ * dist)
        g = np.stack(rows)  # one pass of two functions an axis over the nodes
        found = []
        for pts in points:
            pts = np.asarray(pts, np.float64)
            if len(pts) == 0:
                continue
            f = g @ pts.T
            for j in range(len(rows)):
                q = pts[int(f[j].argmax() if j % 2 == 0 else f[j].argmin())] - target
                val = float(q @ g[j])
                beyond = val - bound[j] if j % 2 == 0 else bound[j] - val
                if beyond > 1e-12 * (abs(bound[j]) + dist):
                    found.append(q)
        if not found:
            break
        rel = np.concatenate([rel, found])
    return a[0] * r + a[1] * u


def resolve_view(
    cam: Camera,
    up: np.ndarray,
    corners: np.ndarray | None,
    aspect: float,
    boxed: bool,
    half_v: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(from the target towards the eye, the picture's up) for a framed camera: its named view,
    or "auto": the default turned and raised view, turned further for a box (`corners`) it
    would leave under AUTO_MIN_FILL of the frame. Without a box at all (`boxed` False: callers
    that know only the bounding sphere, such as `viewer accuracy`), "auto" is "front"."""
    name = cam.view
    if name != "auto":
        if name not in VIEWS:
            raise SceneError(f"camera.view: expected auto or one of {', '.join(VIEWS)}")
        return view_direction(up, *VIEWS[name])
    if not boxed:
        return view_direction(up, 0.0, 0.0)
    best = view_direction(up, DEFAULT_AZIMUTH, DEFAULT_ELEVATION)
    if corners is None:
        return best
    fill = box_fit(corners, *best, half_v, aspect)[3]
    if fill >= AUTO_MIN_FILL:
        return best
    diag = float(np.linalg.norm(corners.max(axis=0) - corners.min(axis=0)))
    for el in AUTO_ELEVATIONS:
        for az in AUTO_AZIMUTHS:
            cand = view_direction(up, az, el)
            dist, shift, _, f = box_fit(corners, *cand, half_v, aspect)[:4]
            # Not so near that perspective distorts it: the eye at least half the box's
            # diagonal from its nearest corner.
            if f > fill + 1e-9 and dist - float((corners @ cand[0]).max()) >= 0.5 * diag:
                best, fill = cand, f
    return best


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
    if not FOV_RANGE[0] <= fov <= FOV_RANGE[1]:
        raise SceneError(
            f"camera: fov must be in {FOV_RANGE[0]:g}..{FOV_RANGE[1]:g} degrees, got {fov:g}"
        )
    half_v = math.radians(fov) / 2.0
    half_min = min(half_v, math.atan(math.tan(half_v) * aspect))
    offset = None  # eye - target, exact, for the framed eye
    corners = None  # the bounding box's corners relative to the target, when fitted to them
    box_height = 2.0 * FRAME_MARGIN * float(radius) / min(1.0, aspect)  # the sphere's
    if cam.eye is not None:
        eye = np.asarray(cam.eye, np.float64)
        if _same(eye, target) or not norm3(eye - target) > 0:
            raise SceneError("camera: eye equals target; the view direction is undefined")
        rel = eye - target
    else:
        boxed = bounds is not None and cam.fit == "box"
        corners = _corners(*bounds, target) if boxed else None
        direction, up = resolve_view(cam, up, corners, aspect, bounds is not None, half_v)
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
        offset = direction * dist
        eye = target + offset  # rounded far from the origin; the offset stays exact
        lossless = _same(eye - target, offset)
        rel = eye - target if lossless else offset
    forward = -rel / norm3(rel)
    up = orthonormal_up(forward, up)
    c = np.asarray(centre, np.float64)
    to_centre = c - eye if cam.eye is not None or lossless else (c - target) - offset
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
            height = 2.0 * FRAME_MARGIN * radius / min(1.0, aspect)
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
