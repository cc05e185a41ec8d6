"""Plain ASCII PLY straight to numpy: a scan as its scanner wrote it (the Stanford zipper's
`x y z confidence intensity` nodes and `3 i j k` triangles), for fastread.read_fast.

Why: the trimesh path costs a cold screenshot of such a file 0.2 s of trimesh's import
alone, more than the rest of the load. This reader gives exactly the RawMesh the trimesh
path gives (tests/test_fastread.py holds it to that on the repository's scans and on
generated variants) and returns None for anything else: colours, normals, texture
coordinates, other elements, polygons, a token that is not a plain decimal number, blank
or missing lines, another line ending; trimesh then reads the file with its own rules.

trimesh reads each line with np.fromstring(line, sep=" ") (float64) and casts each column
to its property's type; here the whole body is parsed once, after a check (one pass over
the bytes) that every line holds exactly its element's number of numbers, so each number
lands where trimesh's per-line parse puts it, and is then cast the same way.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from viewer.geometry.plyheader import PlyHeader
from viewer.geometry.raw import RawMesh

# Node properties trimesh keeps aside (vertex_attributes, which nothing here reads): a
# scanner's per-point values. Anything else (colours, normals, UVs) is the trimesh path's.
IGNORED = frozenset(("confidence", "intensity", "quality"))
_FLOATS = ("f4", "f8")
_INTS = ("i1", "u1", "i2", "u2", "i4", "u4")
# Bytes of plain decimal numbers, their separators and line ends (no nan, inf, hex, \r).
_PLAIN = b"0123456789+-.eE \t\n"


def read_ply_ascii(path: Path, h: PlyHeader) -> RawMesh | None:
    """The RawMesh of an ASCII PLY in the plain layout, or None (the trimesh path's);
    `h`: its header, plain (fastread._plain_header) with no byte order (it says ascii)."""
    if [e.name for e in h.elements] != ["vertex", "face"]:
        return None
    vertex, face = h.elements
    n_nodes, n_cells = vertex.count, face.count
    names = [p.name for p in vertex.properties]
    types = {p.name: p.dtype for p in vertex.properties}
    if (
        n_nodes == 0
        or n_cells == 0
        or len(set(names)) != len(names)
        or any(p.count_dtype is not None for p in vertex.properties)
        or any(types.get(k) not in _FLOATS for k in "xyz")
        or not set(names) - {"x", "y", "z"} <= IGNORED
        or any(types[k] not in _FLOATS + _INTS for k in names)
    ):
        return None
    if len(face.properties) != 1:
        return None
    (index,) = face.properties
    if (
        index.name not in ("vertex_indices", "vertex_index")
        or index.count_dtype not in _INTS
        or index.dtype not in _INTS
    ):
        return None
    data = path.read_bytes()[h.body :]
    if data.translate(None, _PLAIN):
        return None
    per_line = _numbers_per_line(data)
    nv = len(names)
    if (
        per_line is None
        or len(per_line) != n_nodes + n_cells
        or not (per_line[:n_nodes] == nv).all()
        or not (per_line[n_nodes:] == 4).all()
    ):
        return None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # numpy warns where a number is malformed
        values = np.fromstring(data, dtype=np.float64, sep=" ")
    # Without a warning each number gave at least one value, so as many values as numbers
    # means one each (a "1-2" would give two).
    if caught or len(values) != n_nodes * nv + 4 * n_cells:
        return None
    rows = values[: n_nodes * nv].reshape(n_nodes, nv)
    nodes = np.empty((n_nodes, 3))
    for k, name in enumerate("xyz"):
        nodes[:, k] = rows[:, names.index(name)].astype(types[name])
    f = values[n_nodes * nv :].reshape(n_cells, 4)
    if not (f[:, 0] == 3).all():
        return None
    with np.errstate(invalid="ignore"):
        idx = f[:, 1:].astype(index.dtype)
    if not (idx == f[:, 1:]).all():
        return None  # not whole numbers, or outside the index type: trimesh's casts
    raw = RawMesh(
        nodes=nodes,
        cells=idx.astype(np.int64),
        node_colors=None,
        cell_colors=None,
        file_normals=None,
    )
    if hasattr(raw, "part_colored"):  # one part, without colours of its own
        raw.part_colored = (False,)
    return raw


def _numbers_per_line(data: bytes) -> np.ndarray | None:
    """How many whitespace-separated numbers each line holds (a last line may lack its
    newline); None where a line is blank (trimesh would count it as a row)."""
    if not data:
        return None
    if not data.endswith(b"\n"):
        data += b"\n"
    b = np.frombuffer(data, np.uint8)
    space = (b == 32) | (b == 9) | (b == 10)
    starts = ~space
    starts[1:] &= space[:-1]  # a number starts where a non-space follows a space
    ends = np.flatnonzero(b == 10)
    firsts = np.r_[0, ends[:-1] + 1]  # each line holds its newline: none is empty
    counts = np.add.reduceat(starts, firsts, dtype=np.int64)
    if not counts.all():
        return None
    return counts
