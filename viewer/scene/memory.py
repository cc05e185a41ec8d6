"""Meshes given in memory: `viewer.Mesh(vertices, faces, ...)`, `(vertices, faces)` arrays,
or trimesh objects, as a scene's meshes (MeshSpec.data). Arrays are checked for shape and
type here; everything else (NaN nodes, out-of-range indices, degenerate cells) is refused or
repaired by the same code as a file's (viewer/geometry/mesh.py), with the same messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from viewer.errors import MeshError
from viewer.scene.spec import Material


def _array(value: Any, name: str, what: str, cols: tuple[int, ...], kinds: str) -> np.ndarray:
    try:
        a = np.array(value, copy=True)
    except (TypeError, ValueError) as e:
        raise MeshError(f"{name}: {what} is not an array ({e})") from None
    if a.dtype.kind not in kinds:
        need = "integer node indices" if kinds == "iu" else "numbers"
        raise MeshError(f"{name}: {what} must be {need}, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] not in cols:
        shape = "x".join(map(str, a.shape)) or "a scalar"
        want = " or ".join(f"(N, {c})" for c in cols)
        raise MeshError(f"{name}: {what} must have shape {want}, got {shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh (or, without faces, a point cloud) in memory.

    vertices (N, 3); faces (M, 3) node indices (None: points); normals (N, 3) node normals
    (used with normals "auto" or "file"); colors (N, 3) or (N, 4) node colours, 0..1 floats
    or 0..255 integers; uv (N, 2) texture coordinates (v up) with `texture` an (H, W, 3|4)
    image array (row 0 at the top); `material` the scene material it is drawn with; `fields`
    {name: array} scalar (N,) or vector (N, K) fields per vertex, or (M,) / (M, K) per face
    (a length equal to both counts is per vertex), drawn with `scalars=` (docs/fields.md).
    Arrays are copied and frozen: a Mesh never changes, so renderers may keep its upload."""

    vertices: Any
    faces: Any = None
    normals: Any = None
    colors: Any = None
    uv: Any = None
    texture: Any = None
    material: Material | None = None
    name: str = "<mesh>"
    fields: Any = None
    _checked: bool = field(default=False, repr=False)

    def __post_init__(self) -> None:
        name = self.name
        put = object.__setattr__
        v = _array(self.vertices, name, "vertices", (3,), "fiu")
        put(self, "vertices", v.astype(np.float64))
        if self.faces is not None:
            f = _array(self.faces, name, "faces", (3,), "iu")
            put(self, "faces", f.astype(np.int64))
        for key, cols in (("normals", (3,)), ("colors", (3, 4)), ("uv", (2,))):
            val = getattr(self, key)
            if val is None:
                continue
            a = _array(val, name, key, cols, "fiu")
            if len(a) != len(v):
                raise MeshError(
                    f"{name}: {key} has {len(a)} rows for {len(v)} vertices; give one per vertex"
                )
            put(self, key, a)
        if self.texture is not None:
            t = np.array(self.texture, copy=True)
            if t.ndim not in (2, 3) or (t.ndim == 3 and t.shape[2] not in (3, 4)):
                raise MeshError(f"{name}: texture must be an (H, W, 3|4) image, got {t.shape}")
            if self.uv is None:
                raise MeshError(f"{name}: a texture needs uv (one (u, v) per vertex)")
            t.setflags(write=False)
            put(self, "texture", t)
        if self.material is not None and not isinstance(self.material, Material):
            raise MeshError(
                f"{name}: material must be a viewer Material, got {type(self.material).__name__}"
            )
        if self.fields is not None:
            put(self, "fields", _fields(self.fields, name, len(v), _rows(self.faces)))
        put(self, "_checked", True)


def _rows(faces: Any) -> int:
    return 0 if faces is None else len(faces)


def _fields(value: Any, name: str, n_nodes: int, n_cells: int) -> dict[str, np.ndarray]:
    """`fields=` checked: names to (N,) or (N, K) number arrays of a vertex or face count."""
    if not isinstance(value, dict):
        raise MeshError(f"{name}: fields must be a dict of name -> array, got {type(value)}")
    out = {}
    for key, arr in value.items():
        if not isinstance(key, str) or not key:
            raise MeshError(f"{name}: a field's name must be a non-empty string, got {key!r}")
        try:
            a = np.array(arr, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as e:
            raise MeshError(f"{name}: field {key!r} is not an array of numbers ({e})") from None
        if a.ndim not in (1, 2) or len(a) not in (n_nodes, n_cells) or len(a) == 0:
            raise MeshError(
                f"{name}: field {key!r} has shape {a.shape}; give (N,) or (N, K) with N the "
                f"{n_nodes} vertices or the {n_cells} faces"
            )
        a.setflags(write=False)
        out[key] = a
    return out


def is_trimesh(obj: object) -> bool:
    """A trimesh object (Trimesh, Scene, PointCloud), recognised without importing trimesh."""
    return type(obj).__module__.split(".")[0] == "trimesh"


def as_data(obj: object, name: str = "<mesh>") -> Mesh | object | None:
    """`obj` as a scene mesh's in-memory data (a Mesh, or a trimesh object as it is), or None
    when it is not mesh data (a path, a scene)."""
    if isinstance(obj, Mesh) or is_trimesh(obj):
        return obj
    if isinstance(obj, tuple) and len(obj) == 2 and not any(isinstance(x, str) for x in obj):
        return Mesh(obj[0], obj[1], name=name)
    return None
