"""What a glTF material's JSON says that trimesh does not keep: `KHR_texture_transform` on
each texture (offset, rotation, scale, texCoord), the texture's own `texCoord`, and
`KHR_materials_emissive_strength`.

trimesh loads a material's images but not its textureInfo objects, so the material's JSON is
found again (`json_material`: the one matching of JSON materials to trimesh's) and read
here, its exact colour factors too (`factors`). Texture transforms are returned as the 2 x 3
affine matrix acting on the project's UVs (v up, as readers.py turns glTF's top-left origin
into), so that the shaders apply it to the UVs they already have (docs/materials.md).
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

# (our FileMaterial's map, the glTF textureInfo key, where it sits in the material JSON)
TEXTURE_KEYS = ("baseColorTexture", "emissiveTexture")
# Transform values beyond this are not a texture placement (float32 UVs lose every texel).
LIMIT = 1e6
Affine = tuple[float, float, float, float, float, float]  # rows of a 2 x 3 matrix
# v' = 1 - v: glTF's UVs (origin top left) to the project's (v up) and back; an involution.
_FLIP = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 1.0]])


def _numbers(value: Any, n: int, default: tuple[float, ...]) -> tuple[float, ...]:
    try:
        a = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        return default
    ok = a.size == n and np.isfinite(a).all() and np.abs(a).max(initial=0.0) <= LIMIT
    return tuple(float(x) for x in a) if ok else default


def _extension(holder: dict, name: str) -> dict | None:
    exts = holder.get("extensions")
    ext = exts.get(name) if isinstance(exts, dict) else None
    return ext if isinstance(ext, dict) else None


def transform_matrix(ext: dict) -> np.ndarray:
    """KHR_texture_transform's 3 x 3 matrix T * R * S on glTF's UVs (the specification's
    definition: rotation counter-clockwise in UV space, about the UV origin)."""
    ox, oy = _numbers(ext.get("offset"), 2, (0.0, 0.0))
    sx, sy = _numbers(ext.get("scale"), 2, (1.0, 1.0))
    (r,) = _numbers(ext.get("rotation"), 1, (0.0,))
    c, s = math.cos(r), math.sin(r)
    T = np.array([[1.0, 0.0, ox], [0.0, 1.0, oy], [0.0, 0.0, 1.0]])
    R = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    S = np.array([[sx, 0.0, 0.0], [0.0, sy, 0.0], [0.0, 0.0, 1.0]])
    return T @ R @ S


def texture_info(material: dict | None, key: str) -> tuple[Affine | None, int]:
    """(the transform on the project's UVs, or None for none; the texCoord set it reads)
    of the material's textureInfo `key` (glTF's UVs are flipped on reading, so the matrix
    is F M F with F: v -> 1 - v)."""
    if not isinstance(material, dict):
        return None, 0
    holder = material.get("pbrMetallicRoughness") if key == "baseColorTexture" else material
    info = holder.get(key) if isinstance(holder, dict) else None
    if not isinstance(info, dict):
        return None, 0
    coord = info.get("texCoord", 0)
    coord = coord if type(coord) is int else 0
    ext = _extension(info, "KHR_texture_transform")
    if ext is None:
        return None, coord
    if type(ext.get("texCoord")) is int:  # the extension's texCoord overrides
        coord = ext["texCoord"]
    m = _FLIP @ transform_matrix(ext) @ _FLIP
    affine = cast(Affine, tuple(float(x) for x in m[:2].reshape(-1)))  # m[:2] is 2x3: six
    identity = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    return (None if affine == identity else affine), coord


def emissive_strength(material: dict | None) -> float:
    """KHR_materials_emissive_strength's factor on emissiveFactor (1 without it)."""
    if not isinstance(material, dict):
        return 1.0
    ext = _extension(material, "KHR_materials_emissive_strength")
    if ext is None:
        return 1.0
    (s,) = _numbers(ext.get("emissiveStrength"), 1, (1.0,))
    return max(s, 0.0)


def _close(a: Any, b: Any, n: int, default: tuple[float, ...]) -> bool:
    x = np.asarray(_numbers(a, n, default))
    y = np.asarray(b if b is not None else default)
    scale = 255.0 if y.dtype.kind in "ui" else 1.0  # trimesh keeps baseColorFactor as bytes
    y = y.astype(np.float64).reshape(-1)[:n] / scale
    if y.size != n:
        return False
    return bool(np.all(np.abs(x - y) <= 1.0 / 255.0 + 1e-9))


def _extras(m: dict) -> tuple:
    """What this module reads of a material: materials alike in it are interchangeable."""
    return (
        tuple(texture_info(m, k) for k in TEXTURE_KEYS),
        emissive_strength(m),
    )


def json_material(mat: Any, materials: Any) -> dict | None:
    """The JSON material trimesh made `mat` from: the one of its name, else the ones alike
    in name, textures and factors when they agree in what this module reads (trimesh keeps
    no index)."""
    if not isinstance(materials, list):
        return None
    mats = [m for m in materials if isinstance(m, dict)]
    name = getattr(mat, "name", None)
    named = [m for m in mats if m.get("name") == name] if name is not None else []
    if len(named) == 1:
        return named[0]
    maps = {k for k in TEXTURE_KEYS if getattr(mat, k, None) is not None}

    def alike(m: dict) -> bool:
        pbr = cast(  # the isinstance below makes it a dict
            dict,
            (
                m.get("pbrMetallicRoughness")
                if isinstance(m.get("pbrMetallicRoughness"), dict)
                else {}
            ),
        )
        has = {
            k
            for k in TEXTURE_KEYS
            if isinstance((pbr if k == "baseColorTexture" else m).get(k), dict)
        }
        return (
            m.get("name") == name
            and has == maps
            and _close(m.get("emissiveFactor"), getattr(mat, "emissiveFactor", None), 3, (0.0,) * 3)
            and _close(
                pbr.get("baseColorFactor"), getattr(mat, "baseColorFactor", None), 4, (1.0,) * 4
            )
        )

    found = [m for m in mats if alike(m)]
    if found and all(_extras(m) == _extras(found[0]) for m in found):
        return found[0]
    return None


def factors(material: dict | None) -> tuple | None:
    """(baseColorFactor, emissiveFactor) as the material's JSON writes them, for float64
    colours: trimesh keeps baseColorFactor as uint8, which turns a linear 0.002 into 1/255.
    None without a material (trimesh's values stand)."""
    if not isinstance(material, dict):
        return None
    pbr = material.get("pbrMetallicRoughness") or {}
    return (pbr.get("baseColorFactor") if isinstance(pbr, dict) else None), material.get(
        "emissiveFactor"
    )


def has_extras(materials: Any) -> bool:
    """Some material has what this module reads: a transform, a texCoord, a strength."""
    if not isinstance(materials, list):
        return False
    plain = (((None, 0), (None, 0)), 1.0)
    return any(isinstance(m, dict) and _extras(m) != plain for m in materials)
