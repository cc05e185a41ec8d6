"""Cell and node normals, in float64 and vectorised: the cell normal is the cross product of
two edges; the node normal is the mean of the adjacent cell normals, with nodes at one
position sharing one normal (position groups) and cancelled sums falling back to the
largest adjacent cell's normal.
"""

from __future__ import annotations

from collections.abc import Callable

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
    return (
        np.ascontiguousarray(nodes[:, 0]),
        np.ascontiguousarray(nodes[:, 1]),
        np.ascontiguousarray(nodes[:, 2]),
    )


def _extent(X: np.ndarray, Y: np.ndarray, Z: np.ndarray) -> float:
    """Largest side of the bounding box (per column: an axis-0 reduction of an (N, 3) array
    is about 15x slower)."""
    return float(max(np.ptp(X), np.ptp(Y), np.ptp(Z))) if len(X) else 0.0


def _unit_columns(
    nodes: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    longest: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell normal components and doubled areas from corner index columns (degenerate -> 0).
    `longest`, if given (length M), gets each cell's longest squared edge, from the edges
    already in cache (slivers.py's bound: no separate pass over the cells for it).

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
        if longest is not None:
            ll = longest[lo:hi]
            np.multiply(ux, ux, out=ll)
            ll += np.multiply(uy, uy, out=tmp)
            ll += np.multiply(uz, uz, out=tmp)
            lv = np.multiply(vx, vx)
            lv += np.multiply(vy, vy, out=tmp)
            lv += np.multiply(vz, vz, out=tmp)
            np.maximum(ll, lv, out=ll)
            vx -= ux  # the third edge, c - b (vx.. are not read again)
            vy -= uy
            vz -= uz
            np.multiply(vx, vx, out=lv)
            lv += np.multiply(vy, vy, out=tmp)
            lv += np.multiply(vz, vz, out=tmp)
            np.maximum(ll, lv, out=ll)
        ok = area2 > floor
        if ok.all():
            cx /= area2
            cy /= area2
            cz /= area2
        else:
            for v in (cx, cy, cz):
                v[:] = np.divide(v, area2, out=np.zeros_like(v), where=ok)
            area2[~ok] = 0.0

    _halves(part, m)
    return out[0], out[1], out[2], out[3]


def _corner_columns(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.ascontiguousarray(cells[:, 0], dtype=np.intp),
        np.ascontiguousarray(cells[:, 1], dtype=np.intp),
        np.ascontiguousarray(cells[:, 2], dtype=np.intp),
    )


def any_cell_area(nodes: np.ndarray, cells: np.ndarray, probe: int = 256) -> bool:
    """Does any cell have an area above the degenerate threshold (a non-zero row of
    cell_normals)? The first `probe` cells are tried first, against the whole mesh's extent
    as cell_normals uses it: on a drawable mesh one of them almost always answers, so the
    check that a mesh is not all zero-area cells no longer computes every cell normal (96 ms
    at 1.3M cells)."""
    if not len(cells):
        return False
    cols = _corner_columns(cells[:probe])
    if (_unit_columns(nodes, *cols)[3] > 0).any():
        return True
    if len(cells) <= probe:
        return False
    return bool((_unit_columns(nodes, *_corner_columns(cells))[3] > 0).any())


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
    starts = np.flatnonzero(first)
    ids = np.empty(len(k), np.int64)
    ids[order] = np.repeat(np.arange(len(starts)), np.diff(starts, append=len(k)))
    return ids, order, starts


def _all_distinct(key: np.ndarray) -> bool:
    """No two equal keys: a sort without its order (4x cheaper than argsort)."""
    k = np.sort(key)
    return not (k[1:] == k[:-1]).any()


def position_groups(nodes: np.ndarray, copies: bool = False) -> tuple[np.ndarray, int]:
    """Group id per node: nodes within the merge tolerance (extent * 2**-MERGE_BITS) share one.

    `copies` says exact copies are likely (a soup: more nodes than cells); it only changes
    which test runs first, never the result.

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
    # A soup (an STL: every corner its own node) repeats each position exactly a few times.
    # Exact copies share both grids' cells, so one stands for all: the components are found
    # over the first node at each position only (every occupied A cell holds one, so the
    # A-cell ids and the labels are the ones all nodes would give), 6x fewer to sort.
    index = np.arange(n)
    head = _exact_heads(cols) if copies else None
    if head is None or np.array_equal(head, index):
        ka = _grid_key(cols, lo, scale, 0.25)
        kb = None
        if _all_distinct(ka):
            kb = _grid_key(cols, lo, scale, 0.75)
            if _all_distinct(kb):
                return np.arange(n, dtype=np.int64), n  # no two nodes share a grid cell
        if head is None:
            head = _exact_heads(cols)
    reps = np.flatnonzero(head == index)
    if len(reps) < n:
        sub = tuple(c[reps] for c in cols)
        ka = _grid_key(sub, lo, scale, 0.25)
        kb = None
    else:
        sub = cols
    if kb is None:
        kb = _grid_key(sub, lo, scale, 0.75)
    # The two grids' sorts are independent: one thread each (numpy sorts without the GIL).
    ids: list = [None, None]
    jobs = [
        lambda k=k, key=key: ids.__setitem__(k, _sorted_ids(key)) for k, key in enumerate((ka, kb))
    ]
    run_jobs(jobs, len(ka) >= PARALLEL_CELLS)
    label = _components(*ids)
    present = np.zeros(len(ids[0][2]), bool)
    present[label] = True
    remap = np.cumsum(present) - 1
    if len(reps) == n:
        return remap[label], int(present.sum())
    at = np.empty(n, np.int64)  # a rep's place among the reps
    at[reps] = np.arange(len(reps))
    return remap[label][at[head]], int(present.sum())


def _grid_key(cols: tuple, lo: np.ndarray, scale: float, offset: float) -> np.ndarray:
    """Cell key (qx << 2 bits) | (qy << bits) | qz of the grid shifted by `offset` cells,
    built a column at a time (no (N, 3) temporaries: a soup's 4M nodes made those 1.2 s of
    page faults and strides)."""
    bits = MERGE_BITS + 1
    n = len(cols[0])
    key, t = np.zeros(n, np.int64), np.empty(n)
    for k, c in enumerate(cols):
        np.subtract(c, lo[k], out=t)
        t *= scale
        t += offset
        np.floor(t, out=t)
        key <<= bits
        key |= t.astype(np.int64)
    return key


# The golden-ratio multiplier: the product carries every input bit into the top bits the
# hash keeps, the shift folds them back for the next column (float32 data in float64 has 29
# zero low bits, which a plain sum of products would leave to collide). Collisions only cost
# time: they are checked.
_MIX = np.uint64(0x9E3779B97F4A7C15)


def _exact_heads(cols: tuple) -> np.ndarray:
    """Per node, the first node at exactly its position (by one sort of a hash; a node whose
    hash collides with another position's is its own head, so the result is always exact).

    Packing the index into the hash's low bits makes the sort a plain value sort, 5x cheaper
    than an argsort of 4M keys; the elementwise passes run on the two halves in two threads
    (each value computed as one pass would), in place where they can (fresh pages cost).
    """
    n = len(cols[0])
    b = max(1, (n - 1).bit_length())
    low = np.uint64((1 << b) - 1)
    index = np.arange(n, dtype=np.intp)
    h = np.zeros(n, np.uint64)

    def hash_part(lo: int, hi: int) -> None:
        g, t = h[lo:hi], np.empty(hi - lo, np.uint64)
        with np.errstate(over="ignore"):
            for c in cols:  # multiply-xorshift over (h ^ coordinate bits), per column
                g ^= np.ascontiguousarray(c[lo:hi], np.float64).view(np.uint64)
                g *= _MIX
                g ^= np.right_shift(g, np.uint64(32), out=t)
        g &= ~low
        g |= index[lo:hi].view(np.uint64)

    _halves(hash_part, n)
    h.sort()
    order = np.bitwise_and(h, low).view(np.intp)
    h >>= np.uint64(b)
    first = np.empty(n, bool)
    first[0] = True
    np.not_equal(h[1:], h[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    # the least index of each hash run, per slot (np.repeat: 3x cheaper than cumsum + take)
    lead = np.repeat(order[starts], np.diff(starts, append=n))
    head = np.empty(n, np.intp)
    head[order] = lead
    del lead, order

    def check_part(lo: int, hi: int) -> None:
        hd = head[lo:hi]
        same = np.ones(hi - lo, bool)
        for c in cols:
            same &= c[lo:hi] == c.take(hd)
        np.copyto(hd, index[lo:hi], where=~same)

    _halves(check_part, n)
    return head


# Above PARALLEL_CELLS each thread takes its half in runs of this many items, so that an
# elementwise pass's temporaries stay in cache: _unit_columns at 1.3M cells took 39.5 ms in
# two half-length calls, 16.0 ms in runs of 32,768 (23.6 in runs of 8,192, 19.6 of 131,072).
CHUNK = 32_768


def _halves(part: Callable[[int, int], None], n: int) -> None:
    """part(0, n), or above PARALLEL_CELLS the two halves in two threads, each as part()
    over consecutive runs of CHUNK items. `part` must be elementwise over its range (no
    result may depend on where a range starts or ends): the results are then the same."""
    if n < PARALLEL_CELLS:
        part(0, n)
        return

    def runs(lo: int, hi: int) -> None:
        for a in range(lo, hi, CHUNK):
            part(a, min(a + CHUNK, hi))

    in_two([lambda: runs(0, n // 2), lambda: runs(n // 2, n)])


def _components(a_ids: tuple, b_ids: tuple) -> np.ndarray:
    """Per node, the least A-cell id of its connected component of the two partitions
    (each given as _sorted_ids's ids, order and run starts)."""
    a, order_a, starts_a = a_ids
    b, order_b, starts_b = b_ids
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
    return node_normals_and_cells(nodes, cells, groups)[0]


def node_normals_and_cells(
    nodes: np.ndarray,
    cells: np.ndarray,
    groups: np.ndarray | None = None,
    sums: dict | None = None,
) -> tuple[np.ndarray, tuple, tuple]:
    """(node_normals(...), the corner index columns, (ux, uy, uz, doubled area) of the unit
    cell normals it averaged): for callers that need the cell normals too (creases.py),
    which then need not compute them again (47 ms at 1.3M cells). `sums`, if given, gets
    per position group the length of the summed unit normals ("length") and the count of
    non-degenerate corners ("count"), and per cell its longest squared edge ("longest"):
    creases.py bounds every corner's angle to its node normal, and slivers.py the cells'
    smallest angles, from them."""
    if groups is None:
        groups, n_groups = position_groups(nodes)
    else:
        n_groups = int(groups.max()) + 1 if len(groups) else 0
    cols = _corner_columns(cells)
    longest = None if sums is None else np.empty(len(cells))
    ux, uy, uz, area2 = _unit_columns(nodes, *cols, longest=longest)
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
    if sums is not None:
        sums.update(length=length, count=count, longest=longest)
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
    return (out if identity else out[groups]), cols, (ux, uy, uz, area2)


# --------------------------------------------------------------------------- loading
