"""The uniform contract on the CPU side: a mesh's material, lights and view -> the values
the shaders of `shaders/lighting.glsl` read, with constant products formed once in float64.

Hostile values stay finite on upload: products of constants are clamped to PRODUCT_LIMIT
(float32 would make 1e300 inf, and inf * 0 is NaN in the shader: black where white was
meant; the pixel clamps at 1 long before), light directions are normalised with scaling
(1e-200 and 1e200 components keep their direction), and a point light farther than
POINT_LIMIT from the scene origin is moved along its direction to that distance (where
float32 |L|^2 would overflow; from there its direction differs by less than extent/POINT_LIMIT).
"""

from __future__ import annotations

from collections.abc import Collection
from typing import TYPE_CHECKING, cast

import numpy as np

from viewer.rendering.frame import Frame
from viewer.rendering.matrices import unit_rows
from viewer.rendering.plan import Features
from viewer.scene.colors import RGB
from viewer.scene.spec import Light, Material

if TYPE_CHECKING:
    import moderngl

    from viewer.rendering.camera import View

WIRE_COLOR = (0.05, 0.05, 0.05)
NORMAL_COLOR = (1.0, 0.85, 0.0)
WIRE_DEPTH_BIAS = 2e-4  # the wireframe drawn just in front of its cells


# A large finite float32: products above it are uploaded as it (the pixel clamps at 1, and
# 24 lights times it stay finite). viewer/checking/model.py mirrors it.
PRODUCT_LIMIT = 1e30
# 2**62: |L|^2 of a point light stays below float32's 3.4e38 for scenes up to 1e16 across.
POINT_LIMIT = 2.0**62


def _limited(v: np.ndarray) -> np.ndarray:
    return np.minimum(v, PRODUCT_LIMIT)


