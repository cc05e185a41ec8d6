"""Cell and node normals, in float64 and vectorised: the cell normal is the cross product of
two edges; the node normal is the mean of the adjacent cell normals, with nodes at one
position sharing one normal (position groups) and cancelled sums falling back to the
largest adjacent cell's normal.
"""

from __future__ import annotations

import numpy as np

# Positions closer than about extent * 2**-20 (1e-6 of the extent, below float32's step
# at the scene origin's distance) are one node.
MERGE_BITS = 20
# A cell whose doubled area is below this share of extent**2 is degenerate (no normal).
DEGENERATE_AREA = 1e-14
# A node normal sum shorter than this share of its cell count has cancelled.
CANCELLED = 1e-6


def _unit_columns(
    nodes: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell normal components and doubled areas from corner index columns (degenerate -> 0).

    Column arrays and np.take: gathers of one coordinate at a time stay in cache, which makes
    this several times faster than row gathers and np.cross on (M, 3) arrays.
    """
    X, Y, Z = (np.ascontiguousarray(nodes[:, k]) for k in range(3))
    x0, y0, z0 = X.take(a), Y.take(a), Z.take(a)
    ux, uy, uz = X.take(b) - x0, Y.take(b) - y0, Z.take(b) - z0
    vx, vy, vz = X.take(c) - x0, Y.take(c) - y0, Z.take(c) - z0
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    area2 = np.sqrt((cx * cx + cz * cz) + cy * cy)  # einsum's order: equal-area ties as before
    ext = float(max(np.ptp(X), np.ptp(Y), np.ptp(Z))) if len(nodes) else 0.0
    ok = area2 > DEGENERATE_AREA * ext * ext
    if ok.all():
        return cx / area2, cy / area2, cz / area2, area2
    units = [np.divide(v, area2, out=np.zeros_like(v), where=ok) for v in (cx, cy, cz)]
    return units[0], units[1], units[2], np.where(ok, area2, 0.0)


def _corner_columns(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tuple(np.ascontiguousarray(cells[:, k], dtype=np.intp) for k in range(3))


def cell_normals(nodes: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit cell normals (cross product of two edges) and doubled areas; degenerate -> 0."""
    ux, uy, uz, area2 = _unit_columns(nodes, *_corner_columns(cells))
    return np.stack([ux, uy, uz], axis=1), area2


def _sorted_ids(key: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compact ids of equal keys, with the sort order and the start of each run (one sort)."""
    order = np.argsort(key)  # ids, runs and run minima do not depend on the order within a run
    k = key[order]
    first = np.empty(len(k), bool)
    first[0] = True
    np.not_equal(k[1:], k[:-1], out=first[1:])
    ids = np.empty(len(k), np.int64)
    ids[order] = np.cumsum(first) - 1
    return ids, order, np.flatnonzero(first)


def position_groups(nodes: np.ndarray) -> tuple[np.ndarray, int]:
    """Group id per node: nodes within the merge tolerance (extent * 2**-MERGE_BITS) share one.

    Two grids, offset by a quarter and three quarters of a cell, are united: a single grid
    splits near-equal nodes that straddle a cell boundary (symmetric meshes put whole planes
    of nodes on the boundaries of a grid anchored at the bounds), and a node pair closer than
    half a cell is split by at most one of the two grids on each axis.
    """
    n = len(nodes)
    if n == 0:
        return np.zeros(0, np.int64), 0
    lo = nodes.min(axis=0)
    span = float(np.ptp(nodes, axis=0).max())
    if span == 0.0:
        return np.zeros(n, np.int64), 1
    f = (nodes - lo) * (float(1 << MERGE_BITS) / span)  # 0 .. 2**MERGE_BITS
    bits = MERGE_BITS + 1

    def grid(offset: float) -> np.ndarray:
        q = np.floor(f + offset).astype(np.int64)
        return (q[:, 0] << (2 * bits)) | (q[:, 1] << bits) | q[:, 2]

    a, order_a, starts_a = _sorted_ids(grid(0.25))
    b, order_b, starts_b = _sorted_ids(grid(0.75))
    if len(starts_a) == n and len(starts_b) == n:
        return np.arange(n, dtype=np.int64), n  # no two nodes share a cell of either grid
    label = a
    for _ in range(64):  # connected components of the two partitions; 1-2 rounds in practice
        via_b = np.minimum.reduceat(label[order_b], starts_b)[b]
        new = np.minimum.reduceat(via_b[order_a], starts_a)[a]
        if np.array_equal(new, label):
            break
        label = new
    present = np.zeros(len(starts_a), bool)
    present[label] = True
    remap = np.cumsum(present) - 1
    return remap[label], int(present.sum())


def node_normals(
    nodes: np.ndarray, cells: np.ndarray, groups: np.ndarray | None = None
) -> np.ndarray:
    """The lecture's node normal: normalised mean of the adjacent unit cell normals.

    Degenerate cells are left out. Where the mean cancels (double-sided sheets, opposite-wound
    duplicates) the largest adjacent cell's normal is used; a node with no usable cell gets
    +z (it is only reached by degenerate cells, which cover no pixels).
    """
    if groups is None:
        groups, n_groups = position_groups(nodes)
    else:
        n_groups = int(groups.max()) + 1 if len(groups) else 0
    cols = _corner_columns(cells)
    ux, uy, uz, area2 = _unit_columns(nodes, *cols)
    # Merged meshes have one node per group (groups = 0..n-1): no remapping needed.
    identity = n_groups == len(groups) and np.array_equal(groups, np.arange(n_groups))
    corner = cols if identity else tuple(groups.take(c) for c in cols)
    acc = np.empty((n_groups, 3))
    for k, u in enumerate((ux, uy, uz)):
        acc[:, k] = sum(np.bincount(g, weights=u, minlength=n_groups) for g in corner)
    used = area2 > 0
    if used.all():
        count = sum(np.bincount(g, minlength=n_groups) for g in corner)
    else:
        count = sum(np.bincount(g[used], minlength=n_groups) for g in corner)
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    bad = length <= CANCELLED * np.maximum(count, 1.0)
    out = np.zeros_like(acc)
    good = ~bad
    if good.all():
        np.divide(acc, length[:, None], out=out)
    else:
        out[good] = acc[good] / length[good, None]
    if bad.any():
        out[bad] = (0.0, 0.0, 1.0)
        # Largest adjacent non-degenerate cell, only over the corners of cancelled groups.
        unit = np.stack([ux, uy, uz], axis=1)
        corner_group = np.stack(corner, axis=1).reshape(-1)
        corner_area = np.repeat(area2, 3)
        sel = np.nonzero(bad[corner_group] & (corner_area > 0))[0]
        if len(sel):
            order = np.lexsort((corner_area[sel], corner_group[sel]))
            sel = sel[order]
            g = corner_group[sel]
            last = np.r_[g[1:] != g[:-1], True]
            out[g[last]] = unit[sel[last] // 3]
    return out if identity else out[groups]


# --------------------------------------------------------------------------- loading
