"""Undo wrong fan triangulations: a non-convex polygon face fanned from one corner overlaps.

trimesh (OBJ, PLY, OFF) and our plain OBJ reader turn each polygon face (c, x1, ..., xm) into
the fan (c, x1, x2), (c, x2, x3), ...: right for convex faces, wrong for a non-convex one,
whose fan triangles fold over each other and over what should be a hole (wallhole.obj's
notched walls). Overlapping coplanar cells z-fight: which one a pixel shows depends on depth
rounding at that sample, so the picture changes with a quarter-pixel camera move.

A fan is recognised from the cell list alone: consecutive cells (c, a, b), (c, b, d), ...
(same first node, each starting on the previous one's last edge), at least 3 of them (a
5-gon or more), with every corner in one plane. Chained cells have consistent winding by
construction, so a cell whose normal opposes the polygon's vector area is folded over:
only then is the polygon ear-clipped in its plane (a simple polygon: as many cells as the
fan; a self-intersecting one is left as it was). Convex and star-shaped fans, closed rings
and curved fans (a sphere's pole cap) are left untouched. Vectorised over cells; the Python
ear-clipping loop runs only over the vertices of the broken fans.
"""

from __future__ import annotations

import numpy as np

# Corners further from the polygon's plane than this share of its size: not planar.
PLANAR = 1e-6
# Orientations below this share of |edge|^2 count as collinear (a straight corner).
STRAIGHT = 1e-12
# Folded polygons with more corners than this are left fanned (ear-clipping is quadratic and
# runs in Python); build() says how many with one warning line.
MAX_CORNERS = 256


