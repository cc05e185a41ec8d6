"""Scalar fields of a mesh: node (vertex) and cell (face) values by name, read from the
file (PLY properties, glTF `_NAME` attributes) or given in memory, and the one scalar a
scene draws (`--scalars NAME`, `NAME:x|y|z|magnitude` or `NAME:K` of a vector field).

The chosen scalar rides through repair.py beside the nodes (a node field) or the cells (a
cell field, split onto the cell's corners with them), so it follows dropped cells, merged
nodes, the canonical cell order and crease splits. A PLY is read here with the one header
parse (plyheader.py); fastread.py and readers.py are not touched.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import MeshError
from viewer.geometry.plyheader import MAX_HEADER, PlyHeaderError, parse_header

if TYPE_CHECKING:
    from viewer.geometry.mesh import Geometry
    from viewer.geometry.raw import RawMesh

COMPONENTS = {"x": 0, "y": 1, "z": 2}
_PLY_SKIP = frozenset({"x", "y", "z", "vertex_indices", "vertex_index"})


@dataclass(frozen=True)
class Chosen:
    """The scalar a scene draws: its values and whether they are per cell."""

    name: str  # as asked ("velocity:x")
    values: np.ndarray  # (N,) or (M,) float64
    per_cell: bool


def split_name(scalars: str) -> tuple[str, str | None]:
    """'velocity:x' -> ('velocity', 'x'); 'temp' -> ('temp', None)."""
    name, sep, comp = scalars.rpartition(":")
    if not sep or not name:
        return scalars, None
    return name, comp


def _component(a: np.ndarray, comp: str | None, label: str, where: str) -> np.ndarray:
    a = np.asarray(a, np.float64)
    if a.ndim == 1:
        if comp not in (None, "magnitude"):
            raise MeshError(f"{where}: field {label!r} is a scalar; it has no component {comp!r}")
        return np.abs(a) if comp == "magnitude" else a
    if a.ndim != 2:
        raise MeshError(f"{where}: field {label!r} must be (N,) or (N, K), got {a.shape}")
    if comp in (None, "magnitude"):
        return np.sqrt(np.einsum("ij,ij->i", a, a))
    k = COMPONENTS.get(comp) if comp in COMPONENTS else (int(comp) if comp.isdigit() else None)
    if k is None or k >= a.shape[1]:
        raise MeshError(
            f"{where}: field {label!r} has {a.shape[1]} components; use "
            f"{label}:magnitude, {label}:x|y|z or {label}:0..{a.shape[1] - 1}"
        )
    return a[:, k]


def choose(raw: RawMesh, scalars: str, where: str) -> Chosen:
    """The scalar `scalars` names among the mesh's fields (node fields first); one line
    listing the fields it has where it names none of them."""
    nodes, cells = raw.node_fields or {}, raw.cell_fields or {}
    name, comp = split_name(scalars)
    if scalars in nodes or scalars in cells:
        name, comp = scalars, None
    for table, per_cell, n in ((nodes, False, len(raw.nodes)), (cells, True, len(raw.cells))):
        if name in table:
            values = _component(table[name], comp, name, where)
            if len(values) != n:
                what = "cells" if per_cell else "nodes"
                why = " (polygon faces split into triangles: give triangles)" if per_cell else ""
                raise MeshError(
                    f"{where}: field {name!r} has {len(values)} values for {n} {what}{why}; "
                    f"give one per {what[:-1]}"
                )
            return Chosen(scalars, values, per_cell)
    have = [f"{k} (node)" for k in nodes] + [f"{k} (cell)" for k in cells]
    listed = ", ".join(have) if have else "none"
    raise MeshError(f"{where}: no field {name!r} (the mesh's fields: {listed})")


def field_value(geo: Geometry, node: int) -> float | None:
    """The drawn field's value at node `node` of `geo` (picking); None without a field."""
    f = geo.field_values
    if f is None or not 0 <= node < len(f):
        return None
    return float(f[node])


# --------------------------------------------------------------------------- files


def attribute_fields(parts: list) -> dict[str, np.ndarray] | None:
    """glTF's custom `_NAME` vertex attributes of trimesh's parts, joined in part order
    (NaN where a part lacks one); None where no part has any."""
    names: list[str] = []
    for p in parts:
        for k in getattr(p, "vertex_attributes", None) or {}:
            if k.startswith("_") and k not in names:
                names.append(k)
    if not names:
        return None
    out = {}
    for name in names:
        cols = []
        for p in parts:
            n = len(getattr(p, "vertices", ()))
            a = (getattr(p, "vertex_attributes", None) or {}).get(name)
            a = None if a is None else np.asarray(a, np.float64)
            cols.append(a if a is not None and len(a) == n else np.full(n, np.nan))
        widths = {c.shape[1:] for c in cols}
        if len(widths) == 1:
            out[name] = np.concatenate(cols) if len(cols) > 1 else cols[0]
    return out


