"""Triangle-strip PLY (`element tristrips` with a `vertex_indices` list): decoded into cells.

trimesh reads such files (e.g. `igea.ply` of common-3d-test-models) with zero faces and no
warning; geometry.py calls `read_tristrips` when a PLY loads without faces. A strip
i0 i1 i2 i3 ... gives (i0 i1 i2), (i2 i1 i3), (i2 i3 i4), ...: every second cell is reversed
so that all keep the strip's winding; -1 (any negative index) restarts the strip. Cells a strip
repeats a node in (the usual way to join strips) are encoding, not damage, and are dropped
here without a warning. Decoding is vectorised; only list rows are walked one by one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from viewer.errors import MeshError
from viewer.geometry.plyheader import PlyElement, PlyHeaderError, parse_header
from viewer.geometry.raw import RawMesh

STRIP_ELEMENT = "tristrips"


def _parse_header(data: bytes, path: Path) -> tuple[str | None, list[PlyElement], int]:
    """(byte order or None for ascii, elements, offset of the body): plyheader.py's parse."""
    try:
        header = parse_header(data, "ascii")
    except PlyHeaderError as e:
        raise MeshError(f"{path}: {e}") from None
    return header.order, header.elements, header.body


def _xyz(columns: dict[str, np.ndarray], path: Path) -> np.ndarray:
    try:
        return np.stack([columns[a] for a in "xyz"], axis=1).astype(np.float64)
    except KeyError:
        raise MeshError(f"{path}: the PLY vertex element has no x, y, z properties") from None


def _strips_binary(
    data: bytes, order: str, elements: list[PlyElement], offset: int, path: Path
) -> tuple[np.ndarray | None, list[np.ndarray] | None]:
    """Walk the body: fixed-size elements are read or skipped in one step, list rows one by
    one. Returns the vertex positions (if fixed-size) and the strips (None: no strips)."""
    pos = offset
    nodes = None
    for el in elements:
        is_strip = el.name == STRIP_ELEMENT
        fixed = all(p.count_dtype is None for p in el.properties)
        if fixed and not is_strip:
            row = np.dtype([(p.name, order + p.dtype) for p in el.properties])
            if el.name == "vertex":
                if pos + el.count * row.itemsize > len(data):
                    raise MeshError(f"{path}: truncated PLY: the vertex element ends early")
                rec = np.frombuffer(data, row, el.count, pos)
                assert row.names is not None  # a dtype made from a field list has names
                nodes = _xyz({n: rec[n] for n in row.names}, path)
            pos += el.count * row.itemsize
            continue
        rows: list[np.ndarray] = []
        for _ in range(el.count):
            for p in el.properties:
                if p.count_dtype is None:
                    pos += np.dtype(p.dtype).itemsize
                    continue
                cd = np.dtype(order + p.count_dtype)
                if pos + cd.itemsize > len(data):
                    raise MeshError(f"{path}: truncated PLY: the {el.name} element ends early")
                n = int(np.frombuffer(data, cd, 1, pos)[0])
                pos += cd.itemsize
                it = np.dtype(order + p.dtype)
                if n < 0 or pos + n * it.itemsize > len(data):
                    raise MeshError(f"{path}: truncated PLY: the {el.name} element ends early")
                if is_strip and p.name == "vertex_indices":
                    rows.append(np.frombuffer(data, it, n, pos).astype(np.int64))
                pos += n * it.itemsize
        if is_strip:
            return nodes, rows
    return nodes, None