def mat_bytes(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(m.T, dtype="f4").tobytes()


def uniform_values(
    features: Features,
    material: Material,
    frame: Frame,
    ambient: RGB,
    origin: np.ndarray,
    extent: float,
    lights: list[Light] | None = None,
) -> dict[str, object]:
    """The program's uniforms for one mesh (`lights` in the order of the light arrays).

    Products of constants (Ie + ka*Ca*Ia, Ii*kd*Cd,
    Ii*ks*Cs) are formed here once, in float64, so shaders spend their time on geometry.
    `features`: the plan's `features` (what its defines switch on)."""
    f = features
    # The colour varies over the mesh (node colours, a texture): the shader multiplies by
    # it per point, and Ca, Cd are factors on it (1 for the lecture's node colours).
    node_color = f.node_colored or f.textured
    Ia = np.asarray(ambient, np.float64)
    Ca = np.asarray(material.ambient_color, np.float64)
    Cd = np.asarray(material.diffuse_color, np.float64)
    base = np.zeros(3)
    with np.errstate(over="ignore"):  # inf products are limited below
        if f.emission and not f.emissive_textured:  # else per point
            base += np.asarray(material.emission, np.float64)
        if f.ambient and not node_color:
            base += material.ka * Ca * Ia
        kd_C = material.kd * Cd
        ks_C = material.ks * np.asarray(material.specular_color, np.float64)
        ka_Ia = material.ka * Ia * Ca if node_color else material.ka * Ia
    view = frame.view
    values: dict[str, object] = {
        "u_base": tuple(_limited(base)),
        "u_ka_Ia": tuple(_limited(ka_Ia)),
        "u_n": material.n,
        "u_eye": tuple(view.eye_relative(origin)),
        "u_to_viewer": tuple(-view.forward),
        "u_tiny2": (1e-7 * extent) ** 2,
        "u_texture": 0,  # texture unit 0 (the renderer binds the part's texture there)
        "u_emissive": 1,  # unit 1: the emissive map
        "u_emission": tuple(_limited(np.asarray(material.emission, np.float64))),
    }
    if lights is None:  # the plan compiles in only lights of non-zero intensity, in order
        lights = [light for light in frame.lights if any(x != 0 for x in light.intensity)]
    for kind, prefix in (("directional", "u_dir"), ("point", "u_point")):
        ls = [light for light in lights if light.type == kind]
        if not ls or not (f.dir_lights if kind == "directional" else f.point_lights):
            continue
        I = np.asarray([light.intensity for light in ls], np.float64)
        with np.errstate(over="ignore"):
            values[f"{prefix}_diffuse"] = _limited(I * kd_C).astype("f4").tobytes()
            values[f"{prefix}_specular"] = _limited(I * ks_C).astype("f4").tobytes()
        vec = np.asarray([light.vector for light in ls], np.float64)
        if kind == "directional":
            L = -unit_rows(vec)
            values["u_dir_L"] = L.astype("f4").tobytes()
        else:
            values["u_point_pos"] = point_positions(vec, origin).astype("f4").tobytes()
    return values


def point_positions(vec: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Point lights relative to the scene origin, those beyond POINT_LIMIT moved along their
    direction to it (float64; the direction survives positions up to 1.7e308)."""
    with np.errstate(over="ignore"):
        rel = np.asarray(vec, np.float64) - origin
        dist = np.linalg.norm(rel, axis=1, keepdims=True)
    far = ~(dist <= POINT_LIMIT)  # inf (overflowed) too
    if far.any():
        rel = np.where(far, unit_rows(rel) * POINT_LIMIT, rel)
    return rel


def write_uniforms(
    prog: moderngl.Program, values: dict[str, object], active: Collection[str] | None = None
) -> None:
    """Set the uniforms the program has active (the compiler drops unused ones); `active`:
    their names, if known (`name in prog` scans the program's members)."""
    if active is None:
        active = frozenset(prog)
    for name, v in values.items():
        if name in active:
            uniform = cast("moderngl.Uniform", prog[name])  # values name uniforms only
            if isinstance(v, bytes):
                uniform.write(v)
            else:
                uniform.value = v


def texture_transform_values(
    features: Features,
    texture: tuple[float, ...] | None,
    emissive: tuple[float, ...] | None,
) -> dict[str, object]:
    """The rows of each map's UV transform (glTF KHR_texture_transform, on v-up UVs:
    geometry/gltfextras.py) for the programs that compile it in."""
    f = features
    out: dict[str, object] = {}
    for on, prefix, m in (
        (f.texture_transform, "u_texture", texture),
        (f.emissive_transform, "u_emissive", emissive),
    ):
        if on and m is not None:
            out[f"{prefix}_u"] = tuple(float(x) for x in m[:3])
            out[f"{prefix}_v"] = tuple(float(x) for x in m[3:6])
    return out


def alpha_cutoff(cutoff: float, alpha: float) -> dict[str, object]:
    """glTF MASK: T.a * alpha < cutoff, as T.a < cutoff / alpha (alpha 0: nothing drawn)."""
    return {"u_alpha_cutoff": cutoff / alpha if alpha else 2.0}


def mark_values(
    node_colored: bool, diffuse: RGB, point_size: float, view: View, origin: np.ndarray
) -> dict[str, object]:
    """Points and lines: disc size, the viewer's side for lit points, the unlit colour."""
    return {
        "u_point_size": float(point_size),
        "u_facing_eye": tuple(view.eye_relative(origin)),
        "u_facing_dir": tuple(-view.forward),
        "u_unlit": (1.0, 1.0, 1.0) if node_colored else tuple(diffuse),
    }


def view_values(view: View, origin: np.ndarray, mvp_b: bytes) -> dict[str, object]:
    """The view's own uniforms, set per frame over the view-free ones."""
    return {
        "u_eye": tuple(view.eye_relative(origin)),
        "u_to_viewer": tuple(-view.forward),
        "u_mvp": mvp_b,
    }


VIEW_NAMES = ("u_eye", "u_to_viewer")  # the view's uniforms in uniform_values' values


def overlay_values(kind: str) -> dict[str, object]:
    """The lines program's colour and depth bias for an overlay ("wire" or "normals")."""
    if kind == "wire":
        return {"u_color": WIRE_COLOR, "u_depth_bias": WIRE_DEPTH_BIAS}
    return {"u_color": NORMAL_COLOR, "u_depth_bias": 0.0}


def pass_values(view: View, origin: np.ndarray) -> dict[str, object]:
    """The passes program's matrices (rendering/passes.py): mvp and the view matrix."""
    vm = view.view_matrix(origin)
    return {"u_mvp": mat_bytes(view.projection_matrix() @ vm), "u_view": mat_bytes(vm)}
