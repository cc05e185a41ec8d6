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

import numpy as np

from viewer.errors import MeshError, warn
from viewer.geometry.normals import MERGE_BITS, cell_normals, node_normals, position_groups
from viewer.geometry.polygons import MAX_CORNERS, refan
from viewer.geometry.readers import RawMesh, read_mesh

# Extents float32 shading handles (measured: a sphere renders exactly like the unit one for
# radii 1e-12 .. 1e18; below, |eye - P|^2 falls under safe_normalize's floor, above it
# overflows float32).
EXTENT_RANGE = (1e-10, 1e16)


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
    _cell_normals: np.ndarray | None = field(default=None, repr=False)
    _node_normals: np.ndarray | None = field(default=None, repr=False)

    @property
    def extent(self) -> float:
        lo, hi = self.nodes.min(axis=0), self.nodes.max(axis=0)
        return float(np.linalg.norm(hi - lo))

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre of the bounding box and the largest node distance from it (float64)."""
        used = self.nodes
        centre = (used.min(axis=0) + used.max(axis=0)) * 0.5
        radius = float(np.sqrt(((used - centre) ** 2).sum(axis=1).max()))
        return centre, radius

    def cell_normals(self) -> np.ndarray:
        if self._cell_normals is None:
            self._cell_normals, _ = cell_normals(self.nodes, self.cells)
        return self._cell_normals

    def node_normals(self) -> np.ndarray:
        if self._node_normals is None:
            self._node_normals = node_normals(self.nodes, self.cells, self.groups)
        return self._node_normals


# --------------------------------------------------------------------------- normals


def _distinct(c: np.ndarray) -> np.ndarray:
    return (c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2])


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
    s = np.sort(g, axis=1)
    if len(s) and int(s[:, 2].max()) < (1 << 21):
        key = (s[:, 0] << 42) | (s[:, 1] << 21) | s[:, 2]
        order = np.argsort(key)  # unstable: 4x cheaper than stable, and ties are rare
        ks = key[order]
        same = ks[1:] == ks[:-1]
        if not same.any():
            return order  # no duplicates (the common case)
        order = np.argsort(key, kind="stable")  # duplicates: keep the first in file order
        ks = key[order]
        dup_sorted = np.r_[False, ks[1:] == ks[:-1]]
    else:
        order = np.lexsort((s[:, 2], s[:, 1], s[:, 0]))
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
) -> Geometry:
    """Repair, transform to world space (float64), merge by position, fix winding.

    Cells with out-of-range or non-finite nodes, or fewer than 3 distinct nodes (after merging
    within the tolerance), are dropped with one warning line; duplicate cells silently.
    """
    name = str(path)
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
    # --- repair by index: out-of-range, non-finite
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
    fnormals = raw.file_normals if file_normals else None
    if not finite.all():
        cells = cells[finite]
        if cell_colors is not None:
            cell_colors = cell_colors[finite]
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
        nodes = nodes[used]
        cells = remap[cells]
        if node_colors is not None:
            node_colors = node_colors[used]
        if fnormals is not None:
            fnormals = fnormals[used]
    # --- per-cell colours become per-node colours by splitting nodes at cell corners
    if cell_colors is not None:
        corner = cells.reshape(-1)
        nodes = nodes[corner]
        node_colors = np.repeat(cell_colors, 3, axis=0)
        fnormals = fnormals[corner] if fnormals is not None else None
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
    extent = float(np.ptp(nodes, axis=0).max()) if len(nodes) else 0.0
    if 0.0 < extent < EXTENT_RANGE[0] or extent > EXTENT_RANGE[1]:
        raise MeshError(
            f"{name}: the mesh's extent {extent:.3g} is outside "
            f"{EXTENT_RANGE[0]:g} .. {EXTENT_RANGE[1]:g}, where float32 shading "
            "loses its precision; rescale it ([mesh.transform] scale)"
        )
    far = float(np.abs(nodes).max()) if len(nodes) else 0.0
    step = float(np.spacing(far))
    if extent > 0.0 and step > 0.5 * extent * 2.0**-MERGE_BITS:
        # Checked before the merge: its "dropped cells" would otherwise be the first line.
        raise MeshError(
            f"{name}: the mesh (extent {extent:.3g}) lies {far:.3g} from the world origin, "
            f"where float64 coordinates are {step:.3g} apart: its nodes were rounded and its "
            "shape is lost; move it nearer the origin ([mesh.transform] translate)"
        )
    # --- merge by position (relative tolerance); colour seams and file normals keep nodes
    groups, n_groups = position_groups(nodes)
    if node_colors is None and fnormals is None and n_groups < len(nodes):
        first = np.full(n_groups, len(nodes), np.int64)
        np.minimum.at(first, groups, np.arange(len(nodes)))
        nodes = nodes[first]
        cells = groups[cells]
        groups = np.arange(n_groups, dtype=np.int64)
    g = groups[cells]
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
        cells, g = cells[distinct], g[distinct]
    keep = _canonical_unique(g)
    duplicates = len(cells) - len(keep)
    cells = cells[keep]
    if fnormals is not None:
        ln = np.sqrt(np.einsum("ij,ij->i", fnormals, fnormals))
        ok = np.isfinite(ln) & (ln > 0)
        fnormals = np.divide(fnormals, ln[:, None], out=np.zeros_like(fnormals), where=ok[:, None])
    geo = Geometry(
        nodes=nodes,
        cells=cells.astype(np.uint32),
        node_colors=node_colors,
        file_normals=fnormals,
        groups=groups,
        name=name,
        duplicates=duplicates,
        refanned=refanned,
        sources=raw.sources,
    )
    if file_normals:
        if fnormals is None:
            warn(f"{name}: the file has no normals; computing node normals from cells")
        else:
            bad = ~np.isfinite(fnormals).all(axis=1) | (np.abs(fnormals).sum(axis=1) == 0)
            if bad.any():
                # File normals that are zero (many STLs) fall back to computed ones there.
                computed = geo.node_normals()
                fnormals = np.where(bad[:, None], computed, fnormals)
            geo._node_normals = fnormals
    return geo


def load_geometry(
    path: str | Path,
    matrix: np.ndarray | None = None,
    *,
    use_file_colors: bool = True,
    file_normals: bool = False,
    side_files: Path | None = None,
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
    )