def _runs(
    cells: np.ndarray, min_cells: int = 3, nodes: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Chained fan ranges; with `nodes`, a chain is also cut where the next cell leaves the
    previous one's plane (the next face, starting at the same corner, is not this polygon)."""
    empty = np.zeros(0, np.int64)
    if len(cells) < min_cells:
        return empty, empty
    link = (cells[1:, 0] == cells[:-1, 0]) & (cells[1:, 1] == cells[:-1, 2])
    if not link.any():
        return empty, empty
    if nodes is not None:
        i = np.flatnonzero(link)
        c = nodes[cells[i, 0]]
        u, v, w = nodes[cells[i, 1]] - c, nodes[cells[i, 2]] - c, nodes[cells[i + 1, 2]] - c
        det = np.einsum("ij,ij->i", u, np.cross(v, w))
        scale = np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1) * np.linalg.norm(w, axis=1)
        link[i[np.abs(det) > PLANAR * scale]] = False
    edges = np.diff(np.r_[0, link.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) + 1  # link ranges
    keep = stops - starts >= min_cells
    return starts[keep], stops[keep]


def fan_runs(cells: np.ndarray, min_cells: int = 3) -> list[tuple[int, int]]:
    """[start, stop) ranges of consecutive cells chained as a fan of at least `min_cells`."""
    return [(int(a), int(b)) for a, b in zip(*_runs(cells, min_cells), strict=True)]


def _polygon(cells: np.ndarray, start: int, stop: int) -> np.ndarray:
    run = cells[start:stop]
    return np.r_[run[0, 0], run[0, 1], run[:, 2]]


def _folded(nodes: np.ndarray, cells: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """(start, stop, vector area) of the folded fans; see folded_fans."""
    starts, stops = _runs(cells, nodes=nodes)
    if not len(starts):
        return []
    lengths = stops - starts
    offsets = np.r_[0, np.cumsum(lengths)[:-1]]  # each run's first row among `rows`
    rows = np.repeat(starts - offsets, lengths) + np.arange(lengths.sum())
    run_of = np.repeat(np.arange(len(starts)), lengths)
    c, p1, p2 = (nodes[cells[rows, k]] for k in range(3))
    tri = np.cross(p1 - c, p2 - c)  # the fan cells' doubled vector areas
    area = np.add.reduceat(tri, offsets, axis=0)
    n = np.linalg.norm(area, axis=1)
    unit = np.divide(area, n[:, None], out=np.zeros_like(area), where=n[:, None] > 0)
    reach = np.maximum(np.linalg.norm(p1 - c, axis=1), np.linalg.norm(p2 - c, axis=1))
    size = np.maximum.reduceat(reach, offsets)
    off = np.maximum(
        np.abs(np.einsum("ij,ij->i", p1 - c, unit[run_of])),
        np.abs(np.einsum("ij,ij->i", p2 - c, unit[run_of])),
    )
    planar = (np.maximum.reduceat(off, offsets) <= PLANAR * size) & (n > 0) & (size > 0)
    folded_cell = np.einsum("ij,ij->i", tri, area[run_of]) < -STRAIGHT * (size * size * n)[run_of]
    folded = np.logical_or.reduceat(folded_cell, offsets) & planar
    out = []
    for k in np.flatnonzero(folded):
        start, stop = int(starts[k]), int(stops[k])
        poly = _polygon(cells, start, stop)
        if len(np.unique(poly)) == len(poly):  # else a ring around a node: not one polygon
            out.append((start, stop, area[k]))
    return out


def folded_fans(nodes: np.ndarray, cells: np.ndarray) -> list[tuple[int, int]]:
    """The fan runs that are planar polygons with a folded-over cell (see the module doc).

    Screened for all runs at once (vector areas, plane distances and orientation signs by
    reduceat); the per-run check of repeated corners runs only on the folded ones.
    """
    return [(start, stop) for start, stop, _ in _folded(nodes, cells)]


def ear_clip(points: np.ndarray, normal: np.ndarray) -> np.ndarray | None:
    """Triangles (k, 3) of local corner indices of a simple planar polygon, wound like it.

    Straight corners become zero-area cells (kept, so neighbours sharing the corner see no
    T-junction). None if the polygon is not simple (edges cross, or no ear is left: a
    keyhole whose bridge repeats a position). Plain Python floats: a polygon has few corners.
    """
    axis = int(np.argmax(np.abs(normal)))
    u, v = [(1, 2), (2, 0), (0, 1)][axis]
    xy = points[:, [u, v]].astype(np.float64)
    if normal[axis] < 0:
        xy = xy[:, ::-1]  # counter-clockwise in the projection, like the polygon's normal
    eps = STRAIGHT * float(np.ptp(xy, axis=0).max()) ** 2
    if not _simple(xy, eps):
        return None
    X, Y = xy[:, 0].tolist(), xy[:, 1].tolist()

    def cross(a: int, b: int, c: int) -> float:
        return (X[b] - X[a]) * (Y[c] - Y[a]) - (Y[b] - Y[a]) * (X[c] - X[a])

    def inside(a: int, b: int, c: int, p: int) -> bool:
        if (X[p], Y[p]) in ((X[a], Y[a]), (X[c], Y[c])):
            return False
        return cross(a, b, p) >= -eps and cross(b, c, p) >= -eps and cross(c, a, p) >= -eps

    idx = list(range(len(X)))
    tris: list[tuple[int, int, int]] = []
    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % m]
            turn = cross(a, b, c)
            if turn < -eps:
                continue  # reflex corner
            if turn > eps and any(inside(a, b, c, p) for p in idx if p != a and p != b and p != c):
                continue  # another corner lies in this ear
            tris.append((a, b, c))
            del idx[k]
            break
        else:
            return None
    tris.append((idx[0], idx[1], idx[2]))
    return np.asarray(tris, np.int64)


def _simple(xy: np.ndarray, eps: float) -> bool:
    """No two non-adjacent edges cross properly (plain Python floats: at most MAX_CORNERS
    corners reach here, where numpy's per-call overhead would dominate)."""
    n = len(xy)
    X, Y = xy[:, 0].tolist(), xy[:, 1].tolist()

    def side(p: int, q: int, r: int) -> float:
        return (X[q] - X[p]) * (Y[r] - Y[p]) - (Y[q] - Y[p]) * (X[r] - X[p])

    for i in range(n):
        i2 = (i + 1) % n
        for j in range(i + 2, n if i else n - 1):  # the last edge is adjacent to the first
            j2 = (j + 1) % n
            d1, d2 = side(i, i2, j), side(i, i2, j2)
            if (d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps):
                d3, d4 = side(j, j2, i), side(j, j2, i2)
                if (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps):
                    return False
    return True


def refan(nodes: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, int, int]:
    """`cells` with each folded fan replaced by an ear-clipping of its polygon; how many
    polygons were re-triangulated, and how many folded ones were left fanned because they
    have more than MAX_CORNERS corners (the cell count and order are otherwise unchanged)."""
    runs = _folded(nodes, cells)
    if not runs:
        return cells, 0, 0
    out = cells.copy()
    fixed = too_large = 0
    for start, stop, normal in runs:
        if stop - start + 2 > MAX_CORNERS:
            too_large += 1
            continue
        poly = _polygon(cells, start, stop)
        tris = ear_clip(nodes[poly], normal)
        if tris is None or len(tris) != stop - start:
            continue
        out[start:stop] = poly[tris]
        fixed += 1
    return out, fixed, too_large
