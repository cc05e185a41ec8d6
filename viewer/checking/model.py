"""The lecture's illumination model in numpy (float64): the independent reference.

Written from the definition, not from the GLSL: tests and `viewer accuracy` evaluate it on
points and normals they compute themselves (ray casts of exact surfaces or of the mesh).
"""

from __future__ import annotations

import numpy as np

from viewer.scene.spec import Light, Material

RGB = tuple[float, float, float]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def illuminate(
    P: np.ndarray,
    N: np.ndarray,
    V: np.ndarray,
    material: Material,
    ambient: RGB,
    lights: tuple[Light, ...] | list[Light],
    Ca: np.ndarray | None = None,
    Cd: np.ndarray | None = None,
) -> np.ndarray:
    """I (unclamped, float64, shape (..., 3)) at points P with unit normals N, unit V to the eye.

    `Ca`/`Cd` (shape (..., 3)) replace the material colours (per-node colours from a file).
    """
    P = np.asarray(P, np.float64)
    N = np.asarray(N, np.float64)
    V = np.asarray(V, np.float64)
    m = material
    Ca = np.asarray(m.ambient_color if Ca is None else Ca, np.float64)
    Cd = np.asarray(m.diffuse_color if Cd is None else Cd, np.float64)
    Cs = np.asarray(m.specular_color, np.float64)
    I = np.zeros(np.broadcast_shapes(P.shape, N.shape), np.float64)
    I = I + np.asarray(m.emission) + m.ka * Ca * np.asarray(ambient)
    for light in lights:
        if light.type == "directional":
            L = np.broadcast_to(-_unit(np.asarray(light.vector, np.float64)), I.shape)
        else:
            L = _unit(np.asarray(light.vector, np.float64) - P)
        ndl = np.sum(N * L, axis=-1, keepdims=True)
        lit = ndl > 0
        R = 2.0 * ndl * N - L
        rv = np.clip(np.sum(R * V, axis=-1, keepdims=True), 0.0, None)
        spec = np.ones_like(rv) if m.n == 0 else rv**m.n
        term = m.kd * Cd * np.maximum(ndl, 0.0) + m.ks * Cs * spec
        I = I + np.asarray(light.intensity) * np.where(lit, term, 0.0)
    return I


def to_pixels(I: np.ndarray) -> np.ndarray:
    """pixel = round(255 * clamp(I, 0, 1))."""
    return np.rint(255.0 * np.clip(I, 0.0, 1.0)).astype(np.uint8)
