"""Meshes given in memory (viewer.Mesh, (vertices, faces), trimesh objects) -> RawMesh, so
that they are built, checked and refused by the same code as files (mesh.build)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from viewer.errors import MeshError
from viewer.geometry.materials import FileMaterial, texture_array
from viewer.geometry.readers import RawMesh, joined, marks, trimesh_parts
from viewer.scene.memory import Mesh, is_trimesh


class _NoSideFiles:
    """In memory there is no folder: nothing is read beside the mesh."""

    read: dict = {}
    refused: dict = {}

    def summary(self) -> str:
        return ""


def raw_from_data(data: object, name: str) -> RawMesh:
    """The RawMesh of an in-memory mesh (`name` stands for its file in messages)."""
    path = Path(name)
    if isinstance(data, Mesh):
        return _from_mesh(data)
    if is_trimesh(data):
        parts = trimesh_parts(data, name)
        if isinstance(parts, list):
            fields = joined(parts, path, _NoSideFiles())  # type: ignore[arg-type]
            nodes, cells, node_colors, cell_colors, normals, uv, cell_parts, mats, colored = fields
            return RawMesh(
                nodes,
                cells,
                node_colors,
                cell_colors,
                normals,
                uv=uv,
                cell_parts=cell_parts,
                part_materials=mats,
                part_colored=colored,
            )
        got = marks(parts, path) if parts is not None else None
        if got is not None:
            return got
        raise MeshError(f"{name}: a {type(data).__name__} with nothing to draw")
    raise MeshError(
        f"{name}: cannot draw a {type(data).__name__}; give a path, a trimesh object, "
        "(vertices, faces) arrays or a viewer.Mesh"
    )


def _colors(c: np.ndarray | None) -> np.ndarray | None:
    if c is None:
        return None
    c = np.asarray(c)
    scale = 255.0 if c.dtype.kind in "ui" else 1.0
    return (c[:, :3].astype(np.float64) / scale).astype(np.float32)


def _from_mesh(m: Mesh) -> RawMesh:
    colors = _colors(m.colors)
    normals = None if m.normals is None else np.asarray(m.normals, np.float64)
    if m.faces is None:  # a point cloud
        return RawMesh(
            np.asarray(m.vertices, np.float64),
            np.zeros((0, 3), np.int64),
            colors,
            None,
            normals,
            kind="points",
        )
    uv = None if m.uv is None else np.asarray(m.uv, np.float64)
    material = None
    if m.texture is not None:
        tex = texture_array(np.asarray(m.texture), m.name)
        if tex is not None:
            material = FileMaterial(name=m.name, texture=tex, texture_name="texture")
    raw = RawMesh(
        np.asarray(m.vertices, np.float64),
        np.asarray(m.faces, np.int64),
        colors,
        None,
        normals,
        uv=uv,
        part_materials=(material,),
        part_colored=(colors is not None,),
    )
    if m.fields:  # per vertex where the length is the vertex count (docs/fields.md)
        n = len(raw.nodes)
        raw.node_fields = {k: a for k, a in m.fields.items() if len(a) == n}
        raw.cell_fields = {k: a for k, a in m.fields.items() if len(a) != n}
    return raw
