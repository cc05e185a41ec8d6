"""Readers straight from bytes to numpy for the common, plain files: binary PLY (as trimesh and
MeshLab write it), binary STL and plain OBJ (v and triangle f lines only).

Why: trimesh's import alone is 0.2 s of a cold screenshot and its loaders copy every array
a few times. Each reader here gives exactly the RawMesh the trimesh path gives for the same
file (tests/test_fastread.py holds them to it) and returns None for anything it does not
handle (ASCII PLY, strips, UVs, polygons, materials, extra elements, a size that does not
add up), so that readers.read_mesh() goes on with trimesh and its checks and messages.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from viewer.errors import MeshError
from viewer.geometry.plycolors import ALL_NAMES as _COLOR_NAMES
from viewer.geometry.plycolors import TYPES as _COLOR_TYPES
from viewer.geometry.plycolors import color_names, scaled
from viewer.geometry.plyheader import MAX_HEADER, PlyHeader, PlyHeaderError, parse_header
from viewer.geometry.raw import RawMesh

_XYZ = ("x", "y", "z")
_NORMALS = ("nx", "ny", "nz")
_VERTEX_NAMES = frozenset(_XYZ + _NORMALS) | _COLOR_NAMES


def read_fast(path: Path) -> RawMesh | None:
    """The file's RawMesh, or None where the trimesh path must read it."""
    ext = path.suffix.lower()
    reader = {".ply": _read_ply, ".stl": _read_stl, ".obj": _read_obj}.get(ext)
    if reader is None:
        return None
    try:
        return reader(path)
    except MemoryError:
        raise MeshError(f"{path}: too large to load into memory; decimate it first") from None
    except OSError as e:  # unreadable after all: read_mesh's words for it
        raise MeshError(
            f"{path}: cannot read the file ({e.strerror or e}); check that it is readable"
        ) from None
    except ValueError:  # the trimesh path says what is wrong, in its words
        return None


# --------------------------------------------------------------------------- PLY


def _plain_header(head: bytes) -> PlyHeader | None:
    """The header of a PLY 1.0 in the plain grammar (plyheader.py's parse: exactly one format
    line, no texture, nothing after the elements), binary or ASCII, or None. Parsed once for
    both readers."""
    try:
        h = parse_header(head)
    except PlyHeaderError:
        return None
    if not h.regular or h.textured or h.trailing or h.version != "1.0":
        return None  # a texture: the trimesh path reads it through the side files
    return h


