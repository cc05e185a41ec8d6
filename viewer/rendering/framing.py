"""Framing: where a framed eye looks from and how far it stands. The named views and "auto"
(turned further where the default view leaves a long shape small), the bounding box's fit
(distance, the target's shift across the view, the orthographic height, the share of the
frame covered), the few nodes that fix that fit exactly as all of them would, and the shift
that centres every node's perspective projection. `camera.frame` applies them (docs/scene.md,
"Framing").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from viewer.errors import SceneError
from viewer.rendering.matrices import orthonormal_up
from viewer.scene.spec import Camera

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


def view_direction(
    up: np.ndarray, azimuth: float, elevation: float
) -> tuple[np.ndarray, np.ndarray]:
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


def corners_of(lo: np.ndarray, hi: np.ndarray, target: np.ndarray) -> np.ndarray:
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
