"""The lecture's illumination model in numpy (float64): the independent reference.

Written from the definition, not from the GLSL: tests and `viewer accuracy` evaluate it on
points and normals they compute themselves (ray casts of exact surfaces or of the mesh).
"""

from __future__ import annotations

import numpy as np

from viewer.scene.spec import Light, Material

RGB = tuple[float, float, float]


# The renderer uploads products of constants (Ii*kd*Cd, Ii*ks*Cs, ka*Ia, Ie + ka*Ca*Ia) no
# larger than this (viewer/rendering/uniforms.py, PRODUCT_LIMIT: float32 would make them inf
# and inf * 0 NaN); the model limits them the same way, so a lit pixel saturates alike.
PRODUCT_LIMIT = 1e30


def _unit(v: np.ndarray) -> np.ndarray:
    """v / |v| (zero stays zero); rows whose |v| under- or overflows (1e-200, 1e200 per
    component) are scaled by their largest |component| first, so the direction survives."""
    with np.errstate(over="ignore", under="ignore"):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
    out = np.divide(v, n, out=np.zeros_like(v), where=n > 0)
    bad = ~((n > 1e-150) & (n < 1e150)) & (np.abs(v).max(axis=-1, keepdims=True) > 0)
    if bad.any():
        m = np.abs(v).max(axis=-1, keepdims=True)
        s = np.divide(v, m, out=np.zeros_like(v), where=m > 0)
        k = np.linalg.norm(s, axis=-1, keepdims=True)
        out = np.where(bad, np.divide(s, k, out=np.zeros_like(s), where=k > 0), out)
    return out


def _limited(v: np.ndarray) -> np.ndarray:
    return np.minimum(v, PRODUCT_LIMIT)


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
    with np.errstate(over="ignore"):
        base = np.asarray(m.emission) + m.ka * Ca * np.asarray(ambient)
    I = I + (_limited(base) if not np.all(base <= PRODUCT_LIMIT) else base)
    for light in lights:
        if light.type == "directional":
            L = np.broadcast_to(-_unit(np.asarray(light.vector, np.float64)), I.shape)
        else:
            L = _unit(np.asarray(light.vector, np.float64) - P)
        ndl = np.sum(N * L, axis=-1, keepdims=True)
        lit = ndl > 0
        R = 2.0 * ndl * N - L
        rv = np.clip(np.sum(R * V, axis=-1, keepdims=True), 0.0, None)
        with np.errstate(under="ignore"):
            spec = np.ones_like(rv) if m.n == 0 else rv**m.n
        Ii = np.asarray(light.intensity, np.float64)
        with np.errstate(over="ignore"):
            kd_I, ks_I = Ii * m.kd * Cd, Ii * m.ks * Cs
        if np.all(kd_I <= PRODUCT_LIMIT) and np.all(ks_I <= PRODUCT_LIMIT):
            term = m.kd * Cd * np.maximum(ndl, 0.0) + m.ks * Cs * spec
            I = I + Ii * np.where(lit, term, 0.0)
        else:  # the renderer's limited products (unlimited, inf * 0 would be NaN there)
            term = _limited(kd_I) * np.maximum(ndl, 0.0) + _limited(ks_I) * spec
            I = I + np.where(lit, term, 0.0)
    return I


def encode(c: np.ndarray, output: str = "linear") -> np.ndarray:
    """The output encoding of values in 0..1 (shaders/output_frag.glsl): the identity, or
    the sRGB transfer function (IEC 61966-2-1), in float64."""
    if output != "srgb":
        return c
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def to_pixels(I: np.ndarray, output: str = "linear") -> np.ndarray:
    """pixel = round(255 * encode(clamp(I, 0, 1)))."""
    return np.rint(255.0 * encode(np.clip(I, 0.0, 1.0), output)).astype(np.uint8)
