"""Levels of detail: proxies of a loaded scene, drawn while the camera moves (ParaView's
interactive render, VTK's LOD actors); the full scene is drawn when it stops.

A proxy is built once per mesh by vertex clustering (Rossignac and Borrel, with Lindstrom's
quadric placement): the nodes are binned into a grid of cubic voxels, each voxel's nodes
become one node placed on the planes of the cells in the voxel (`_placed`), and cells whose
corners fall in three different voxels are kept (once per part). It is numpy only, linear in
the cells, needs no connectivity and runs in chunks of CHUNK_CELLS (no peak-memory cost), so
it takes a 1.3M-cell mesh to 20k cells in about 0.3 s. benchmarks/window_lod.py measures it
against quadric decimation (fast-simplification): as good a picture, 4-10x faster to build.

What a proxy keeps of the look:
- every part's material and texture: cells are clustered per part and keep their part's
  `Part` (material, colouredness); texture coordinates are averaged per (part, voxel, UV
  cell), so a UV seam (the same position, far-apart UVs) stays two nodes; a part of at most
  SMALL_PART cells (a bolt, a label) is kept whole rather than lost in the voxels;
- node colours, averaged per output node;
- silhouettes and sharp edges: a voxel's node lies on its cells' planes (on a flat region the
  plane, on an edge the edge, at a corner the corner), so a sphere's outline stays within a
  pixel and a cube's edges stay put; the proxy's normals follow the mesh's own normals mode
  (`MeshSpec.normals`): "auto" splits the proxy at its creases by the same rule
  (geometry/creases.py), the file's normals are averaged per output node, "node" gives
  smooth node normals;
- point clouds get a subsample (a fixed stride), lines are drawn in full.

Levels come coarsest first (`LEVEL_CELLS`) so that the first picture of a large file can be
the coarse proxy; a level is built only for meshes at least twice its size (smaller ones are
drawn in full at that level: their `Geometry` object is shared, and so are its GPU buffers).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from viewer.geometry.loading import Loaded
from viewer.geometry.mesh import Geometry, Part
from viewer.scene.spec import MeshSpec

# Cells (points for a cloud) of each proxy level, coarsest first.
LEVEL_CELLS = (20_000, 80_000, 320_000)
MIN_RATIO = 2  # a mesh gets a level only if it has this many times the level's cells
TRIAL_RES = 32  # the grid the voxel size is estimated on
QUADRIC_RANK = 0.02  # a plane direction counts when its weight is this share of the largest
CHUNK_CELLS = 1 << 20  # cells per pass: the temporaries stay a few tens of MB
PROBE_FRAMES = 30  # Budget: how often a finer level that did not fit is tried again
SMALL_PART = 256  # a part of a several-part mesh with at most this many cells is kept whole


@dataclass(frozen=True)
class Level:
    """One level of detail: the scene drawn with proxies (or in full: `full`)."""

    loaded: Loaded
    cells: int  # what it draws: cells, points and segments of every mesh
    full: bool
    build_s: float = 0.0  # what building its proxies took

    @property
    def label(self) -> str:
        return "full" if self.full else f"proxy {_count(self.cells)}"


def _count(n: int) -> str:
    if n >= 1_000_000:
        return f"{n / 1e6:.1f}M"
    return f"{n / 1e3:.0f}k" if n >= 1000 else str(n)


def units(geo: Geometry) -> int:
    """What a geometry draws: cells, points or segments (the renderer's draw units)."""
    if geo.kind == "points":
        return len(geo.nodes)
    if geo.kind == "lines":
        return 0 if geo.segments is None else len(geo.segments)
    return len(geo.cells)


def full_level(loaded: Loaded) -> Level:
    return Level(loaded, sum(units(g) for g in loaded.geometries), True)


def levels(loaded: Loaded, targets: tuple[int, ...] = LEVEL_CELLS) -> Iterator[Level]:
    """The proxy levels of `loaded`, coarsest first; a level that would decimate nothing
    (every mesh below MIN_RATIO times its size) and the ones after it are left out."""
    for target in targets:
        t0 = time.perf_counter()
        geos, changed = [], False
        for spec, geo in zip(loaded.scene.meshes, loaded.geometries, strict=True):
            src = geo.drawn()  # its crease split, where one was made (prepared for drawing)
            p = proxy(src, target, spec) if units(src) >= MIN_RATIO * target else geo
            changed |= p is not geo
            geos.append(p)
        if not changed:
            return
        lv = dataclasses.replace(loaded, geometries=geos)
        yield Level(lv, sum(units(g) for g in geos), False, time.perf_counter() - t0)


def proxy(geo: Geometry, target: int, spec: MeshSpec | None = None) -> Geometry:
    """A geometry of about `target` cells (points) that looks like `geo` from afar."""
    if geo.kind == "points":
        return _subsample(geo, target)
    if geo.kind != "cells":
        return geo
    return cluster(geo, voxel_size(geo.nodes, target, geo.bounds), spec)


def _subsample(geo: Geometry, target: int) -> Geometry:
    step = max(1, -(-len(geo.nodes) // target))
    take = slice(None, None, step)
    normals = None if geo.file_normals is None else geo.file_normals[take]
    out = Geometry(
        nodes=geo.nodes[take],
        cells=np.zeros((0, 3), np.uint32),
        node_colors=None if geo.node_colors is None else geo.node_colors[take],
        file_normals=normals,
        name=geo.name,
        kind="points",
    )
    if normals is not None:
        out._node_normals = normals
    return out


def _voxels(
    nodes: np.ndarray, lo: np.ndarray, h: float, hi: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(voxel id of each node, 0..V-1), the sorted voxel keys."""
    ijk = np.floor((nodes - lo) / h).astype(np.int64)
    dims = np.floor((hi - lo) / h).astype(np.int64) + 1 if hi is not None else ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    uniq, inv = np.unique(key, return_inverse=True)
    return inv.reshape(-1), uniq


def voxel_size(
    nodes: np.ndarray, target_cells: int, bounds: tuple[np.ndarray, np.ndarray] | None = None
) -> float:
    """The voxel edge that clusters a surface to about `target_cells` cells: a surface
    crosses a number of voxels that goes as the square of the grid's resolution, and a
    clustered surface has about two cells per voxel it crosses."""
    lo, hi = bounds if bounds is not None else (nodes.min(axis=0), nodes.max(axis=0))
    extent = float((hi - lo).max()) or 1.0
    h0 = extent / TRIAL_RES
    sample = nodes[:: max(1, len(nodes) // 200_000)]  # every trial voxel is hit anyway
    occupied = len(_voxels(sample, lo, h0)[1])
    return h0 * math.sqrt(2.0 * occupied / max(target_cells, 1))


def geo_groups(geo: Geometry) -> np.ndarray:
    """The position group of each node (each node its own where the geometry has none)."""
    return geo.groups if geo.groups is not None else np.arange(len(geo.nodes))


def _mean(ids: np.ndarray, n: int, values: np.ndarray) -> np.ndarray:
    count = np.bincount(ids, minlength=n).astype(np.float64)
    cols = [np.bincount(ids, values[:, k], minlength=n) for k in range(values.shape[1])]
    return np.stack(cols, axis=1) / np.maximum(count, 1.0)[:, None]


def _plane_sums(
    cells: np.ndarray, cols: list[np.ndarray], vox: np.ndarray, n_vox: int, sums: list
) -> None:
    """Add these cells' planes to the voxels' quadric sums (Q's six entries, then b's
    three), each cell to the voxels of its three corners, the same voxel once."""
    from viewer.geometry.normals import PARALLEL_CELLS, run_jobs

    # Above PARALLEL_CELLS the gathers and the nine sums run in two threads (numpy releases
    # the GIL in both): each job makes its own arrays, so no result depends on the split.
    parallel = len(cells) > PARALLEL_CELLS
    corner = [np.ascontiguousarray(cells[:, k]) for k in range(3)]
    # p[corner][axis], column gathers (None until gathered)
    p: list[list[Any]] = [[None] * 3 for _ in range(3)]

    def gather(c: int, k: int) -> None:
        p[c][k] = cols[k].take(corner[c])

    run_jobs([lambda c=c, k=k: gather(c, k) for c in range(3) for k in range(3)], parallel)
    e1 = [p[1][k] - p[0][k] for k in range(3)]
    e2 = [p[2][k] - p[0][k] for k in range(3)]
    n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ]
    del e1, e2
    ln = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    # the plane's weight is its area: w u u^T = n n^T / |n|, w d u = n (n.p0) / |n|
    inv = np.divide(1.0, ln, out=np.zeros_like(ln), where=ln > 0)
    nd = (n[0] * p[0][0] + n[1] * p[0][1] + n[2] * p[0][2]) * inv
    p = None  # type: ignore[assignment]  # (its gathers freed; p is not read again)
    v = [vox.take(ck) for ck in corner]
    # (most cells lie in one voxel: the others are few, gathered apart)
    other = [np.flatnonzero(v[1] != v[0]), np.flatnonzero((v[2] != v[0]) & (v[2] != v[1]))]
    other_vox = [v[k].take(rows) for k, rows in zip((1, 2), other, strict=True)]
    pairs = [(i, j) for i in range(3) for j in range(i, 3)]
    weights = [(n[i], n[j], inv) for i, j in pairs] + [(n[i], nd, None) for i in range(3)]

    def add(m: int) -> None:
        a, b, c = weights[m]
        wt = a * b * c if c is not None else a * b
        sums[m] += np.bincount(v[0], wt, minlength=n_vox)
        for ov, rows in zip(other_vox, other, strict=True):
            sums[m] += np.bincount(ov, wt.take(rows), minlength=n_vox)

    run_jobs([lambda m=m: add(m) for m in range(len(weights))], parallel)


def _placed(geo: Geometry, vox: np.ndarray, n_vox: int, h: float) -> np.ndarray:
    """Each voxel's node: the point nearest (least squares) to the planes of the cells in
    it (Lindstrom's quadric), solved only along the directions those planes pin down, from
    the mean of its nodes. On a flat region that is the mean moved onto the plane, along
    an edge onto the edge, at a corner the corner: silhouettes and sharp edges stay where
    they are; a point that would leave the voxel's neighbourhood keeps the mean."""
    nodes = geo.nodes
    mean = _mean(vox, n_vox, nodes)
    cols = [np.ascontiguousarray(nodes[:, k]) for k in range(3)]
    sums = [np.zeros(n_vox) for _ in range(9)]
    for start in range(0, len(geo.cells), CHUNK_CELLS):  # bounded temporaries
        _plane_sums(geo.cells[start : start + CHUNK_CELLS], cols, vox, n_vox, sums)
    q = np.empty((n_vox, 3, 3))
    pairs = [(i, j) for i in range(3) for j in range(i, 3)]
    for (i, j), total in zip(pairs, sums[:6], strict=True):
        q[:, i, j] = q[:, j, i] = total
    b = np.stack(sums[6:], axis=1)
    lam, vec = np.linalg.eigh(q)  # ascending
    r = b - np.einsum("kij,kj->ki", q, mean)  # the residual at the mean
    keep = lam > QUADRIC_RANK * lam[:, 2:3]
    coef = np.einsum("kij,ki->kj", vec, r) / np.where(keep, lam, 1.0)
    x = mean + np.einsum("kij,kj->ki", vec, np.where(keep, coef, 0.0))
    far = np.linalg.norm(x - mean, axis=1) > h
    x[far] = mean[far]
    return x


def cluster(geo: Geometry, h: float, spec: MeshSpec | None = None) -> Geometry:
    """Vertex clustering of `geo` on voxels of edge `h` (see the module's doc)."""
    nodes = geo.nodes
    lo, hi = geo.bounds
    vox, keys = _voxels(nodes, lo, h, hi)
    n_vox = len(keys)
    position = _placed(geo, vox, n_vox, h)  # one position per voxel: parts stay joined
    # Node keys: the voxel, and where the mesh has texture coordinates, a UV cell of about
    # the same share of the UV range (a seam's two sides are far apart in UV).
    node_key = vox
    if geo.uv is not None:
        uv = geo.uv.astype(np.float64)
        u_lo = uv.min(axis=0)
        u_ext = float((uv.max(axis=0) - u_lo).max()) or 1.0
        h_uv = u_ext * h / max(float((hi - lo).max()), 1e-300)
        cell = np.floor((uv - u_lo) / (h_uv * 2.0)).astype(np.int64)
        cell -= cell.min(axis=0)
        w = cell.max(axis=0) + 1
        node_key = (vox * w[0] + cell[:, 0]) * w[1] + cell[:, 1]
    if node_key is vox:
        key_ids, n_keys = vox, n_vox
    else:
        _, key_ids = np.unique(node_key, return_inverse=True)
        key_ids = key_ids.reshape(-1)
        n_keys = int(key_ids.max()) + 1
    voxel_of = np.zeros(n_keys, np.int64)
    voxel_of[key_ids] = vox
    parts = geo.draw_parts
    exact = len(parts) * n_keys  # keys from here on: a small part's own nodes, kept
    out_parts, corners, start = [], [], 0
    for i, part in enumerate(parts):
        c = geo.cells[part.start : part.start + part.count]
        if part.count <= SMALL_PART and len(parts) > 1:
            # a small part (a bolt, a label) could vanish in the voxels: kept as it is
            corners.append(c.reshape(-1).astype(np.int64) + exact)
            out_parts.append(Part(start, len(c), part.material, part.colored))
            start += len(c)
            continue
        # cells whose corners lie in three voxels (in chunks: bounded temporaries)
        kept_cells = []
        for at in range(0, len(c), CHUNK_CELLS):
            cc = c[at : at + CHUNK_CELLS]
            v = vox[cc]
            three = (v[:, 0] != v[:, 1]) & (v[:, 1] != v[:, 2]) & (v[:, 0] != v[:, 2])
            kept_cells.append(cc[three])
        c = np.concatenate(kept_cells)
        v = vox[c]
        # one cell per set of three voxels (either winding), the first in cell order
        s = np.sort(v, axis=1)
        if n_vox < 2**21:
            _, first = np.unique((s[:, 0] * n_vox + s[:, 1]) * n_vox + s[:, 2], return_index=True)
        else:
            _, first = np.unique(s, axis=0, return_index=True)
        c = c[np.sort(first)]
        # output nodes: one per (part, node key): each part keeps its colours and UVs
        corners.append(key_ids[c].reshape(-1) + i * n_keys)
        out_parts.append(Part(start, len(c), part.material, part.colored))
        start += len(c)
    uniq, inv = np.unique(np.concatenate(corners), return_inverse=True)
    cells = inv.reshape(-1, 3).astype(np.uint32)
    kept = uniq >= exact
    src = np.where(kept, 0, uniq % n_keys)  # the node key of each clustered output node
    orig = np.where(kept, uniq - exact, 0)  # the source node of each kept one
    out_vox = np.where(kept, n_vox + geo_groups(geo)[orig], voxel_of[src])
    out_nodes = np.where(kept[:, None], nodes[orig], position[voxel_of[src]])

    def averaged(values: np.ndarray | None) -> np.ndarray | None:
        if values is None:
            return None
        v = np.asarray(values, np.float64)
        return np.where(kept[:, None], v[orig], _mean(key_ids, n_keys, v)[src])

    colors = averaged(geo.node_colors)
    uv_out = averaged(geo.uv)
    file_normals = averaged(geo.file_normals)
    field = None if geo.field_values is None else averaged(geo.field_values[:, None])
    if file_normals is not None:
        ln = np.linalg.norm(file_normals, axis=1)
        file_normals = file_normals / np.where(ln > 0, ln, 1.0)[:, None]
    out = Geometry(
        nodes=out_nodes,
        cells=cells,
        node_colors=None if colors is None else colors.astype(np.float32),
        file_normals=file_normals,
        groups=np.unique(out_vox, return_inverse=True)[1].reshape(-1),  # one per voxel
        name=geo.name,
        uv=None if uv_out is None else uv_out.astype(np.float32),
        parts=tuple(out_parts) if geo.parts else (),
        field_values=None if field is None else field[:, 0].astype(np.float32),
        field_name=geo.field_name,
        field_cells=geo.field_cells,
        field_range_of=geo.field_values,  # the full mesh's range: the same colours
    )
    mode = spec.normals if spec is not None else "node"
    if file_normals is not None and mode in ("file", "auto"):
        out._node_normals = file_normals
    elif mode == "auto":
        assert spec is not None  # mode is "node" without a spec
        out._crease = spec.crease_angle
    return out


class Budget:
    """Which level of detail to draw while the camera moves, from what each one cost.

    Pure (no GL, no clock): the window (and `Renderer(frame_budget_ms=...)`) reports what
    drawing each level took with `measured(key, ms)` and what showing a frame took (copy,
    swap, title) with `presented(ms)`; `pick` returns the finest candidate whose draw and show fit
    `budget_ms`. A candidate is a (cells, samples) pair: the full scene with and without
    MSAA and each proxy. The window measures each proxy once when it arrives; an unmeasured
    one is estimated from the nearest measured coarser one in proportion to the cells
    (a clear and a resolve make a coarse level's cost per cell the higher: the guess errs
    on the slow side), or from the same cells with more samples.
    """

    def __init__(self, budget_ms: float) -> None:
        self.budget_ms = budget_ms
        self.cost: dict[tuple[int, int], float] = {}
        self.present_ms = 0.0
        self.full_rate: float | None = None  # ms per cell of the full frame's pieces
        self.picks = 0  # frames picked so far
        self.when: dict[tuple[int, int], int] = {}  # the pick count at each measurement

    def measured(self, key: tuple[int, int], ms: float) -> None:
        old = self.cost.get(key)
        self.cost[key] = ms if old is None else 0.5 * old + 0.5 * ms
        self.when[key] = self.picks

    def presented(self, ms: float) -> None:
        self.present_ms = ms if not self.present_ms else 0.5 * self.present_ms + 0.5 * ms

    def estimate(self, key: tuple[int, int]) -> float | None:
        """Draw and show, in ms; None: nothing to go by."""
        ms = self.cost.get(key)
        if ms is None:
            cells, samples = key
            below = [(c, s, v) for (c, s), v in self.cost.items() if c <= cells and s <= samples]
            same = [v for (c, s), v in self.cost.items() if c == cells and s > samples]
            guesses = same
            if below:
                c, s, v = max(below)
                guesses = [*same, v * max(cells, 1) / max(c, 1) * max(samples, 1) / max(s, 1)]
            if not guesses:
                return None
            ms = min(guesses)
        return ms + self.present_ms

    def pick(self, candidates: Sequence[tuple[int, int]]) -> int:
        """Index of the finest candidate (they come finest first) that fits; the coarsest
        when none is known to. The machine's load changes what fits: when the pick costs
        under half the budget, the next finer one is drawn again once its measurement is
        PROBE_FRAMES old (if that measurement was under twice the budget: one slow frame)."""
        self.picks += 1
        pick = len(candidates) - 1
        for i, key in enumerate(candidates):
            est = self.estimate(key)
            if est is not None and est <= self.budget_ms:
                pick = i
                break
        if pick > 0:
            finer, est = candidates[pick - 1], self.estimate(candidates[pick])
            old = self.picks - self.when.get(finer, self.picks)
            stale = self.cost.get(finer)
            if (
                est is not None
                and est < 0.5 * self.budget_ms
                and stale is not None
                and stale < 2.0 * self.budget_ms
                and old > PROBE_FRAMES
            ):
                self.when[finer] = self.picks  # probed now: not again for a while
                del self.cost[finer]  # the probe's measurement replaces the stale one
                return pick - 1
        return pick


class Entry(NamedTuple):
    """A scene's proxies for `budgeted`: its levels (built at the first frame over budget),
    its Budget, and its geometries (held: their ids, the entry's key, stay theirs)."""

    levels: list[Level]
    budget: Budget
    geometries: list[Geometry]


def budgeted(
    entries: dict[tuple[int, ...], Entry], loaded: Loaded, budget_ms: float
) -> tuple[Loaded, tuple[int, int], Budget, str]:
    """(what to draw, its cost key, the Budget to measure it into, its level's label):
    the scene in full until a full draw is over `budget_ms`, then the finest proxy level
    that fits (from the draws measured so far). `entries`: the renderer's, the two most
    recent scenes' only."""
    ids = tuple(id(g) for g in loaded.geometries)
    entry = entries.get(ids)
    if entry is None:
        entry = entries[ids] = Entry([], Budget(budget_ms), loaded.geometries)
        while len(entries) > 2:
            del entries[next(iter(entries))]
    built, budget = entry.levels, entry.budget
    full = full_level(loaded)
    if budget.cost.get((full.cells, 0), 0.0) <= budget_ms:
        return loaded, (full.cells, 0), budget, "full"
    if not built:
        built.extend(levels(loaded))  # once, at the first frame over budget
    cands = [full, *reversed(built)]
    pick = cands[budget.pick([(lv.cells, 0) for lv in cands])]
    if pick.full:
        return loaded, (full.cells, 0), budget, "full"
    drawn = dataclasses.replace(loaded, geometries=pick.loaded.geometries)
    return drawn, (pick.cells, 0), budget, pick.label
