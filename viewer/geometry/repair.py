"""The stages of mesh.build, each a function from one record (`Repair`) to the next.

A file's cells become drawable cells in this order: the file's colours checked, cells with
out-of-range or non-finite nodes dropped, folded polygon fans ear-clipped, unused nodes
dropped, per-cell colours split onto cell corners, the nodes moved to world space (float64),
the extent checked against what float32 shading holds, nodes merged by position, cells with
fewer than 3 distinct nodes dropped (one warning line for everything dropped), duplicates
dropped and the cells put in a canonical order, the file's normals made unit. mesh.build runs
them and makes the `Geometry`. Each stage returns a new record (`dataclasses.replace`: a few
microseconds against a build's hundreds of milliseconds at 1.3M cells).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from viewer.errors import MeshError, warn
from viewer.geometry.normals import (
    MERGE_BITS,
    PARALLEL_CELLS,
    _halves,
    in_two,
    position_groups,
)
from viewer.geometry.polygons import MAX_CORNERS, refan
from viewer.geometry.raw import RawMesh

# Extents float32 shading handles (measured: a sphere renders exactly like the unit one for
# radii 1e-12 .. 1e18; below, |eye - P|^2 falls under safe_normalize's floor, above it
# overflows float32).
EXTENT_RANGE = (1e-10, 1e16)


@dataclass(frozen=True)
class Repair:
    """The mesh between two stages of build: arrays as the last stage left them."""

    name: str  # the file, for the error and warning lines
    nodes: np.ndarray  # (N, 3), file space until to_world, float64 after
    cells: np.ndarray  # (M, 3) node indices
    n_cells: int  # cells in the file (the warning's "of N")
    node_colors: np.ndarray | None = None
    cell_colors: np.ndarray | None = None
    file_normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    part: np.ndarray | None = None  # (M,) the part of each cell; None: one part
    out_of_range: int = 0  # cells dropped, by why
    non_finite: int = 0
    refanned: int = 0  # non-convex polygon faces ear-clipped
    groups: np.ndarray | None = None  # (N,) position group of each node (after merge)
    group_cells: np.ndarray | None = None  # cells by position group (after merge)
    duplicates: int = 0  # duplicate cells dropped (either winding)
    node_field: np.ndarray | None = None  # (N,) the drawn scalar per node (fields.py)
    cell_field: np.ndarray | None = None  # (M,) per cell, until split_corners
    # Every node finite (drop_unusable's one pass saw it; to_world's transform undoes it)
    finite: bool = False
    # check_extent's (lo, hi) and the nodes array they are of: build() reuses them while the
    # nodes are that array (the merge may replace it)
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    bounds_of: np.ndarray | None = None


def rows(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[index] over the first axis: np.take / np.compress, 3-4x faster than numpy's fancy
    indexing of (N, 3) arrays (1.3M rows: 24 against 84 ms, a mask 5 against 20 ms)."""
    if index.dtype == bool:
        return np.compress(index, a, axis=0)
    return np.take(a, index, axis=0)


def start(
    raw: RawMesh,
    name: str,
    mode: str,
    use_file_colors: bool,
    field: tuple[np.ndarray, bool] | None = None,
) -> Repair:
    """The file's arrays, refused where there is nothing to draw; what the mode and
    `use_file_colors` leave out is None from here on. `field`: the drawn scalar's values
    and whether they are per cell."""
    nodes, cells = raw.nodes, raw.cells
    if nodes is None or len(nodes) == 0:
        if len(cells):
            raise MeshError(
                f"{name}: the mesh has {len(cells)} cells but no nodes; nothing to "
                "draw (re-export it)"
            )
        nodes = np.zeros((0, 3))
    n_cells = len(cells)
    if n_cells == 0:
        raise MeshError(
            f"{name}: the mesh has no cells (faces); nothing to draw (export it with "
            "faces: a point cloud cannot be shaded)"
        )
    part = raw.cell_parts
    return Repair(
        name=name,
        nodes=nodes,
        cells=cells,
        n_cells=n_cells,
        node_colors=raw.node_colors if use_file_colors else None,
        cell_colors=raw.cell_colors if use_file_colors else None,
        file_normals=raw.file_normals if mode in ("file", "auto") else None,
        uv=raw.uv if use_file_colors else None,
        part=part if part is not None and len(part) == n_cells else None,
        node_field=None if field is None or field[1] else field[0],
        cell_field=None if field is None or not field[1] else field[0],
    )


