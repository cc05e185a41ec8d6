"""The camera helpers (scene/orbit.py) applied to a view's direction: azimuth about the up
axis, then elevation towards it, then roll about the view axis, each a rigid turn of the
camera (its direction and its picture's up together), in float64."""

from __future__ import annotations

import math

import numpy as np

from viewer.scene.spec import Camera


def rotate(v: np.ndarray, axis: np.ndarray, degrees: float) -> np.ndarray:
    """`v` turned `degrees` right-handedly about the unit `axis` (Rodrigues' formula)."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    return v * c + np.cross(axis, v) * s + axis * float(np.dot(axis, v)) * (1.0 - c)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def has_helpers(cam: Camera) -> bool:
    """Whether the camera's helpers move it from the view it names or fits."""
    return (cam.azimuth, cam.elevation, cam.roll, cam.zoom) != (0.0, 0.0, 0.0, 1.0)


def turned(
    cam: Camera, direction: np.ndarray, pic_up: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(direction, picture's up) of a view from `direction` (target towards the eye, unit)
    turned by the camera's azimuth (about the scene's `up`: towards the right, as the named
    views turn), elevation (towards `up`, about the picture's right) and roll (about the
    view axis: the camera's up turns counterclockwise as the viewer sees it, the picture
    clockwise). Without helpers, the inputs unchanged, bit for bit."""
    if cam.azimuth == 0.0 and cam.elevation == 0.0 and cam.roll == 0.0:
        return direction, pic_up
    d = np.asarray(direction, np.float64)
    pu = _unit(np.asarray(pic_up, np.float64))
    # the picture's up, orthogonal to the view axis (the fitter orthonormalises it the same)
    pu = _unit(pu - d * float(np.dot(pu, d)))
    u = _unit(np.asarray(up, np.float64))
    if cam.azimuth != 0.0:
        d, pu = rotate(d, u, cam.azimuth), rotate(pu, u, cam.azimuth)
    if cam.elevation != 0.0:
        right = _unit(np.cross(pu, d))  # the picture's right (forward = -d)
        d, pu = rotate(d, right, -cam.elevation), rotate(pu, right, -cam.elevation)
    if cam.roll != 0.0:
        pu = rotate(pu, d, cam.roll)
    return _unit(d), _unit(pu)
