"""RawMesh: a mesh as its file has it (nodes, cells, colours, parts), before repair.

Its own module so that the readers (readers.py, the trimesh path) and fastread.py (the plain
binary PLY, STL and OBJ path) both make it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from viewer.geometry.materials import FileMaterial
    from viewer.geometry.sidefiles import SourceStamp


@dataclass
class RawMesh:
    """What a reader made of a file: mutable while the readers fill it, read by mesh.build."""

    nodes: np.ndarray
    cells: np.ndarray
    node_colors: np.ndarray | None
    cell_colors: np.ndarray | None
    file_normals: np.ndarray | None
    colors_nonfinite: bool = False  # the file's colours had NaN/inf (trimesh casts them to 0)
    sources: tuple[SourceStamp, ...] = ()  # each side file read, for cache checks
    uv: np.ndarray | None = None  # (N, 2) float64 texture coordinates, v up (OBJ convention)
    # Parts (glTF primitives, OBJ material groups): the part of each cell (None: one part)
    # and each part's material as the file gives it (materials.py; None: the scene's).
    cell_parts: np.ndarray | None = None
    part_materials: tuple[FileMaterial | None, ...] = (None,)
    # Which parts carry their own node or cell colours (the file's COLOR_0, PLY colours).
    part_colored: tuple[bool, ...] = (False,)
    # "cells" (a surface), "points" (a point cloud: no cells) or "lines" (polylines:
    # `segments`, (E, 2) node index pairs).
    kind: str = "cells"
    segments: np.ndarray | None = None
    # Scalar and vector fields by name (geometry/fields.py): per node (N,) or (N, K), per
    # cell (M,) or (M, K); and the one a scene draws, chosen by mesh.build.
    node_fields: dict[str, np.ndarray] | None = None
    cell_fields: dict[str, np.ndarray] | None = None
