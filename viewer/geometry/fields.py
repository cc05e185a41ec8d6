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
from viewer.geometry.plyheader import MAX_HEADER, PlyElement, PlyHeaderError, parse_header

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


def read_file_fields(path: Path, raw: RawMesh, scalars: str | None = None) -> None:
    """Fill `raw`'s node and cell fields from the file (PLY properties beyond positions,
    glTF `_NAME` attributes that the reader left in `raw`), in place. `scalars`: the field
    asked for; an element that cannot be read is an error only where it holds that one."""
    if path.suffix.lower() == ".ply":
        nodes, cells = ply_fields(path, scalars)  # per polygon: refused only if drawn
        raw.node_fields = {**(raw.node_fields or {}), **nodes}
        raw.cell_fields = {**(raw.cell_fields or {}), **cells}


def ply_fields(
    path: Path, scalars: str | None = None
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The numeric scalar properties of a PLY's vertex and face elements (positions and the
    face index list aside), by name, float64. Elements are read in order; one that cannot
    be read ends the reading, an error (one line) where it holds the field `scalars`."""
    with open(path, "rb") as f:
        head = f.read(MAX_HEADER)
        try:
            h = parse_header(head)
        except PlyHeaderError as e:
            raise MeshError(f"{path}: {e}") from None
        f.seek(h.body)
        body = f.read()
    out: dict[str, dict[str, np.ndarray]] = {"vertex": {}, "face": {}}
    asked = {scalars, split_name(scalars)[0]} if scalars else set()
    lines = body.decode("latin-1").split("\n") if h.order is None else []
    at = 0
    for el in h.elements:
        try:
            if h.order is None:
                at = _ascii_element(el, lines, at, out)
            else:
                at = _binary_element(el, h.order, body, at, out)
        except (MeshError, ValueError, IndexError) as e:
            if asked & {p.name for p in el.properties}:
                why = str(e) if isinstance(e, MeshError) else f"unreadable ({e})"
                raise MeshError(f"{path}: the {el.name} element: {why}") from None
            break  # what follows cannot be located; nothing asked for is lost
    return out["vertex"], out["face"]


def _wanted(el_name: str, prop_name: str, is_list: bool) -> bool:
    return el_name in ("vertex", "face") and not is_list and prop_name not in _PLY_SKIP


def _keep(el: PlyElement, a: np.ndarray, out: dict) -> None:
    for p in el.properties:
        if _wanted(el.name, p.name, p.count_dtype is not None):
            out[el.name][p.name] = np.asarray(a[p.name], np.float64)


VARYING = "lists of varying length; fields are read from triangle faces only"


def _binary_element(el: PlyElement, order: str, body: bytes, at: int, out: dict) -> int:
    """Element `el` of a binary body from byte `at`, its fields into `out`; the next byte.
    List properties must have one count throughout (triangles): one structured read."""
    lists = [p for p in el.properties if p.count_dtype is not None]
    n = 0
    if lists:
        first = el.properties[0].count_dtype
        if first is None:
            raise MeshError("fields need its list property first")
        n = int(np.frombuffer(body, order + first, 1, at)[0]) if el.count else 0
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
        raise MeshError(VARYING if lists else "truncated")
    a = np.frombuffer(body, dt, el.count, at)
    if any((a[p.name + "#n"] != n).any() for p in lists):
        raise MeshError(VARYING)
    _keep(el, a, out)
    return at + need


def _ascii_element(el: PlyElement, lines: list[str], at: int, out: dict) -> int:
    """Element `el` of an ASCII body from line `at`, its fields into `out`; the next line.
    Rows of one width (triangles) are parsed at once by numpy."""
    rows = lines[at : at + el.count]
    if len(rows) < el.count:
        raise MeshError("truncated")
    if not el.count or not any(
        _wanted(el.name, p.name, p.count_dtype is not None) for p in el.properties
    ):
        return at + el.count  # one line a row: nothing to parse for what is not kept
    words = " ".join(rows).split()
    lists = [p for p in el.properties if p.count_dtype is not None]
    if len(words) % el.count:
        raise MeshError(VARYING if lists else "rows of different lengths")
    width = len(words) // el.count
    table = np.array(words, np.float64).reshape(el.count, width)
    cols: dict[str, np.ndarray] = {}
    k = 0
    for p in el.properties:
        if p.count_dtype is None:
            cols[p.name] = table[:, k]
            k += 1
        else:
            n = table[:, k]
            if not (n == n[0]).all():
                raise MeshError(VARYING)
            k += 1 + int(n[0])
    if k != width:
        raise MeshError("rows longer than the header says")
    _keep(el, cols, out)  # type: ignore[arg-type]
    return at + el.count
