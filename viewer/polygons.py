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


def _runs(cells: np.ndarray, min_cells: int = 3) -> tuple[np.ndarray, np.ndarray]:
    empty = np.zeros(0, np.int64)
    if len(cells) < min_cells:
        return empty, empty
    link = (cells[1:, 0] == cells[:-1, 0]) & (cells[1:, 1] == cells[:-1, 2])
    if not link.any():
        return empty, empty
    edges = np.diff(np.r_[0, link.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) + 1  # link ranges
    keep = stops - starts >= min_cells
    return starts[keep], stops[keep]


def fan_runs(cells: np.ndarray, min_cells: int = 3) -> list[tuple[int, int]]:
    """[start, stop) ranges of consecutive cells chained as a fan of at least `min_cells`."""
    return [(int(a), int(b)) for a, b in zip(*_runs(cells, min_cells))]


def _polygon(cells: np.ndarray, start: int, stop: int) -> np.ndarray:
    run = cells[start:stop]
    return np.r_[run[0, 0], run[0, 1], run[:, 2]]


def folded_fans(nodes: np.ndarray, cells: np.ndarray) -> list[tuple[int, int]]:
    """The fan runs that are planar polygons with a folded-over cell (see the module doc).

    Screened for all runs at once (vector areas, plane distances and orientation signs by
    reduceat); the per-run check of repeated corners runs only on the folded ones.
    """
    starts, stops = _runs(cells)
    if not len(starts):
        return []
    lengths = stops - starts
    rows = np.repeat(starts - np.r_[0, np.cumsum(lengths)[:-1]], lengths) + np.arange(lengths.sum())
    offsets = np.r_[0, np.cumsum(lengths)[:-1]]
    run_of = np.repeat(np.arange(len(starts)), lengths)
    c, p1, p2 = (nodes[cells[rows, k]] for k in range(3))
    tri = np.cross(p1 - c, p2 - c)  # the fan cells' doubled vector areas
    area = np.add.reduceat(tri, offsets, axis=0)
    n = np.linalg.norm(area, axis=1)
    unit = np.divide(area, n[:, None], out=np.zeros_like(area), where=n[:, None] > 0)
    reach = np.maximum(np.linalg.norm(p1 - c, axis=1), np.linalg.norm(p2 - c, axis=1))
    size = np.maximum.reduceat(reach, offsets)
    off = np.maximum(np.abs(np.einsum("ij,ij->i", p1 - c, unit[run_of])),
                     np.abs(np.einsum("ij,ij->i", p2 - c, unit[run_of])))
    planar = (np.maximum.reduceat(off, offsets) <= PLANAR * size) & (n > 0) & (size > 0)
    folded_cell = np.einsum("ij,ij->i", tri, area[run_of]) < -STRAIGHT * (size * size * n)[run_of]
    folded = np.logical_or.reduceat(folded_cell, offsets) & planar
    out = []
    for k in np.flatnonzero(folded):
        start, stop = int(starts[k]), int(stops[k])
        poly = _polygon(cells, start, stop)
        if len(np.unique(poly)) == len(poly):  # else a ring around a node: not one polygon
            out.append((start, stop))
    return out


def ear_clip(points: np.ndarray, normal: np.ndarray) -> np.ndarray | None:
    """Triangles (k, 3) of local corner indices of a simple planar polygon, wound like it.

    Straight corners become zero-area cells (kept, so neighbours sharing the corner see no
    T-junction). None if the polygon is not simple (no ear left).
    """
    axis = int(np.argmax(np.abs(normal)))
    u, v = [(1, 2), (2, 0), (0, 1)][axis]
    xy = points[:, [u, v]].astype(np.float64)
    if normal[axis] < 0:
        xy = xy[:, ::-1]  # counter-clockwise in the projection, like the polygon's normal
    scale = float(np.ptp(xy, axis=0).max()) ** 2
    eps = STRAIGHT * scale
    idx = list(range(len(xy)))
    tris: list[tuple[int, int, int]] = []

    def cross(a: int, b: int, c: int) -> float:
        (ax, ay), (bx, by), (cx, cy) = xy[a], xy[b], xy[c]
        return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)

    if not _simple(xy, eps):
        return None

    while len(idx) > 3:
        m = len(idx)
        for k in range(m):
            a, b, c = idx[k - 1], idx[k], idx[(k + 1) % m]
            turn = cross(a, b, c)
            if turn < -eps:
                continue  # reflex corner
            if turn > eps and any(
                    cross(a, b, p) >= -eps and cross(b, c, p) >= -eps and cross(c, a, p) >= -eps
                    and not (np.array_equal(xy[p], xy[a]) or np.array_equal(xy[p], xy[c]))
                    for p in idx if p not in (a, b, c)):
                continue  # another corner lies in this ear
            tris.append((a, b, c))
            del idx[k]
            break
        else:
            return None
    tris.append(tuple(idx))
    return np.asarray(tris, np.int64)


def _simple(xy: np.ndarray, eps: float) -> bool:
    """No two non-adjacent edges cross properly (vectorised over all edge pairs)."""
    n = len(xy)
    a, b = xy, np.roll(xy, -1, axis=0)
    i, j = np.triu_indices(n, 2)
    keep = (j - i) % n != n - 1  # the last edge is adjacent to the first
    i, j = i[keep], j[keep]

    def side(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    d1, d2 = side(a[i], b[i], a[j]), side(a[i], b[i], b[j])
    d3, d4 = side(a[j], b[j], a[i]), side(a[j], b[j], b[i])
    crossing = (((d1 > eps) & (d2 < -eps)) | ((d1 < -eps) & (d2 > eps))) & \
               (((d3 > eps) & (d4 < -eps)) | ((d3 < -eps) & (d4 > eps)))
    return not crossing.any()


def refan(nodes: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, int]:
    """`cells` with each folded fan replaced by an ear-clipping of its polygon, and how many
    polygons were re-triangulated (the cell count and order are otherwise unchanged)."""
    runs = folded_fans(nodes, cells)
    if not runs:
        return cells, 0
    out = cells.copy()
    fixed = 0
    for start, stop in runs:
        poly = _polygon(cells, start, stop)
        p = nodes[poly]
        normal = np.cross(p[1:-1] - p[0], p[2:] - p[0]).sum(axis=0)
        tris = ear_clip(p, normal)
        if tris is None or len(tris) != stop - start:
            continue
        out[start:stop] = poly[tris]
        fixed += 1
    return out, fixed