def _read_ply(path: Path) -> RawMesh | None:
    with open(path, "rb") as f:
        head = f.read(MAX_HEADER)
        h = _plain_header(head)
        if h is None:
            return None
        if h.order is None:  # no byte order: ascii, a scan as its scanner wrote it
            from viewer.geometry.plyascii import read_ply_ascii

            return read_ply_ascii(path, h)
        if [e.name for e in h.elements] != ["vertex", "face"]:
            return None
        order, start = h.order, h.body  # binary: checked above
        (vertex_el, face_el) = h.elements
        n_nodes, n_cells = vertex_el.count, face_el.count
        vprops, fprops = vertex_el.properties, face_el.properties
        names = [p.name for p in vprops]
        if (
            n_nodes == 0
            or n_cells == 0
            or len(set(names)) != len(names)
            or not set(names) <= _VERTEX_NAMES
            or any(p.count_dtype is not None for p in vprops)
        ):
            return None
        types = {p.name: p.dtype for p in vprops}
        if any(types.get(k) not in ("f4", "f8") for k in _XYZ):
            return None
        has_normals = any(k in types for k in _NORMALS)
        if has_normals and any(types.get(k) not in ("f4", "f8") for k in _NORMALS):
            return None
        rgb = _color_props(types)
        if rgb is False:
            return None
        if not fprops or fprops[0].name not in ("vertex_indices", "vertex_index"):
            return None
        index = fprops[0]
        if (
            index.count_dtype is None
            or index.count_dtype[0] not in "iu"
            or index.dtype[0] not in "iu"
        ):
            return None
        # MeshLab may give cells colours too (RGB by a common name, optional alpha)
        fcolors = {p.name: p.dtype for p in fprops[1:]}
        frgb = _color_props(fcolors) if fcolors else None
        if fcolors and (
            len(fcolors) != len(fprops) - 1
            or not frgb
            or not set(fcolors) <= _COLOR_NAMES
            or any(p.count_dtype is not None for p in fprops[1:])
        ):
            return None
        vdtype = np.dtype([(p.name, order + p.dtype) for p in vprops])
        fdtype = np.dtype(
            [("n", order + index.count_dtype), ("i", order + index.dtype, 3)]
            + [(p.name, order + p.dtype) for p in fprops[1:]]
        )
        size = path.stat().st_size
        if start + n_nodes * vdtype.itemsize + n_cells * fdtype.itemsize != size:
            return None  # polygons, a truncated file or trailing bytes
        f.seek(start)
        vertex = np.fromfile(f, vdtype, n_nodes)
        face = np.fromfile(f, fdtype, n_cells)
    if len(vertex) != n_nodes or len(face) != n_cells or not (face["n"] == 3).all():
        return None
    nodes = np.empty((n_nodes, 3))
    for k, name in enumerate(_XYZ):
        nodes[:, k] = vertex[name]
    normals = None
    if has_normals:
        normals = np.empty((n_nodes, 3))
        for k, name in enumerate(_NORMALS):
            normals[:, k] = vertex[name]
    # trimesh's choice where both are given: node colours
    colors = _colors(vertex, rgb, types) if rgb is not None else None
    cell_colors = _colors(face, frgb, fcolors) if colors is None and frgb else None
    raw = RawMesh(
        nodes=nodes,
        cells=face["i"].astype(np.int64),
        node_colors=colors,
        cell_colors=cell_colors,
        file_normals=normals,
    )
    if hasattr(raw, "part_colored"):  # one part; whether it carries its own colours
        raw.part_colored = (colors is not None or cell_colors is not None,)
    return raw


def _color_props(types: dict) -> tuple[str, str, str] | None | Literal[False]:
    """The element's (red, green, blue) names; None without colours; False for colour
    properties the trimesh path must read (an incomplete set, another type)."""
    present = [k for k in types if k in _COLOR_NAMES]
    if not present:
        return None
    rgb = color_names(present)
    if rgb is None or any(types[k] not in _COLOR_TYPES for k in present):
        return False
    return rgb


def _colors(element: np.ndarray, names: tuple[str, str, str], types: dict) -> np.ndarray:
    """The colours as plycolors.py scales them (the trimesh path's rule too)."""
    return scaled([element[n] for n in names], [types[n] for n in names])


# --------------------------------------------------------------------------- STL

_STL_DTYPE = np.dtype([("normal", "<f4", 3), ("nodes", "<f4", (3, 3)), ("attr", "<u2")])