def check_colors(m: Repair, nonfinite: bool) -> Repair:
    """The file's colours dropped (one line) where they no longer say which cell is which or
    hold NaN or inf (`nonfinite`: the reader saw such, RawMesh.colors_nonfinite)."""
    name, node_colors, cell_colors = m.name, m.node_colors, m.cell_colors
    if cell_colors is not None and len(cell_colors) != m.n_cells:
        # trimesh keeps one colour per polygon face but splits (and regroups) the faces into
        # triangles, so the colours no longer say which cell is which.
        warn(
            f"{name}: {len(cell_colors)} face colours for {m.n_cells} cells (polygon faces "
            "split into triangles); file colours dropped"
        )
        cell_colors = None
    colors = node_colors if node_colors is not None else cell_colors
    if colors is not None and (nonfinite or not np.isfinite(colors).all()):
        warn(f"{name}: colours contain NaN or inf; file colours dropped")
        node_colors = cell_colors = None
    return replace(m, node_colors=node_colors, cell_colors=cell_colors)


def drop_unusable(m: Repair) -> Repair:
    """Cells with out-of-range or non-finite nodes dropped (counted for the one warning line;
    one pass says a clean mesh needs none)."""
    nodes, cells, n_cells = m.nodes, m.cells, m.n_cells
    in_range: np.ndarray
    finite: np.ndarray
    if cells.min() >= 0 and cells.max() < len(nodes) and np.isfinite(nodes).all():
        in_range = finite = np.ones(n_cells, bool)
        m = replace(m, finite=True)  # every node, so whichever drop_unused keeps
    else:
        in_range = np.asarray(((cells >= 0) & (cells < len(nodes))).all(axis=1))
        safe = np.where(in_range[:, None], cells, 0)
        finite = np.isfinite(nodes).all(axis=1)[safe].all(axis=1) & in_range
    m = replace(m, out_of_range=int((~in_range).sum()), non_finite=int((in_range & ~finite).sum()))
    if finite.all():
        return m
    return replace(
        m,
        cells=rows(cells, finite),
        cell_colors=None if m.cell_colors is None else rows(m.cell_colors, finite),
        part=None if m.part is None else m.part[finite],
        cell_field=None if m.cell_field is None else m.cell_field[finite],
    )


def ear_clip(m: Repair) -> Repair:
    """A non-convex polygon face fanned by the reader folds over itself: ear-clipped."""
    with np.errstate(all="ignore"):  # extents are checked (one clear line) further down
        cells, refanned, too_large = refan(m.nodes, m.cells)
    if too_large:
        warn(
            f"{m.name}: {too_large} non-convex polygon faces with more than {MAX_CORNERS} "
            "corners left fan-triangulated (they overlap themselves); triangulate them in "
            "a modeller"
        )
    return replace(m, cells=cells, refanned=refanned)


def drop_unused(m: Repair) -> Repair:
    """Only the nodes cells use (NaN nodes no cell references must not poison bounds)."""
    used = np.zeros(len(m.nodes), bool)
    used[m.cells.reshape(-1)] = True
    if used.all():
        return m
    remap = np.cumsum(used) - 1
    return replace(
        m,
        nodes=rows(m.nodes, used),
        cells=remap[m.cells],
        node_colors=None if m.node_colors is None else rows(m.node_colors, used),
        file_normals=None if m.file_normals is None else rows(m.file_normals, used),
        uv=None if m.uv is None else rows(m.uv, used),
        node_field=None if m.node_field is None else m.node_field[used],
    )


def split_corners(m: Repair) -> Repair:
    """Per-cell colours (and a per-cell field) become per-node ones by splitting nodes at
    cell corners."""
    if m.cell_colors is None and m.cell_field is None:
        return m
    corner = m.cells.reshape(-1)
    colors: np.ndarray | None
    if m.cell_colors is not None:
        colors = np.repeat(m.cell_colors, 3, axis=0)
    else:
        colors = _at(m.node_colors, corner)
    return replace(
        m,
        nodes=rows(m.nodes, corner),
        node_colors=colors,
        node_field=(
            np.repeat(m.cell_field, 3) if m.cell_field is not None else _at(m.node_field, corner)
        ),
        cell_field=None,
        file_normals=None if m.file_normals is None else rows(m.file_normals, corner),
        uv=None if m.uv is None else rows(m.uv, corner),
        cells=np.arange(len(corner), dtype=np.int64).reshape(-1, 3),
    )


