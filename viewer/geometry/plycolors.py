"""PLY colour properties by every common name, as 0..1 floats, per vertex or per face.

Why: trimesh reads only `red/green/blue[/alpha]` and scales by guesswork; scanners and
MeshLab also write `diffuse_red/...` and `r/g/b`, as uchar, ushort or float. The fast reader
(fastread.py) and the trimesh path (readers.py) both take their colours from here, so a
file gives the same colours on either path.

Scaling: unsigned integers by their type's maximum (uchar 255, ushort 65535); floats as
they are (0..1) unless some value exceeds 1, then by 255 (floats written as 0..255).
Alpha is read past (the lecture's model is opaque).
"""

from __future__ import annotations

from typing import Any

import numpy as np

# Each naming convention's (red, green, blue) names, in the order they are looked for.
NAMES = (
    ("red", "green", "blue"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
    ("r", "g", "b"),
)
ALPHAS = ("alpha", "diffuse_alpha", "a")
ALL_NAMES = frozenset(n for names in NAMES for n in names) | frozenset(ALPHAS)
TYPES = ("u1", "u2", "f4", "f8")  # the numpy codes of uchar, ushort, float, double


def color_names(props: list[str] | tuple[str, ...] | set[str]) -> tuple[str, str, str] | None:
    """The (red, green, blue) property names an element has, or None."""
    have = set(props)
    return next((names for names in NAMES if set(names) <= have), None)


def scaled(columns: list[np.ndarray], types: list[str]) -> np.ndarray:
    """(n, 3) float32 in 0..1 (NaN kept: mesh.py drops non-finite colours with a warning)."""
    out = np.empty((len(columns[0]), 3), np.float32)
    for k, col in enumerate(columns):
        out[:, k] = np.asarray(col, np.float64).reshape(-1)
    if all(t[0] == "u" for t in types):
        top = np.array([float(np.iinfo(np.dtype(t)).max) for t in types], np.float32)
        return out / top
    finite = out[np.isfinite(out)]
    if finite.size and finite.max() > 1.0:
        out = out / np.float32(255.0)
    return np.clip(out, 0.0, 1.0, where=np.isfinite(out), out=out)


def element_colors(element: Any) -> np.ndarray | None:
    """The colours of one element of trimesh's `metadata["_ply_raw"]` (its "properties"
    give the declared types, its "data" a dict of columns or a structured array)."""
    if not isinstance(element, dict):
        return None
    data: Any = element.get("data")  # trimesh's: a dict of columns or a structured array
    if isinstance(data, dict):
        props = list(data)
    elif getattr(data, "dtype", None) is not None and data.dtype.names:
        props = list(data.dtype.names)
    else:
        return None
    names = color_names(props)
    if names is None:
        return None
    declared = element.get("properties") or {}
    columns, types = [], []
    for name in names:
        col = np.asarray(data[name])
        if col.ndim != 1 and not (col.ndim == 2 and col.shape[1] == 1):
            return None
        try:
            t = np.dtype(declared.get(name, col.dtype)).str.lstrip("<>|=")
        except TypeError:
            t = ""
        if t not in TYPES:
            t = col.dtype.str.lstrip("<>|=")
        if t not in TYPES:
            return None
        columns.append(col.reshape(-1))
        types.append(t)
    if len({len(c) for c in columns}) != 1:
        return None
    return scaled(columns, types)


def ply_colors(raw: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(vertex colours, face colours) of trimesh's `_ply_raw`, each None where absent."""
    if not isinstance(raw, dict):
        return None, None
    return element_colors(raw.get("vertex")), element_colors(raw.get("face"))