def _read_stl(path: Path) -> RawMesh | None:
    """Binary STL: one node per corner, unmerged (build() merges), as trimesh gives it."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(84)
        if len(head) < 84:
            return None
        count = int.from_bytes(head[80:84], "little")
        if count == 0 or 84 + 50 * count != size:
            return None  # ASCII (readers.check_file has refused anything else)
        blob = np.empty(count, _STL_DTYPE)  # readinto: 10 ms at 65 MB, np.fromfile 16-60
        # an ndarray is a buffer; numpy's stubs leave it out for structured dtypes
        if f.readinto(memoryview(blob).cast("B")) != blob.nbytes:  # type: ignore[arg-type]
            return None
    # Column-major: position_groups, the bounds and the cell normals read columns, which are
    # then contiguous (build returns C order); one strided pass per coordinate, no temporary.
    corners = blob["nodes"]
    nodes = np.empty((3 * count, 3), order="F")
    for k in range(3):
        nodes[:, k].reshape(count, 3)[:] = corners[:, :, k]
    cells = np.arange(3 * count, dtype=np.int64).reshape(-1, 3)
    return RawMesh(nodes=nodes, cells=cells, node_colors=None, cell_colors=None, file_normals=None)


# --------------------------------------------------------------------------- OBJ

# Only `v x y z` and `f i j k` lines (positive plain indices, one part) and whole-line
# comments; anything else (vt, vn, materials, groups, objects, polygons, slashes, colours,
# indented or inline-commented lines, tabs) goes to trimesh, whose parser has its own ways.
_BYTES_V = b"0123456789+-.eE v\n"
_BYTES_F = b"0123456789 f\n"


def _plain_lines(block: bytes, key: bytes, allowed: bytes) -> int | None:
    """How many lines `block` holds, if each is `key` and three numbers with single spaces
    (blank lines aside), else None. `block` ends with a newline."""
    if block.translate(None, allowed) or b"  " in block or b" \n" in block:
        return None
    b = np.frombuffer(block, np.uint8)
    ends = np.flatnonzero(b == 10)
    starts = np.r_[0, ends[:-1] + 1]
    spaces = np.diff(np.searchsorted(np.flatnonzero(b == 32), ends), prepend=0)
    full = ends > starts
    starts = starts[full]
    n = len(starts)
    if block.count(key) != n or not (b[starts] == key[0]).all():
        return None  # a line of another kind, or the key letter inside a line
    if not (b[starts + 1] == 32).all() or not (spaces[full] == 3).all():
        return None  # colours, w, polygons, lines
    return n


def _read_obj(path: Path) -> RawMesh | None:
    data: bytes | None
    data = path.read_bytes()
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n")
    if b"#" in data:  # whole-line comments only
        data = _without_comments(data)
        if data is None:
            return None
    data = data.strip(b"\n") + b"\n"
    first_f = data.find(b"f ") if data.startswith(b"f ") else data.find(b"\nf ") + 1
    if first_f <= 0:
        return None  # no faces, or faces before nodes
    vblock, fblock = data[:first_f], data[first_f:]
    if b"-e" in vblock or b"+e" in vblock:
        return None  # trimesh rewrites those
    n_nodes = _plain_lines(vblock, b"v", _BYTES_V)
    n_cells = _plain_lines(fblock, b"f", _BYTES_F)
    if not n_nodes or not n_cells:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a malformed number: the count check says so
        values = np.fromstring(vblock.replace(b"v", b" "), dtype=np.float64, sep=" ")
        index = np.fromstring(fblock.replace(b"f", b" "), dtype=np.int64, sep=" ")
    if len(values) != 3 * n_nodes or len(index) != 3 * n_cells:
        return None
    if index.min() < 1 or index.max() > n_nodes:
        return None  # out-of-range indices: trimesh's (and our repair's) path
    nodes = values.reshape(-1, 3)
    cells = (index - 1).reshape(-1, 3)
    used = np.zeros(n_nodes, bool)
    used[cells.reshape(-1)] = True
    if not used.all():  # trimesh keeps the referenced nodes only, in file order
        remap = np.cumsum(used) - 1
        nodes, cells = nodes[used], remap[cells]
    return RawMesh(nodes=nodes, cells=cells, node_colors=None, cell_colors=None, file_normals=None)


def _without_comments(data: bytes) -> bytes | None:
    """The text without its whole-line comments; None for a comment after data on a line
    or more than a few comments (trimesh's path)."""
    parts: list[bytes] = []
    at = 0
    while True:
        k = data.find(b"#", at)
        if k < 0:
            break
        if (k and data[k - 1] != 10) or len(parts) > 1000:
            return None
        parts.append(data[at:k])
        end = data.find(b"\n", k)
        at = len(data) if end < 0 else end
    parts.append(data[at:])
    return b"".join(parts)
