"""Geometric model: a mesh file -> float64 nodes, uint32 cells, cell and node normals.

Robust by construction: every threshold is relative to the mesh's extent, soups are merged
by position before node normals are averaged, nodes at one position share one normal, and
nodes whose adjacent cell normals cancel fall back to their largest adjacent cell's normal.
Everything is vectorised (no Python loop over cells or nodes; polygons.py ear-clips the
corners of folded polygon faces, and only those, in Python).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import MeshError, warn
from viewer.geometry.normals import (
    MERGE_BITS,
    PARALLEL_CELLS,
    cell_normals,
    in_two,
    node_normals,
    position_groups,
)
from viewer.geometry.polygons import MAX_CORNERS, refan
from viewer.geometry.readers import RawMesh, read_mesh
from viewer.scene.spec import DEFAULT_CREASE_ANGLE

if TYPE_CHECKING:
    from viewer.geometry.materials import FileMaterial

# Extents float32 shading handles (measured: a sphere renders exactly like the unit one for
# radii 1e-12 .. 1e18; below, |eye - P|^2 falls under safe_normalize's floor, above it
# overflows float32).
EXTENT_RANGE = (1e-10, 1e16)


@dataclass(frozen=True)
class Part:
    """A run of cells drawn with one material: a glTF primitive, an OBJ material group."""

    start: int  # first cell
    count: int  # number of cells
    material: FileMaterial | None = None  # what the file says (None: the scene's material)
    colored: bool = False  # its nodes carry the file's own colours


@dataclass
class Geometry:
    """One mesh in world space (float64), ready for the renderer.

    `groups[i]` is the position group of node i: nodes at one position share a normal even
    where colour seams split them.
    """

    nodes: np.ndarray  # (N, 3) float64, world space
    cells: np.ndarray  # (M, 3) uint32
    node_colors: np.ndarray | None = None  # (N, 3) float32 in 0..1
    file_normals: np.ndarray | None = None  # (N, 3) float64, world space, unit
    groups: np.ndarray | None = None  # (N,) int64
    name: str = ""
    duplicates: int = 0  # duplicate cells dropped (same nodes, either winding)
    refanned: int = 0  # non-convex polygon faces re-triangulated (see polygons.py)
    sources: tuple = ()  # side files read, with their stamps (readers.RawMesh.sources)
    uv: np.ndarray | None = None  # (N, 2) float32 texture coordinates (v up)
    parts: tuple[Part, ...] = ()  # in cell order, covering every cell; () = one plain part
    # "cells" (a surface), "points" (a point cloud: no cells) or "lines" (polylines)
    kind: str = "cells"
    segments: np.ndarray | None = None  # lines: (E, 2) uint32 node pairs
    _cell_normals: np.ndarray | None = field(default=None, repr=False)
    _node_normals: np.ndarray | None = field(default=None, repr=False)
    _sphere: tuple | None = field(default=None, repr=False)  # (nodes, bounds, sphere)
    # "auto" normals without the file's: the crease angle, until split_and_node_normals()
    # splits the nodes at creases (only when a program reads normals: flat never pays).
    _crease: float | None = field(default=None, repr=False)
    # Bumped when the nodes are replaced (the crease split): uploaded buffers are stale.
    version: int = 0

    @property
    def extent(self) -> float:
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    def _spheres(self) -> tuple:
        """Bounds and bounding sphere, computed once per nodes array (render() asks every
        call: 47 ms at 1.3M cells each time otherwise)."""
        s = self._sphere
        if s is None or s[0] is not self.nodes:
            used = self.nodes
            lo, hi = used.min(axis=0), used.max(axis=0)
            centre = (lo + hi) * 0.5
            radius = float(np.sqrt(((used - centre) ** 2).sum(axis=1).max()))
            s = self._sphere = (used, (lo, hi), (centre, radius))
        return s

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned (lo, hi) of the nodes, float64."""
        lo, hi = self._spheres()[1]
        return lo.copy(), hi.copy()

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre of the bounding box and the largest node distance from it (float64)."""
        centre, radius = self._spheres()[2]
        return centre.copy(), radius

    @property
    def draw_parts(self) -> tuple[Part, ...]:
        """The parts to draw, in cell order (one covering every cell if the file has none)."""
        return self.parts or (Part(0, len(self.cells), None, self.node_colors is not None),)

    @property
    def textured(self) -> bool:
        return any(p.material is not None and p.material.has_texture for p in self.parts)

    def cell_normals(self) -> np.ndarray:
        if self._cell_normals is None:
            self._cell_normals, _ = cell_normals(self.nodes, self.cells)
        return self._cell_normals

    @property
    def has_node_normals(self) -> bool:
        """Are the node normals known (the file's, or computed), the crease split done?"""
        return self._node_normals is not None

    def split_and_node_normals(self) -> np.ndarray:
        """The node normals (float64, unit), computed once. It mutates: with "auto" normals
        and none from the file, its first call splits the nodes at creases in place
        (creases.py: nodes, cells, colours and UVs re-indexed, `version` bumped, so buffers
        uploaded before are stale). Call it before reading `nodes` or `cells` for anything
        that must match the normals; flat shading never calls it, and never pays for it."""
        if self._node_normals is None:
            if self._crease is not None:
                _split_creases(self, self._crease)
            else:
                self._node_normals = node_normals(self.nodes, self.cells, self.groups)
        return self._node_normals


# --------------------------------------------------------------------------- normals


def rows(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """a[index] over the first axis: np.take / np.compress, 3-4x faster than numpy's fancy
    indexing of (N, 3) arrays (1.3M rows: 24 against 84 ms, a mask 5 against 20 ms)."""
    if index.dtype == bool:
        return np.compress(index, a, axis=0)
    return np.take(a, index, axis=0)


def _column_bounds(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) per axis, a column at a time: an axis-0 reduction of (N, 3) is 15x slower."""
    if not len(nodes):
        return np.zeros(3), np.zeros(3)
    cols = [nodes[:, k] for k in range(3)]
    return np.array([c.min() for c in cols]), np.array([c.max() for c in cols])


def _distinct(c: np.ndarray) -> np.ndarray:
    return (c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2])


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
    (It also draws neighbouring cells together, which the vertex cache likes.)
    """
    # Each cell's nodes in ascending order, a column at a time (3x cheaper than np.sort(axis=1))
    a, b, c = (np.asarray(g[:, k], np.int64) for k in range(3))
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    mid = a + b + c - lo - hi
    if len(g) and int(hi.max()) < (1 << 21):
        key = (lo << 42) | (mid << 21) | hi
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
        s = np.stack((lo, mid, hi), axis=1)
        order = np.lexsort((hi, mid, lo))
        ks = s[order]
        dup_sorted = np.r_[False, (ks[1:] == ks[:-1]).all(axis=1)]
    return order[~dup_sorted]


def build(
    raw: RawMesh,
    path: Path,
    matrix: np.ndarray | None = None,
    *,
    use_file_colors: bool = True,
    file_normals: bool = False,
    normals: str | None = None,
    crease_angle: float = DEFAULT_CREASE_ANGLE,
) -> Geometry:
    """Repair, transform to world space (float64), merge by position, fix winding.

    `normals` ("node", "file" or "auto", see MeshSpec.normals; default: "file" if
    `file_normals` else "node") decides the node normals; "auto" may split nodes at creases.

    Cells with out-of-range or non-finite nodes, or fewer than 3 distinct nodes (after merging
    within the tolerance), are dropped with one warning line; duplicate cells silently.
    """
    name = str(path)
    mode = normals or ("file" if file_normals else "node")
    if raw.kind != "cells":
        return _build_marks(raw, name, matrix, use_file_colors)
    nodes, cells = raw.nodes, raw.cells
    if nodes is None or len(nodes) == 0:
        if len(cells):
            raise MeshError(
                f"{name}: the mesh has {len(cells)} cells but no nodes; nothing to "
                "draw (re-export it)"
            )
        nodes = np.zeros((0, 3))
    n_nodes, n_cells = len(nodes), len(cells)
    if n_cells == 0:
        raise MeshError(
            f"{name}: the mesh has no cells (faces); nothing to draw (export it with "
            "faces: a point cloud cannot be shaded)"
        )
    # --- repair by index: out-of-range, non-finite (one pass says a clean mesh needs none)
    if cells.min() >= 0 and cells.max() < n_nodes and np.isfinite(nodes).all():
        in_range = finite = np.ones(n_cells, bool)
    else:
        in_range = ((cells >= 0) & (cells < n_nodes)).all(axis=1)
        safe = np.where(in_range[:, None], cells, 0)
        finite = np.isfinite(nodes).all(axis=1)[safe].all(axis=1) & in_range
    dropped = {
        "out-of-range": int((~in_range).sum()),
        "non-finite": int((in_range & ~finite).sum()),
        "fewer than 3 distinct nodes": 0,
    }
    node_colors = raw.node_colors if use_file_colors else None
    cell_colors = raw.cell_colors if use_file_colors else None
    if cell_colors is not None and len(cell_colors) != n_cells:
        # trimesh keeps one colour per polygon face but splits (and regroups) the faces into
        # triangles, so the colours no longer say which cell is which.
        warn(
            f"{name}: {len(cell_colors)} face colours for {n_cells} cells (polygon faces "
            "split into triangles); file colours dropped"
        )
        cell_colors = None
    if (node_colors is not None or cell_colors is not None) and (
        raw.colors_nonfinite
        or not np.isfinite(node_colors if node_colors is not None else cell_colors).all()
    ):
        warn(f"{name}: colours contain NaN or inf; file colours dropped")
        node_colors = cell_colors = None
    fnormals = raw.file_normals if mode in ("file", "auto") else None
    uv = raw.uv if use_file_colors else None
    part = raw.cell_parts
    if part is not None and len(part) != n_cells:
        part = None
    if not finite.all():
        cells = rows(cells, finite)
        if cell_colors is not None:
            cell_colors = rows(cell_colors, finite)
        if part is not None:
            part = part[finite]
    # --- a non-convex polygon face fanned by the reader folds over itself: ear-clip it
    with np.errstate(all="ignore"):  # extents are checked (one clear line) further down
        cells, refanned, too_large = refan(nodes, cells)
    if too_large:
        warn(
            f"{name}: {too_large} non-convex polygon faces with more than {MAX_CORNERS} "
            "corners left fan-triangulated (they overlap themselves); triangulate them in "
            "a modeller"
        )
    # Keep only the nodes cells use (NaN nodes no cell references must not poison bounds).
    used = np.zeros(n_nodes, bool)
    used[cells.reshape(-1)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        nodes = rows(nodes, used)
        cells = remap[cells]
        if node_colors is not None:
            node_colors = rows(node_colors, used)
        if fnormals is not None:
            fnormals = rows(fnormals, used)
        if uv is not None:
            uv = rows(uv, used)
    # --- per-cell colours become per-node colours by splitting nodes at cell corners
    if cell_colors is not None:
        corner = cells.reshape(-1)
        nodes = rows(nodes, corner)
        node_colors = np.repeat(cell_colors, 3, axis=0)
        fnormals = rows(fnormals, corner) if fnormals is not None else None
        uv = rows(uv, corner) if uv is not None else None
        cells = np.arange(len(corner), dtype=np.int64).reshape(-1, 3)
    # --- to world space in float64
    if matrix is not None and len(nodes):
        nodes = nodes @ matrix[:3, :3].T + matrix[:3, 3]
        if fnormals is not None:
            fnormals = fnormals @ np.linalg.inv(matrix[:3, :3])  # rows: n' = M^-T n
        if np.linalg.det(matrix[:3, :3]) < 0:
            cells = cells[:, [0, 2, 1]]  # a mirror flips winding; keep normals outward
    if not np.isfinite(nodes).all():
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
    # --- merge by position (relative tolerance); colour seams and file normals keep nodes
    groups, n_groups = position_groups(nodes, copies=len(nodes) > len(cells))
    if node_colors is None and fnormals is None and uv is None and n_groups < len(nodes):
        first = np.full(n_groups, len(nodes), np.int64)
        np.minimum.at(first, groups, np.arange(len(nodes)))
        nodes = rows(nodes, first)
        cells = groups[cells]
        groups = np.arange(n_groups, dtype=np.int64)
    identity = n_groups == len(nodes) and np.array_equal(groups, np.arange(n_groups))
    g = cells if identity else groups[cells]
    distinct = _distinct(g)
    dropped["fewer than 3 distinct nodes"] = int((~distinct).sum())
    n_bad = n_cells - int(distinct.sum())
    if n_bad:
        parts = ", ".join(f"{v} {k}" for k, v in dropped.items() if v)
        if not distinct.any():
            raise MeshError(
                f"{name}: no valid cells left after dropping {parts}; nothing to "
                "draw (repair the mesh in a modeller)"
            )
        warn(f"{name}: dropped {n_bad} of {n_cells} cells ({parts})")
        cells, g = rows(cells, distinct), rows(g, distinct)
        if part is not None:
            part = part[distinct]
    keep = _canonical_unique(g)
    duplicates = len(cells) - len(keep)
    if part is not None:  # parts drawn in runs: grouped by part, canonical within each
        keep = keep[np.argsort(part[keep], kind="stable")]
    cells = rows(cells, keep)
    draw_parts = _parts(raw, part[keep] if part is not None else None, len(cells), use_file_colors)
    if fnormals is not None:
        ln = np.sqrt(np.einsum("ij,ij->i", fnormals, fnormals))
        ok = np.isfinite(ln) & (ln > 0)
        fnormals = np.divide(fnormals, ln[:, None], out=np.zeros_like(fnormals), where=ok[:, None])
    geo = Geometry(
        nodes=np.ascontiguousarray(nodes),  # a reader may give columns (fastread's STL)
        cells=cells.astype(np.uint32),
        node_colors=node_colors,
        file_normals=fnormals,
        groups=groups,
        name=name,
        duplicates=duplicates,
        refanned=refanned,
        sources=raw.sources,
        uv=None if uv is None else uv.astype(np.float32),
        parts=draw_parts,
    )
    if mode == "auto":
        usable = fnormals is not None and (
            np.isfinite(fnormals).all() and (np.abs(fnormals).sum(axis=1) > 0).all()
        )
        if usable:
            geo._node_normals = fnormals  # the file's own, at every node
        else:
            geo.file_normals = None
            geo._crease = crease_angle  # split when normals are first asked for
    elif mode == "file":
        if fnormals is None:
            warn(f"{name}: the file has no normals; computing node normals from cells")
        else:
            bad = ~np.isfinite(fnormals).all(axis=1) | (np.abs(fnormals).sum(axis=1) == 0)
            if bad.any():
                # File normals that are zero (many STLs) fall back to computed ones there.
                computed = geo.split_and_node_normals()
                fnormals = np.where(bad[:, None], computed, fnormals)
            geo._node_normals = fnormals
    return geo


def _build_marks(
    raw: RawMesh, name: str, matrix: np.ndarray | None, use_file_colors: bool
) -> Geometry:
    """Points or polylines in world space: non-finite nodes dropped (one line), the file's
    normals (points) kept as the nodes' normals, colours as the file gives them."""
    nodes = np.asarray(raw.nodes, np.float64)
    colors = raw.node_colors if use_file_colors else None
    normals = raw.file_normals
    if colors is not None and not np.isfinite(colors).all():
        warn(f"{name}: colours contain NaN or inf; file colours dropped")
        colors = None
    finite = np.isfinite(nodes).all(axis=1)
    seg = raw.segments
    if not finite.all():
        warn(f"{name}: dropped {int((~finite).sum())} of {len(nodes)} nodes (non-finite)")
        if seg is not None:
            seg = seg[finite[seg].all(axis=1)]
            remap = np.cumsum(finite) - 1
            seg = remap[seg]
        nodes = rows(nodes, finite)
        colors = rows(colors, finite) if colors is not None else None
        normals = rows(normals, finite) if normals is not None else None
    if len(nodes) == 0 or (seg is not None and len(seg) == 0):
        raise MeshError(f"{name}: no finite {raw.kind} left; nothing to draw (re-export it)")
    if matrix is not None:
        nodes = nodes @ matrix[:3, :3].T + matrix[:3, 3]
        if normals is not None:
            normals = normals @ np.linalg.inv(matrix[:3, :3])
    extent = float(np.ptp(nodes, axis=0).max())
    if 0.0 < extent < EXTENT_RANGE[0] or extent > EXTENT_RANGE[1] or not np.isfinite(extent):
        raise MeshError(
            f"{name}: the {raw.kind}' extent {extent:.3g} is outside "
            f"{EXTENT_RANGE[0]:g} .. {EXTENT_RANGE[1]:g}; rescale it ([mesh.transform] scale)"
        )
    geo = Geometry(
        nodes=nodes,
        cells=np.zeros((0, 3), np.uint32),
        node_colors=colors,
        name=name,
        sources=raw.sources,
        kind=raw.kind,
        segments=None if seg is None else np.ascontiguousarray(seg, dtype=np.uint32),
    )
    if normals is not None:
        ln = np.sqrt(np.einsum("ij,ij->i", normals, normals))
        ok = np.isfinite(ln) & (ln > 0)
        if ok.any():
            geo.file_normals = np.divide(
                normals, ln[:, None], out=np.zeros_like(normals), where=ok[:, None]
            )
            geo._node_normals = geo.file_normals
    return geo


def _parts(
    raw: RawMesh, part: np.ndarray | None, n_cells: int, use_file_colors: bool
) -> tuple[Part, ...]:
    """The cell runs of each part (cells already grouped by part), with their materials."""
    mats = raw.part_materials if use_file_colors else (None,) * len(raw.part_materials)
    colored = raw.part_colored if use_file_colors else (False,) * len(raw.part_colored)
    if part is None:
        if mats[0] is None and not colored[0]:
            return ()
        return (Part(0, n_cells, mats[0], colored[0]),)
    counts = np.bincount(part, minlength=len(mats))
    out, start = [], 0
    for k, count in enumerate(counts.tolist()):
        if count:
            out.append(Part(start, count, mats[k], colored[k]))
            start += count
    if all(p.material is None and not p.colored for p in out):
        return ()  # nothing per part: draw it as one
    return tuple(out)


def _split_creases(geo: Geometry, angle: float) -> None:
    """ "auto" normals without the file's: split nodes at creases (creases.py), in place."""
    from viewer.geometry.creases import split_creases

    source, cells, normals = split_creases(geo.nodes, geo.cells, geo.groups, angle)
    if len(source) != len(geo.nodes) or not np.array_equal(source, np.arange(len(geo.nodes))):
        geo.nodes = geo.nodes[source]
        if geo.node_colors is not None:
            geo.node_colors = geo.node_colors[source]
        if geo.uv is not None:
            geo.uv = geo.uv[source]
        geo.groups = geo.groups[source]
        geo.cells = np.ascontiguousarray(cells, dtype=np.uint32)
        geo._cell_normals = None
        geo.version += 1
    geo._crease = None
    geo._node_normals = normals


def load_geometry(
    path: str | Path,
    matrix: np.ndarray | None = None,
    *,
    use_file_colors: bool = True,
    file_normals: bool = False,
    side_files: Path | None = None,
    normals: str | None = None,
    crease_angle: float = DEFAULT_CREASE_ANGLE,
) -> Geometry:
    """Read, repair and prepare a mesh for rendering (`side_files`: a folder its materials,
    textures and buffers may also come from, beyond the mesh file's own)."""
    path = Path(path)
    return build(
        read_mesh(path, side_files),
        path,
        matrix,
        use_file_colors=use_file_colors,
        file_normals=file_normals,
        normals=normals,
        crease_angle=crease_angle,
    )
