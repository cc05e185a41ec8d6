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


# Above this many cells, elementwise work and the bincounts run in two threads (numpy
# releases the GIL in both; the machines this targets have two cores or more). The split
# never changes a result: elementwise work is split by cells, sums by component.
PARALLEL_CELLS = 200_000


def in_two(jobs: list) -> None:
    """Run the callables, half of them in a second thread (in order within each half)."""
    import threading

    half = (len(jobs) + 1) // 2
    errors: list[BaseException] = []

    def run_first() -> None:
        try:
            for job in jobs[:half]:
                job()
        except BaseException as e:  # noqa: BLE001 (re-raised in the caller's thread)
            errors.append(e)

    t = threading.Thread(target=run_first, name="viewer-normals")
    t.start()
    try:
        for job in jobs[half:]:
            job()
    finally:
        t.join()
    if errors:
        raise errors[0]


def run_jobs(jobs: list, parallel: bool) -> None:
    if parallel and len(jobs) > 1:
        in_two(jobs)
    else:
        for job in jobs:
            job()


def _columns(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tuple(np.ascontiguousarray(nodes[:, k]) for k in range(3))


def _extent(X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> float:
    """Largest side of the bounding box (per column: an axis-0 reduction of an (N, 3) array
    is about 15x slower)."""
    return float(max(np.ptp(X), np.ptp(Y), np.ptp(Z))) if len(X) else 0.0


def _unit_columns(
    nodes: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell normal components and doubled areas from corner index columns (degenerate -> 0).

    Column arrays and np.take: gathers of one coordinate at a time stay in cache, which makes
    this several times faster than row gathers and np.cross on (M, 3) arrays. Written into
    one buffer, the two halves of the cells in two threads; every value is computed by the
    same operations in the same order as one pass would (bit-identical).
    """
    X, Y, Z = _columns(nodes)
    ext = _extent(X, Y, Z)
    floor = DEGENERATE_AREA * ext * ext
    m = len(a)
    out = np.empty((4, m))

    def part(lo: int, hi: int) -> None:
        cx, cy, cz, area2 = out[:, lo:hi]
        ia, ib, ic = a[lo:hi], b[lo:hi], c[lo:hi]
        x0, y0, z0 = X.take(ia), Y.take(ia), Z.take(ia)
        ux, uy, uz = X.take(ib), Y.take(ib), Z.take(ib)
        ux -= x0
        uy -= y0
        uz -= z0
        vx, vy, vz = X.take(ic), Y.take(ic), Z.take(ic)
        vx -= x0
        vy -= y0
        vz -= z0
        tmp = np.empty(hi - lo)
        np.multiply(uy, vz, out=cx)
        cx -= np.multiply(uz, vy, out=tmp)
        np.multiply(uz, vx, out=cy)
        cy -= np.multiply(ux, vz, out=tmp)
        np.multiply(ux, vy, out=cz)
        cz -= np.multiply(uy, vx, out=tmp)
        # einsum's order, (x^2 + z^2) + y^2: equal-area ties as before
        np.multiply(cx, cx, out=area2)
        area2 += np.multiply(cz, cz, out=tmp)
        area2 += np.multiply(cy, cy, out=tmp)
        np.sqrt(area2, out=area2)
        ok = area2 > floor
        if ok.all():
            cx /= area2
            cy /= area2
            cz /= area2
        else:
            for v in (cx, cy, cz):
                v[:] = np.divide(v, area2, out=np.zeros_like(v), where=ok)
            area2[~ok] = 0.0

    if m >= PARALLEL_CELLS:
        half = m // 2
        in_two([lambda: part(0, half), lambda: part(half, m)])
    else:
        part(0, m)
    return out[0], out[1], out[2], out[3]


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


def _all_distinct(key: np.ndarray) -> bool:
    """No two equal keys: a sort without its order (4x cheaper than argsort)."""
    k = np.sort(key)
    return not (k[1:] == k[:-1]).any()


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
    cols = _columns(nodes)
    lo = np.array([c.min() for c in cols])
    span = _extent(*cols)
    if span == 0.0:
        return np.zeros(n, np.int64), 1
    scale = float(1 << MERGE_BITS) / span  # coordinates to 0 .. 2**MERGE_BITS
    bits = MERGE_BITS + 1
    # Cell keys (qx << 2 bits) | (qy << bits) | qz of both grids, built a column at a time
    # (no (N, 3) temporaries: a soup's 4M nodes made those 1.2 s of page faults and strides)
    ka, kb = np.zeros(n, np.int64), np.zeros(n, np.int64)
    f, t = np.empty(n), np.empty(n)
    for k, c in enumerate(cols):
        np.subtract(c, lo[k], out=f)
        f *= scale
        for key, offset in ((ka, 0.25), (kb, 0.75)):
            np.add(f, offset, out=t)
            np.floor(t, out=t)
            key <<= bits
            key |= t.astype(np.int64)
    if _all_distinct(ka) and _all_distinct(kb):
        return np.arange(n, dtype=np.int64), n  # no two nodes share a cell of either grid
    a, order_a, starts_a = _sorted_ids(ka)
    # A soup (an STL: every corner its own node) repeats each position exactly a few times.
    # Such copies share both grids' cells, so one stands for all: the components are found
    # over the representatives only, with the same A-cell ids (every occupied A cell keeps
    # its first node), hence the same labels, 6x fewer nodes to sort and sweep.
    head = order_a[starts_a][a]  # the first node of each node's A cell
    same = (cols[0] == cols[0][head]) & (cols[1] == cols[1][head]) & (cols[2] == cols[2][head])
    rep = np.where(same, head, np.arange(n))
    reps = np.flatnonzero(rep == np.arange(n))
    if len(reps) < n:
        at = np.empty(n, np.int64)
        at[reps] = np.arange(len(reps))
        a_r, order_ar, starts_ar = _sorted_ids(ka[reps])  # a_r == a[reps]
        label = _components(a_r, order_ar, starts_ar, kb[reps])[at[rep]]
    else:
        label = _components(a, order_a, starts_a, kb)
    present = np.zeros(len(starts_a), bool)
    present[label] = True
    remap = np.cumsum(present) - 1
    return remap[label], int(present.sum())


def _components(
    a: np.ndarray, order_a: np.ndarray, starts_a: np.ndarray, kb: np.ndarray
) -> np.ndarray:
    """Per node, the least A-cell id of its connected component of the two partitions."""
    b, order_b, starts_b = _sorted_ids(kb)
    label = a
    for _ in range(64):  # connected components of the two partitions; 1-2 rounds in practice
        via_b = np.minimum.reduceat(label[order_b], starts_b)[b]
        new = np.minimum.reduceat(via_b[order_a], starts_a)[a]
        if np.array_equal(new, label):
            break
        label = new
    return label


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
    used = area2 > 0
    every = bool(used.all())
    got: dict = {}

    def component(k: int, u: np.ndarray) -> None:
        acc[:, k] = sum(np.bincount(g, weights=u, minlength=n_groups) for g in corner)

    def counts() -> None:
        if every:
            got["count"] = sum(np.bincount(g, minlength=n_groups) for g in corner)
        else:
            got["count"] = sum(np.bincount(g[used], minlength=n_groups) for g in corner)

    jobs = [lambda: component(0, ux), lambda: component(1, uy)]
    jobs += [lambda: component(2, uz), counts]
    run_jobs(jobs, len(cells) >= PARALLEL_CELLS)  # each sum in one thread, in one order
    count = got["count"]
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