def _strips_ascii(
    data: bytes, elements: list[PlyElement], offset: int, path: Path
) -> tuple[np.ndarray | None, list[np.ndarray] | None]:
    tokens = data[offset:].split()
    pos = 0
    nodes = None
    for el in elements:
        is_strip = el.name == STRIP_ELEMENT
        if all(p.count_dtype is None for p in el.properties) and not is_strip:
            k = len(el.properties)
            if el.name == "vertex":
                block = tokens[pos : pos + el.count * k]
                if len(block) < el.count * k:
                    raise MeshError(f"{path}: truncated PLY: the vertex element ends early")
                try:
                    table = np.array(block, dtype=np.float64).reshape(el.count, k)
                except ValueError:
                    raise MeshError(f"{path}: a PLY vertex value is not a number") from None
                nodes = _xyz({p.name: table[:, i] for i, p in enumerate(el.properties)}, path)
            pos += el.count * k
            continue
        rows: list[np.ndarray] = []
        for _ in range(el.count):
            for p in el.properties:
                if p.count_dtype is None:
                    pos += 1
                    continue
                try:
                    n = int(tokens[pos])
                except (IndexError, ValueError):
                    raise MeshError(
                        f"{path}: truncated or malformed PLY {el.name} element"
                    ) from None
                pos += 1
                if n < 0 or pos + n > len(tokens):
                    raise MeshError(f"{path}: truncated PLY: the {el.name} element ends early")
                if is_strip and p.name == "vertex_indices":
                    try:
                        rows.append(np.array(tokens[pos : pos + n], dtype=np.int64))
                    except ValueError:
                        raise MeshError(f"{path}: non-integer index in the PLY strips") from None
                pos += n
        if is_strip:
            return nodes, rows
    return nodes, None


def decode_strips(rows: list[np.ndarray]) -> np.ndarray:
    """Strips (negative index = restart) -> (M, 3) int64 cells with one consistent winding."""
    if not rows:
        return np.zeros((0, 3), np.int64)
    parts = []
    for r in rows:
        parts += [r, np.array([-1], np.int64)]
    a = np.concatenate(parts)
    idx = np.arange(len(a))
    restart = np.where(a < 0, idx, -1)
    last = np.maximum.accumulate(restart)  # index of the latest restart at or before i
    t = idx[:-2]
    ok = (a[:-2] >= 0) & (a[1:-1] >= 0) & (a[2:] >= 0)
    t = t[ok]
    odd = ((t - last[t] - 1) & 1).astype(bool)
    i0, i1, i2 = a[t], a[t + 1], a[t + 2]
    cells = np.stack([np.where(odd, i1, i0), np.where(odd, i0, i1), i2], axis=1)
    distinct = (i0 != i1) & (i1 != i2) & (i0 != i2)
    return np.ascontiguousarray(cells[distinct])


def read_strip_mesh(path: str | Path) -> tuple[np.ndarray | None, np.ndarray] | None:
    """(nodes (N, 3) float64 or None if unreadable here, cells (M, 3) int64) of a strip PLY;
    None if the file has no `tristrips` element."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MeshError(f"{path}: cannot read: {e.strerror}") from None
    order, elements, offset = _parse_header(data, path)
    if not any(el.name == STRIP_ELEMENT for el in elements):
        return None
    if order is None:
        nodes, rows = _strips_ascii(data, elements, offset, path)
    else:
        nodes, rows = _strips_binary(data, order, elements, offset, path)
    if rows is None:
        return None
    return nodes, decode_strips(rows)


def read_tristrips(path: str | Path) -> np.ndarray | None:
    """Cells (M, 3) int64 from a PLY's `tristrips` element, or None if it has none."""
    got = read_strip_mesh(path)
    return None if got is None else got[1]


def strip_raw_mesh(path: Path, nodes: np.ndarray | None = None) -> RawMesh | None:
    """A triangle-strip PLY as a RawMesh (`nodes`: trimesh's, where this file's cannot be
    read here), or None if the file has no strips."""
    got = read_strip_mesh(path)
    if got is None:
        return None
    strip_nodes, cells = got
    if strip_nodes is None:
        strip_nodes = nodes
    if strip_nodes is None:
        return RawMesh(None, cells, None, None, None)  # type: ignore[arg-type]
    return RawMesh(strip_nodes, cells, None, None, None)
