"""glTF COLOR_0's alpha, kept as a fourth column of a part's node colours.

glTF's base colour is baseColorFactor x texture x COLOR_0 (RGBA). Its alpha only counts
where the part's alphaMode is BLEND (blended) or MASK (held to alphaCutoff); OPAQUE ignores
it, as the spec says. So only such a part's colours get the column, and only where some
node's alpha is below 1: every other mesh keeps (N, 3) colours and draws, uploads and
compiles exactly what it did without this module.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def color_attribute(visual: object) -> object | None:
    """A visual's COLOR_0 as trimesh keeps it (vertex_attributes["color"]), or None."""
    attrs = getattr(visual, "vertex_attributes", None) or {}
    return attrs.get("color") if hasattr(attrs, "get") else None


def color_columns(raw: object | None, n: int, width: int) -> np.ndarray | None:
    """COLOR_0's first `width` components per node in 0..1 (float, or normalised unsigned
    byte or short, as the accessor stores it), or None where it is not (n, >= width)
    numbers: readers.py's node colours and node_alpha decode it by this one rule."""
    if raw is None:
        return None
    c = np.asarray(raw)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] < width or c.dtype.kind not in "uif":
        return None
    scale = float(np.iinfo(c.dtype).max) if c.dtype.kind in "ui" else 1.0
    return np.clip(c[:, :width].astype(np.float32) / np.float32(scale), 0.0, 1.0)


def node_alpha(visual: object, n: int) -> np.ndarray | None:
    """COLOR_0's alpha per node in 0..1 (color_columns' rule), or None: no fourth
    component, or every node's alpha is 1."""
    v: Any = visual  # trimesh's visuals are untyped
    raw = color_attribute(v)
    if raw is None and getattr(v, "kind", None) == "vertex":
        raw = getattr(v, "vertex_colors", None)  # RGBA unsigned bytes
    c = color_columns(raw, n, 4)
    if c is None:
        return None
    a = c[:, 3]
    if not np.isfinite(a).all():
        return None  # the colours' own check (repair.check_colors) drops them
    return a if (a < 1.0).any() else None


def with_node_alpha(colors: np.ndarray, visual: object, reads: bool) -> np.ndarray:
    """A part's (N, 3) node colours with COLOR_0's alpha as a fourth column where `reads`
    (the part's alphaMode is BLEND or MASK) and the file gives one below 1; else `colors`."""
    if not reads:
        return colors
    a = node_alpha(visual, len(colors))
    if a is None:
        return colors
    return np.concatenate([colors[:, :3], a[:, None]], axis=1).astype(np.float32)


def same_width(cols: list[np.ndarray]) -> list[np.ndarray]:
    """Parts' node colours made one width for their concatenation: where one part has an
    alpha column, the others get alpha 1 (opaque nodes)."""
    if all(c.shape[1] == 3 for c in cols):
        return cols
    one = np.float32(1.0)
    return [c if c.shape[1] == 4 else np.insert(c, 3, one, axis=1) for c in cols]


def has_node_alpha(colors: np.ndarray | None) -> bool:
    """Do these node colours carry an alpha column (geometry's (N, 4) colours)?"""
    return colors is not None and colors.ndim == 2 and colors.shape[1] == 4


__all__ = [
    "color_attribute",
    "color_columns",
    "has_node_alpha",
    "node_alpha",
    "same_width",
    "with_node_alpha",
]
