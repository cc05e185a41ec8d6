"""Sliver cells in "auto" node normals: cells whose smallest angle is under SLIVER_ANGLE
count by their corner angles, so that a fan of thin cells (a CAD export's fillet strips, a
cap fanned from its centre) does not outvote its neighbours by their number.

The lecture's node normal ("node") is the plain mean of the adjacent unit cell normals: each
cell counts once whatever its shape. Where thin slivers crowd some nodes and not their
neighbours, the mean leans towards the slivers' side at the crowded nodes and not at the
others, and Gouraud and Phong draw the surface saw-toothed. Weighting every cell by its corner
angle (Thuermer and Wuethrich's normals) is independent of the tessellation, but it also moves
a scan's normals (11% of the bunny's pixels by more than 2/255). So only slivers are weighted:
a corner of a sliver counts its angle / 60 degrees, at most 1 (an equilateral cell's corner
counts 1; a sliver's thin corners almost nothing, and its wide corner, whose normal is the
least certain of the cell's, no more than any cell), every other corner 1. The caller
(creases.split_creases) averages each node's or fan's corners with these weights; "node" never
comes here.
"""

from __future__ import annotations

import math

import numpy as np

from viewer.geometry.normals import _halves

# A cell whose smallest corner angle (degrees) is below this is a sliver (issue 24: "about
# 10 degrees"; a CAD fillet strip's are 0.5-5, a scan's cells rarely go below 10).
SLIVER_ANGLE = 10.0


# Rounding slack of the no-sliver bound, relative (the dot products and areas it bounds are
# within a few ulps, 1e-15, of their exact values).
BOUND_SLACK = 1e-9


def corner_weights(
    nodes: np.ndarray,
    cols: tuple[np.ndarray, np.ndarray, np.ndarray],
    area2: np.ndarray,
    longest: np.ndarray | None = None,
) -> np.ndarray | None:
    """(M, 3) weights of the cells' corners (corner k of cell c: cells[c, k]): angle / 60
    degrees, at most 1, on sliver cells, 1 elsewhere; None where no cell is a sliver (the
    plain mean then holds bit for bit). `area2`: the doubled cell areas (0: degenerate,
    weight 1, as the mean leaves them out anyway).

    A corner's angle is atan2(|e1 x e2|, e1 . e2) of its two edges, and |e1 x e2| is the
    doubled area at all three corners, so the test `angle < SLIVER_ANGLE` is
    `area2 < tan(SLIVER_ANGLE) * (e1 . e2)`: three dot products a cell, in two threads.

    `longest` (each cell's longest squared edge, normals.node_normals_and_cells' "longest")
    skips them where it proves there is no sliver: e1 . e2 <= |e1| |e2| <= longest, so a
    cell with area2 >= tan(SLIVER_ANGLE) * longest is none (at 1.3M cells 2 against 20-25
    ms; any cell it cannot clear sends every cell through the test as before)."""
    tan_s = math.tan(math.radians(SLIVER_ANGLE))
    if longest is not None:
        unsure = area2 < (tan_s * (1.0 + BOUND_SLACK)) * longest
        unsure &= area2 > 0
        if not unsure.any():
            return None
    a, b, c = cols
    m = len(a)
    X, Y, Z = (np.ascontiguousarray(nodes[:, k]) for k in range(3))
    dots = np.empty((3, m))

    def part(lo: int, hi: int) -> None:
        ia, ib, ic = a[lo:hi], b[lo:hi], c[lo:hi]
        d = dots[:, lo:hi]
        d[:] = 0.0
        tmp = np.empty(hi - lo)
        for col in (X, Y, Z):
            pa, pb, pc = col.take(ia), col.take(ib), col.take(ic)
            np.subtract(pc, pb, out=pc)  # bc = c - b
            np.subtract(pb, pa, out=pb)  # ab = b - a
            np.add(pb, pc, out=pa)  # ab + bc = c - a
            d[0] += np.multiply(pb, pa, out=tmp)  # (b - a) . (c - a)
            d[1] -= np.multiply(pc, pb, out=tmp)  # (c - b) . (a - b)
            d[2] += np.multiply(pa, pc, out=tmp)  # (a - c) . (b - c) = (c - a) . (c - b)

    _halves(part, m)
    ok = area2 > 0
    sliver = ok & (area2 < tan_s * dots.max(axis=0))  # the smallest angle has the largest dot
    if not sliver.any():
        return None
    s = np.flatnonzero(sliver)
    dots, ar = dots[:, s], area2[s]
    w = np.ones((m, 3))
    for k in range(3):
        w[s, k] = np.minimum(np.arctan2(ar, dots[k]) / (math.pi / 3.0), 1.0)
    return w