def read_file_fields(path: Path, raw: RawMesh) -> None:
    """Fill `raw`'s node and cell fields from the file (PLY properties beyond positions,
    glTF `_NAME` attributes that the reader left in `raw`), in place."""
    if path.suffix.lower() == ".ply":
        nodes, cells = ply_fields(path)  # per polygon: refused only if drawn (choose)
        raw.node_fields = {**(raw.node_fields or {}), **nodes}
        raw.cell_fields = {**(raw.cell_fields or {}), **cells}


def ply_fields(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The numeric scalar properties of a PLY's vertex and face elements (positions and the
    face index list aside), by name, float64."""
    with open(path, "rb") as f:
        head = f.read(MAX_HEADER)
        try:
            h = parse_header(head)
        except PlyHeaderError as e:
            raise MeshError(f"{path}: {e}") from None
        f.seek(h.body)
        body = f.read()
    out: dict[str, dict[str, np.ndarray]] = {"vertex": {}, "face": {}}
    try:
        if h.order is None:
            _ply_ascii(h.elements, body.decode("latin-1").split("\n"), out, path)
        else:
            _ply_binary(h.elements, h.order, body, out, path)
    except (ValueError, IndexError) as e:
        raise MeshError(f"{path}: cannot read its properties as fields ({e})") from None
    return out["vertex"], out["face"]


def _wanted(el_name: str, prop_name: str, is_list: bool) -> bool:
    return el_name in ("vertex", "face") and not is_list and prop_name not in _PLY_SKIP


def _ply_binary(elements: list, order: str, body: bytes, out: dict, path: Path) -> None:
    at = 0
    for el in elements:
        lists = [p for p in el.properties if p.count_dtype is not None]
        if not lists:
            dt = np.dtype([(p.name, order + p.dtype) for p in el.properties])
            need = el.count * dt.itemsize
            if at + need > len(body):
                raise MeshError(f"{path}: the {el.name} element is truncated")
            a = np.frombuffer(body, dt, el.count, at)
            at += need
        else:
            # Lists with a constant count (triangles): one structured read, checked.
            first = np.dtype(order + el.properties[0].count_dtype) if el.properties else None
            if first is None or el.properties[0].count_dtype is None:
                raise MeshError(f"{path}: {el.name}: fields need the list property first")
            n = int(np.frombuffer(body, first, 1, at)[0]) if el.count else 0
            fields: list[tuple] = []
            for p in el.properties:
                if p.count_dtype is None:
                    fields.append((p.name, order + p.dtype))
                else:
                    fields.append((p.name + "#n", order + p.count_dtype))
                    fields.append((p.name, order + p.dtype, (n,)))
            dt = np.dtype(fields)
            need = el.count * dt.itemsize
            if at + need > len(body):
                raise MeshError(
                    f"{path}: the {el.name} element holds lists of varying length; fields "
                    "are read from triangle faces only"
                )
            a = np.frombuffer(body, dt, el.count, at)
            if any((a[p.name + "#n"] != n).any() for p in lists):
                raise MeshError(
                    f"{path}: the {el.name} element holds lists of varying length; fields "
                    "are read from triangle faces only"
                )
            at += need
        for p in el.properties:
            if _wanted(el.name, p.name, p.count_dtype is not None):
                out[el.name][p.name] = np.asarray(a[p.name], np.float64)


def _ply_ascii(elements: list, lines: list[str], out: dict, path: Path) -> None:
    at = 0
    for el in elements:
        rows = lines[at : at + el.count]
        at += el.count
        if len(rows) < el.count:
            raise MeshError(f"{path}: the {el.name} element is truncated")
        wanted = [
            (k, p.name)
            for k, p in enumerate(el.properties)
            if _wanted(el.name, p.name, p.count_dtype is not None)
        ]
        if not wanted:
            continue
        cols: dict[str, list[float]] = {name: [] for _, name in wanted}
        for row in rows:
            words = row.split()
            values: list[float] = []
            w = 0
            for p in el.properties:
                if p.count_dtype is not None:
                    n = int(words[w])
                    w += 1 + n
                    values.append(float("nan"))
                else:
                    values.append(float(words[w]))
                    w += 1
            for k, name in wanted:
                cols[name].append(values[k])
        for name, v in cols.items():
            out[el.name][name] = np.asarray(v, np.float64)
