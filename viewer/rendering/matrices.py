"""Vectors and matrices for viewing, float64 and bit-identical to numpy's general calls:
unit rows that survive under- and overflow, the look-at (world -> eye) matrix, perspective and
orthographic projections. The small 3-vector helpers exist because the orbit calls them a
dozen times a frame, where numpy's general machinery costs several times the arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from viewer.errors import SceneError, warn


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


def norm3(v: np.ndarray) -> float:
    """np.linalg.norm of a vector, bit for bit (it is sqrt(v.dot(v))), without its general
    machinery: 0.4 against 1.7 us, a dozen times a frame on an orbit."""
    return math.sqrt(v.dot(v))


def same3(a: np.ndarray, b: np.ndarray) -> bool:
    """np.array_equal of two 3-vectors, as Python floats compare them (the same IEEE
    equality: -0.0 equals 0.0, NaN nothing): 0.6 against 2.5 us, several a frame."""
    return a.tolist() == b.tolist()


def unit3(v: np.ndarray, what: str) -> np.ndarray:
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
    f = unit3(np.asarray(target, np.float64) - eye, "the view direction (target - eye)")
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
