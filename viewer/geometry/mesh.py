"""Geometric model: a mesh file -> float64 nodes, uint32 cells, cell and node normals.

Robust by construction: every threshold is relative to the mesh's extent, soups are merged
by position before node normals are averaged, nodes at one position share one normal, and
nodes whose adjacent cell normals cancel fall back to their largest adjacent cell's normal.
Everything is vectorised (no Python loop over cells or nodes; polygons.py ear-clips the
corners of folded polygon faces, and only those, in Python).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from viewer.errors import MeshError, warn
from viewer.geometry.normals import cell_normals, node_normals
from viewer.geometry.raw import RawMesh
from viewer.geometry.readers import read_mesh
from viewer.geometry.repair import EXTENT_RANGE, repair, rows
from viewer.scene.spec import DEFAULT_CREASE_ANGLE

if TYPE_CHECKING:
    from viewer.geometry.materials import FileMaterial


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
    node_colors: np.ndarray | None = None  # (N, 3) float32 in 0..1; (N, 4): glTF BLEND's
    # COLOR_0 alpha as a fourth column (geometry/nodealpha.py), carried as the colours are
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
    # The drawn scalar field (geometry/fields.py): (N,) float32 per node (a cell field on
    # its cells' split corners), its name as asked, and whether the file gave it per cell.
    field_values: np.ndarray | None = None
    field_name: str | None = None
    field_cells: bool = False
    field_range_of: np.ndarray | None = None  # a proxy's: its mesh's values, for the range
    _cell_normals: np.ndarray | None = field(default=None, repr=False)
    _node_normals: np.ndarray | None = field(default=None, repr=False)
    _sphere: tuple | None = field(default=None, repr=False)  # (nodes, bounds, sphere)
    # "auto" normals without the file's: the crease angle. with_node_normals() then makes
    # the geometry split at creases (only when a program reads normals: flat never pays).
    _crease: float | None = field(default=None, repr=False)
    # That split geometry, made once by with_node_normals() (None: not made, or no split).
    _split: Geometry | None = field(default=None, repr=False)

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
            s = self._sphere = (used, *_bounds_and_sphere(used))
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
        """Are the node normals known (the file's, or computed, the crease split made)?"""
        return self._node_normals is not None or self._split is not None

    def with_node_normals(self) -> Geometry:
        """This geometry with its node normals known: itself (the normals computed once), or,
        with "auto" normals and none from the file, a new Geometry split at creases
        (creases.py: nodes, cells, colours and UVs re-indexed, its normals set), made once
        and kept here. `self`'s nodes and cells never change, so buffers uploaded from it
        stay valid; draw the geometry this returns wherever a program reads normals. Flat
        shading never calls it, and never pays for it."""
        if self._split is not None:
            return self._split
        if self._node_normals is None:
            if self._crease is not None:
                split = _split_creases(self, self._crease)
                if split is not self:
                    self._split = split
                    return split
            else:
                self._node_normals = node_normals(self.nodes, self.cells, self.groups)
        return self

    def drawn(self) -> Geometry:
        """The geometry to draw without normals: the crease split if with_node_normals()
        made one (one set of buffers, whatever the shading), else `self`. Both have the
        same cells at the same positions, in the same order."""
        split = self._split
        return self if split is None else split

    def normals(self) -> np.ndarray:
        """The node normals of these nodes (float64, unit). ValueError where "auto" normals
        split the nodes at creases: those belong to with_node_normals()' geometry."""
        if self.with_node_normals() is not self:
            raise ValueError(f"{self.name}: nodes split at creases; use with_node_normals()")
        assert self._node_normals is not None  # with_node_normals() set it
        return self._node_normals


def _bounds_and_sphere(nodes: np.ndarray, bounds: tuple | None = None) -> tuple:
    """((lo, hi), (centre, radius)) of the nodes, a column at a time: the same numbers as
    nodes.min(axis=0), nodes.max(axis=0) and ((nodes - centre) ** 2).sum(axis=1)'s largest
    root (that sum adds x^2 + y^2 first, then z^2; tests/test_geometry.py), at a tenth of
    the cost (axis-0 reductions of (N, 3) arrays: 42 against 5 ms at 1.3M cells).
    `bounds`: (lo, hi) of these very nodes, taken the same way already (check_extent)."""
    if not len(nodes):  # what the (N, 3) reductions raise on
        raise ValueError("zero-size array: no bounds")
    cols = [nodes[:, k] for k in range(3)]
    if bounds is None:
        bounds = (np.array([c.min() for c in cols]), np.array([c.max() for c in cols]))
    lo, hi = bounds
    centre = (lo + hi) * 0.5
    d2 = np.subtract(cols[0], centre[0])
    d2 *= d2
    for k in (1, 2):
        dk = np.subtract(cols[k], centre[k])
        dk *= dk
        d2 += dk
    return (lo, hi), (centre, float(np.sqrt(d2.max())))


def build(
    raw: RawMesh,
    path: Path,
    matrix: np.ndarray | None = None,
    *,
    use_file_colors: bool = True,
    file_normals: bool = False,
    normals: str | None = None,
    crease_angle: float = DEFAULT_CREASE_ANGLE,
    scalars: str | None = None,
) -> Geometry:
    """Repair, transform to world space (float64), merge by position, fix winding: the
    stages of repair.py over one record, then the Geometry and its normals.

    `normals` ("node", "file" or "auto", see MeshSpec.normals; default: "file" if
    `file_normals` else "node") decides the node normals; "auto" may split nodes at creases.

    Cells with out-of-range or non-finite nodes, or fewer than 3 distinct nodes (after merging
    within the tolerance), are dropped with one warning line; duplicate cells silently.
    `scalars`: the field drawn through a colour map (geometry/fields.py), carried through.
    """
    name = str(path)
    mode = normals or ("file" if file_normals else "node")
    if raw.kind != "cells":
        if scalars is not None:
            raise MeshError(f"{name}: scalar fields are drawn on cells; the file has {raw.kind}")
        return _build_marks(raw, name, matrix, use_file_colors)
    chosen = None
    if scalars is not None:
        from viewer.geometry.fields import choose

        chosen = choose(raw, scalars, name)
    field = None if chosen is None else (chosen.values, chosen.per_cell)
    m = repair(raw, name, matrix, mode, use_file_colors, field)
    fnormals = m.file_normals
    geo = Geometry(
        nodes=np.ascontiguousarray(m.nodes),  # a reader may give columns (fastread's STL)
        cells=m.cells.astype(np.uint32),
        node_colors=m.node_colors,
        file_normals=fnormals,
        groups=m.groups,
        name=name,
        duplicates=m.duplicates,
        refanned=m.refanned,
        sources=raw.sources,
        uv=None if m.uv is None else m.uv.astype(np.float32),
        parts=_parts(raw, m.part, len(m.cells), use_file_colors),
        field_values=None if m.node_field is None else m.node_field.astype(np.float32),
        field_name=scalars,
        field_cells=chosen is not None and chosen.per_cell,
    )
    if m.bounds is not None and m.bounds_of is geo.nodes and len(geo.nodes):  # unmerged
        geo._sphere = (geo.nodes, *_bounds_and_sphere(geo.nodes, m.bounds))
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
                computed = node_normals(geo.nodes, geo.cells, geo.groups)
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
    finite = cast(np.ndarray, np.isfinite(nodes).all(axis=1))  # (N, 3) -> (N,): an array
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


def _split_creases(geo: Geometry, angle: float) -> Geometry:
    """ "auto" normals without the file's: `geo` split at creases (creases.py), a new
    Geometry with its normals; `geo` itself, its normals set, where nothing splits."""
    from viewer.geometry.creases import split_creases

    assert geo.groups is not None  # build's repair (merge) sets groups wherever _crease is set
    source, cells, normals = split_creases(geo.nodes, geo.cells, geo.groups, angle)
    if len(source) == len(geo.nodes) and np.array_equal(source, np.arange(len(geo.nodes))):
        geo._node_normals = normals
        return geo
    return dataclasses.replace(
        geo,
        nodes=geo.nodes[source],
        cells=np.ascontiguousarray(cells, dtype=np.uint32),
        node_colors=None if geo.node_colors is None else geo.node_colors[source],
        uv=None if geo.uv is None else geo.uv[source],
        field_values=None if geo.field_values is None else geo.field_values[source],
        groups=geo.groups[source],
        _cell_normals=None,
        _node_normals=normals,
        _sphere=None,
        _crease=None,
        _split=None,
    )


def load_geometry(
    path: str | Path,
    matrix: np.ndarray | None = None,
    *,
    use_file_colors: bool = True,
    file_normals: bool = False,
    side_files: Path | None = None,
    normals: str | None = None,
    crease_angle: float = DEFAULT_CREASE_ANGLE,
    scalars: str | None = None,
) -> Geometry:
    """Read, repair and prepare a mesh for rendering (`side_files`: a folder its materials,
    textures and buffers may also come from, beyond the mesh file's own; `scalars`: the
    field to draw, read from the file only when asked for)."""
    path = Path(path)
    raw = read_mesh(path, side_files)
    if scalars is not None:
        from viewer.geometry.fields import read_file_fields

        read_file_fields(path, raw, scalars)
    return build(
        raw,
        path,
        matrix,
        use_file_colors=use_file_colors,
        file_normals=file_normals,
        normals=normals,
        crease_angle=crease_angle,
        scalars=scalars,
    )
