"""MeshLab's PLY texture convention: several `comment TextureFile NAME` lines, one per
texture, and per face its corners' UVs (`property list uchar float texcoord`, 6 floats) and
the texture it samples (`property int texnumber`, an index into the TextureFile lines in
their order). trimesh reads the per-face UVs but only the last TextureFile; this splits the
faces into one part per texture, each with its own image (`<this>` in a name is the PLY's own
stem: sidefiles.py resolves it). A face whose texnumber names no texture is drawn without one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from viewer.errors import warn
from viewer.files import describe
from viewer.geometry.plyheader import MAX_HEADER, PlyHeaderError, parse_header

if TYPE_CHECKING:
    from pathlib import Path

    from viewer.geometry.materials import FileMaterial
    from viewer.geometry.sidefiles import SideFiles


def texture_files(path: Path) -> list[str]:
    """The names of the PLY header's `comment TextureFile` lines, in their order (plyheader's
    parse; none where the header cannot be read: trimesh's one texture stands)."""
    try:
        with open(path, "rb") as f:
            return list(parse_header(f.read(MAX_HEADER)).texture_files)
    except (OSError, PlyHeaderError):
        return []


def _texnumber(mesh: Any) -> np.ndarray | None:
    """The faces' texnumber as trimesh read it (its raw PLY elements), or None."""
    raw = (getattr(mesh, "metadata", None) or {}).get("_ply_raw")
    face = raw.get("face") if isinstance(raw, dict) else None
    data = face.get("data") if isinstance(face, dict) else None
    try:
        if isinstance(data, dict):
            values = data.get("texnumber")
        elif isinstance(data, np.ndarray) and data.dtype.names and "texnumber" in data.dtype.names:
            values = data["texnumber"]
        else:
            return None
        if values is None:
            return None
        return np.asarray(values).reshape(len(values), -1)[:, 0].astype(np.int64)
    except (TypeError, ValueError, IndexError):
        return None


def texture_parts(
    path: Path, side: SideFiles, mesh: Any, n_cells: int, colored: bool
) -> tuple[np.ndarray, tuple[FileMaterial | None, ...], tuple[bool, ...]] | None:
    """(each cell's part, the parts' materials, whether each part's nodes carry colours)
    for a PLY with several TextureFile lines and a face texnumber; None otherwise (trimesh's
    one texture stands)."""
    from viewer.geometry.materials import FileMaterial, side_image

    names = texture_files(path)
    if len(names) < 2:
        return None
    number = _texnumber(mesh)
    where = describe(path)
    if number is None:
        return None
    if len(number) != n_cells:
        warn(
            f"{where}: texnumber has {len(number)} values for {n_cells} triangles (polygons "
            "were split); drawn with one texture"
        )
        return None
    k = len(names)
    part = np.where((number >= 0) & (number < k), number, k).astype(np.int32)
    materials: list[FileMaterial | None] = []
    for name in names:
        tex = side_image(name, side, where)
        materials.append(FileMaterial(texture=tex, texture_name=name) if tex is not None else None)
    materials.append(None)  # faces naming no texture
    return part, tuple(materials), (colored,) * (k + 1)