def _at(a: np.ndarray | None, index: np.ndarray) -> np.ndarray | None:
    return None if a is None else np.take(a, index, axis=0)


def to_world(m: Repair, matrix: np.ndarray | None) -> Repair:
    """Nodes and file normals in world space (float64); a mirror keeps cells wound outward."""
    if matrix is None or not len(m.nodes):
        return m
    nodes = m.nodes @ matrix[:3, :3].T + matrix[:3, 3]
    fnormals = m.file_normals
    if fnormals is not None:
        fnormals = fnormals @ np.linalg.inv(matrix[:3, :3])  # rows: n' = M^-T n
    cells = m.cells
    if np.linalg.det(matrix[:3, :3]) < 0:
        cells = cells[:, [0, 2, 1]]  # a mirror flips winding; keep normals outward
    return replace(m, nodes=nodes, file_normals=fnormals, cells=cells, finite=False)


def _column_bounds(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per axis, a column at a time: an axis-0 reduction of (N, 3) is 15x slower."""
    if not len(nodes):
        return np.zeros(3), np.zeros(3)
    cols = [nodes[:, k] for k in range(3)]
    return np.array([c.min() for c in cols]), np.array([c.max() for c in cols])


def check_extent(m: Repair) -> Repair:
    """Refused (one line) where float32 shading or float64 positions lose the shape."""
    name, nodes = m.name, m.nodes
    if not m.finite and not np.isfinite(nodes).all():
        raise MeshError(
            f"{name}: node coordinates overflow after the transform; use a smaller scale"
        )
    lo, hi = _column_bounds(nodes)
    extent = float((hi - lo).max()) if len(nodes) else 0.0
    if 0.0 < extent < EXTENT_RANGE[0] or extent > EXTENT_RANGE[1]:
        raise MeshError(
            f"{name}: the mesh's extent {extent:.3g} is outside "
            f"{EXTENT_RANGE[0]:g} .. {EXTENT_RANGE[1]:g}, where float32 shading "
            "loses its precision; rescale it ([mesh.transform] scale)"
        )
    far = float(max(np.abs(lo).max(), np.abs(hi).max())) if len(nodes) else 0.0
    step = float(np.spacing(far))
    if extent > 0.0 and step > 0.5 * extent * 2.0**-MERGE_BITS:
        # Checked before the merge: its "dropped cells" would otherwise be the first line.
        raise MeshError(
            f"{name}: the mesh (extent {extent:.3g}) lies {far:.3g} from the world origin, "
            f"where float64 coordinates are {step:.3g} apart: its nodes were rounded and its "
            "shape is lost; move it nearer the origin ([mesh.transform] translate)"
        )
    return replace(m, bounds=(lo, hi), bounds_of=nodes)


def merge(m: Repair) -> Repair:
    """Nodes merged by position (relative tolerance); colour seams and file normals keep
    theirs apart, in one position group. Sets `groups` and `group_cells`."""
    nodes, cells = m.nodes, m.cells
    groups, n_groups = position_groups(nodes, copies=len(nodes) > len(cells))
    plain = m.node_colors is None and m.file_normals is None and m.uv is None
    if plain and m.node_field is None and n_groups < len(nodes):
        first = np.full(n_groups, len(nodes), np.int64)
        np.minimum.at(first, groups, np.arange(len(nodes)))
        nodes = rows(nodes, first)
        cells = groups[cells]
        groups = np.arange(n_groups, dtype=np.int64)
    identity = n_groups == len(nodes) and np.array_equal(groups, np.arange(n_groups))
    g = cells if identity else groups[cells]
    return replace(m, nodes=nodes, cells=cells, groups=groups, group_cells=g)


def _distinct(c: np.ndarray) -> np.ndarray:
    return (c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2])


def drop_degenerate(m: Repair) -> Repair:
    """Cells with fewer than 3 distinct position groups dropped; one warning line for all the
    cells dropped so far (refused where none is left)."""
    g = m.group_cells
    assert g is not None  # merge ran
    distinct = _distinct(g)
    dropped = {
        "out-of-range": m.out_of_range,
        "non-finite": m.non_finite,
        "fewer than 3 distinct nodes": int((~distinct).sum()),
    }
    n_bad = m.n_cells - int(distinct.sum())
    if not n_bad:
        return m
    parts = ", ".join(f"{v} {k}" for k, v in dropped.items() if v)
    if not distinct.any():
        raise MeshError(
            f"{m.name}: no valid cells left after dropping {parts}; nothing to "
            "draw (repair the mesh in a modeller)"
        )
    warn(f"{m.name}: dropped {n_bad} of {m.n_cells} cells ({parts})")
    return replace(
        m,
        cells=rows(m.cells, distinct),
        group_cells=rows(g, distinct),
        part=None if m.part is None else m.part[distinct],
    )


def _argsort_unique(key: np.ndarray) -> np.ndarray:
    """np.argsort(key) (unstable), the keys split at a sampled median and each half sorted
    in its own thread above PARALLEL_CELLS (numpy sorts without the GIL: 31 against 44 ms at
    1.3M). Where the keys are distinct the order is the only sorted one either way; ties
    (duplicate cells) are sorted again, stably, by the caller."""
    if len(key) < PARALLEL_CELLS:
        return np.argsort(key)
    pivot = np.median(key[:: max(1, len(key) // 1024)])
    low = key < pivot
    halves = [np.flatnonzero(low), np.flatnonzero(~low)]

    def sort(i: int) -> None:
        idx = halves[i]
        halves[i] = idx[np.argsort(key[idx])]

    in_two([lambda: sort(0), lambda: sort(1)])
    return np.concatenate(halves)


def _canonical_unique(g: np.ndarray) -> np.ndarray:
    """Indices of the cells to draw, in a canonical order: one cell per set of (position-group)
    nodes, whatever its winding, sorted by that set.

    Duplicates cover the same pixels at the same depth, so the first drawn wins anyway; an
    opposite-wound copy (a double-sided sheet) is the same cell seen from its other side,
    which two-sided lighting already draws, and keeping it would cancel the node normals and
    let Gouraud/Phong pixels z-fight between the two sides' illuminations. The first in file
    order is kept. Sorting by node set makes the picture independent of the file's cell order:
    where distinct cells overlap at equal depth (coplanar overlaps in CAD exports), the depth
    test keeps whichever is drawn first, so the file order would otherwise decide the pixels.

    The set's key is (largest, smallest, middle node): a cell comes once its last node has
    appeared, beside the cells that node closes, so the nodes a draw shades were shaded just
    before (on llvmpipe 0.86-0.96x the draw of (smallest, middle, largest) on trimesh's,
    swept and shuffled 1.3M-cell icospheres: docs/benchmarks.md, "The canonical cell order").
    """
    # Each cell's nodes in ascending order, a column at a time (3x cheaper than np.sort(axis=1))
    a, b, c = (np.asarray(g[:, k], np.int64) for k in range(3))
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    mid = a + b + c - lo - hi
    if len(g) and int(hi.max()) < (1 << 21):
        key = (hi << 42) | (lo << 21) | mid
        if (key[1:] > key[:-1]).all():
            return np.arange(len(key))  # the file's order is the canonical one, no duplicates
        order = _argsort_unique(key)  # unstable: 4x cheaper than stable, and ties are rare
        ks = key[order]
        same = ks[1:] == ks[:-1]
        if not same.any():
            return order  # no duplicates (the common case)
        order = np.argsort(key, kind="stable")  # duplicates: keep the first in file order
        ks = key[order]
        dup_sorted = np.r_[False, ks[1:] == ks[:-1]]
    else:
        s = np.stack((hi, lo, mid), axis=1)
        order = np.lexsort((mid, lo, hi))
        ks = s[order]
        dup_sorted = np.r_[False, (ks[1:] == ks[:-1]).all(axis=1)]
    return order[~dup_sorted]


# _sorted_cells' key: a cell's largest, smallest and middle node (_canonical_unique's order),
# 20 bits each, above a 3-bit code of the order its corners give them: code = 4 (a < b) +
# 2 (b < c) + (c < a), one of 1..6 for three distinct nodes. _RANKS[code] is then each
# corner's rank among the three, and _SHIFTS[code] where in the key its node sits (_FIELD:
# the field of each rank, counted from the code up: middle 0, smallest 1, largest 2).
_NODE_BITS = 20
_RANKS = np.zeros((8, 3), np.int64)
for _perm in itertools.permutations(range(3)):
    _RANKS[4 * (_perm[0] < _perm[1]) + 2 * (_perm[1] < _perm[2]) + (_perm[2] < _perm[0])] = _perm
_FIELD = np.array([1, 0, 2])
_SHIFTS = 3 + _NODE_BITS * _FIELD[_RANKS]


def _sorted_cells(cells: np.ndarray) -> np.ndarray | None:
    """The cells in _canonical_unique's order, each as the file wound it (the same array
    as rows(cells, _canonical_unique(cells))), or None where this way cannot tell: a node
    index of 2**20 or more, or a duplicate cell (the caller's path keeps the first one).

    Why: on a clean mesh in another tool's order an argsort of the keys and a gather of the
    cells' rows by it were most of the load (63 and 30 ms at 1.3M cells). Here each cell's
    key also carries how its corners order its nodes, so the keys themselves are sorted (a
    value sort: 13 ms) and the cells are read back out of them (19 ms), without a gather.
    Cells must have three distinct nodes (drop_degenerate ran)."""
    n = len(cells)
    if not n:
        return None
    key = np.empty(n, np.int64)
    top = [0]  # each range's largest node (list.append: atomic across the two threads)

    def encode(lo: int, hi: int) -> None:
        a, b, c = (np.asarray(cells[lo:hi, k], np.int64) for k in range(3))
        small = np.minimum(np.minimum(a, b), c)
        large = np.maximum(np.maximum(a, b), c)
        top.append(int(large.max()) if hi > lo else 0)
        k = key[lo:hi]
        np.add(a, b, out=k)
        k += c
        k -= small
        k -= large  # the middle node
        k <<= 3
        k |= small << (3 + _NODE_BITS)
        k |= large << (3 + 2 * _NODE_BITS)
        code = (a < b).view(np.uint8) << 2
        code |= (b < c).view(np.uint8) << 1
        code |= (c < a).view(np.uint8)
        k |= code

    _halves(encode, n)
    if max(top) >= 1 << _NODE_BITS:
        return None
    done = bool((key[1:] > key[:-1]).all())  # the file's order is the canonical one
    ks = key if done else np.sort(key)
    nodes = ks >> 3
    if (nodes[1:] == nodes[:-1]).any():
        return None  # duplicates
    if done:
        return cells
    out = np.empty((n, 3), np.int64)
    mask = (1 << _NODE_BITS) - 1

    def decode(lo: int, hi: int) -> None:
        part = ks[lo:hi]
        code = part & 7
        for k in range(3):
            col = out[lo:hi, k]
            np.right_shift(part, _SHIFTS[:, k].take(code), out=col)
            col &= mask

    _halves(decode, n)
    return out.astype(cells.dtype, copy=False)


def canonical_order(m: Repair) -> Repair:
    """Duplicate cells dropped silently and the rest in a canonical order (_canonical_unique);
    with parts, grouped by part and canonical within each (parts are drawn in runs)."""
    assert m.group_cells is not None  # merge ran
    if m.part is None and m.group_cells is m.cells:  # no parts, no node split off its group
        fast = _sorted_cells(m.cells)
        if fast is not None:
            return replace(m, cells=fast, group_cells=None, duplicates=0)
    keep = _canonical_unique(m.group_cells)
    duplicates = len(m.cells) - len(keep)
    part = m.part
    if part is not None:
        keep = keep[np.argsort(part[keep], kind="stable")]
    return replace(
        m,
        cells=rows(m.cells, keep),
        part=None if part is None else part[keep],
        group_cells=None,
        duplicates=duplicates,
    )


def unit_normals(m: Repair) -> Repair:
    """The file's normals made unit length; zero or non-finite ones become zero."""
    fnormals = m.file_normals
    if fnormals is None:
        return m
    ln = np.sqrt(np.einsum("ij,ij->i", fnormals, fnormals))
    ok = np.isfinite(ln) & (ln > 0)
    fnormals = np.divide(fnormals, ln[:, None], out=np.zeros_like(fnormals), where=ok[:, None])
    return replace(m, file_normals=fnormals)


def repair(
    raw: RawMesh,
    name: str,
    matrix: np.ndarray | None,
    mode: str,
    use_file_colors: bool,
    field: tuple[np.ndarray, bool] | None = None,
) -> Repair:
    """Every stage, in order: a RawMesh's cells -> drawable world-space cells."""
    m = start(raw, name, mode, use_file_colors, field)
    m = check_colors(m, raw.colors_nonfinite)
    m = drop_unusable(m)
    m = ear_clip(m)
    m = drop_unused(m)
    m = split_corners(m)
    m = to_world(m, matrix)
    m = check_extent(m)
    m = merge(m)
    m = drop_degenerate(m)
    m = canonical_order(m)
    return unit_normals(m)
