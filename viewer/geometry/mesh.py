"""Geometric model: a mesh file -> float64 nodes, uint32 cells, cell and node normals.

Robust by construction: every threshold is relative to the mesh's extent, soups are merged
by position before node normals are averaged, nodes at one position share one normal, and
nodes whose adjacent cell normals cancel fall back to their largest adjacent cell's normal.
Everything is vectorised (no Python loop over cells or nodes; polygons.py ear-clips the
corners of folded polygon faces, and only those, in Python).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from viewer.errors import MeshError, warn
from viewer.geometry.polygons import MAX_CORNERS, refan

# Positions closer than about extent * 2**-20 (1e-6 of the extent, below float32's step
# at the scene origin's distance) are one node.
MERGE_BITS = 20
# A cell whose doubled area is below this share of extent**2 is degenerate (no normal).
DEGENERATE_AREA = 1e-14
# A node normal sum shorter than this share of its cell count has cancelled.
CANCELLED = 1e-6

# Extents float32 shading handles (measured: a sphere renders exactly like the unit one for
# radii 1e-12 .. 1e18; below, |eye - P|^2 falls under safe_normalize's floor, above it
# overflows float32).
EXTENT_RANGE = (1e-10, 1e16)

SUPPORTED = {".obj", ".stl", ".ply", ".off", ".glb", ".gltf"}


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


def _unit_columns(nodes: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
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


def node_normals(nodes: np.ndarray, cells: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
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


@dataclass
class RawMesh:
    nodes: np.ndarray
    cells: np.ndarray
    node_colors: np.ndarray | None
    cell_colors: np.ndarray | None
    file_normals: np.ndarray | None
    colors_nonfinite: bool = False  # the file's colours had NaN/inf (trimesh casts them to 0)


def available_memory() -> int:
    """Bytes the system can give us: MemAvailable (free plus reclaimable page cache; "free"
    alone is small on any busy machine), else free pages; 0 if unknown (no check)."""
    try:
        with open("/proc/meminfo", "rb") as f:
            for line in f:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):  # pragma: no cover
        return 0


def _check_file(path: Path) -> None:
    name = str(path)
    if not path.exists():
        raise MeshError(f"{name}: no such mesh file; check the path")
    if path.is_dir():
        raise MeshError(f"{name}: is a directory, not a mesh file; name a mesh file inside it")
    ext = path.suffix.lower()
    if ext not in SUPPORTED:
        raise MeshError(
            f"{name}: unsupported mesh format {ext or '(no extension)'!r}; "
            f"use one of {', '.join(sorted(SUPPORTED))}"
        )
    if not os.access(path, os.R_OK):
        raise MeshError(f"{name}: cannot read the file (permission denied); check its permissions")
    size = path.stat().st_size
    if size == 0:
        raise MeshError(f"{name}: the file is empty; nothing to draw (re-export the mesh)")
    avail = available_memory()
    # Parsing text formats takes several times the file's size; refuse before trying.
    if avail and size * 4 > avail:
        raise MeshError(
            f"{name}: {size / 2**30:.1f} GiB file is too large for the "
            f"{avail / 2**30:.1f} GiB of available memory; decimate it first"
        )
    if ext == ".stl":
        _check_binary_stl(path, size)


def _check_binary_stl(path: Path, size: int) -> None:
    """A binary STL (even one whose header says "solid") must be 84 + 50 * count bytes."""
    with open(path, "rb") as f:
        head = f.read(84)
    if size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if 84 + 50 * count == size:
            return  # binary and complete
    # Not an exact binary STL: fine if it is ASCII text.
    if head.lstrip()[:5].lower() == b"solid":
        with open(path, "rb") as f:
            sample = f.read(4096)
        if all(b in b"\t\n\r\f\v" or 32 <= b < 127 for b in sample):
            return
    if size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if size < 84 + 50 * count:
            raise MeshError(
                f"{path}: truncated binary STL: header declares {count} cells "
                f"({84 + 50 * count} bytes) but the file has {size} bytes; re-export or "
                "re-download it"
            )
    raise MeshError(f"{path}: not a valid STL file (neither ASCII nor binary); re-export it")


def _file_colors(mesh, path: Path) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per-node or per-cell colours the file really carries (not trimesh's defaults)."""
    visual = getattr(mesh, "visual", None)
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        return np.asarray(visual.vertex_colors[:, :3], np.float32) / 255.0, None
    if kind == "face":
        return None, np.asarray(visual.face_colors[:, :3], np.float32) / 255.0
    if kind == "texture":
        mat = getattr(visual, "material", None)
        ext = path.suffix.lower()
        color = None
        has_texture = False
        if ext in (".glb", ".gltf"):
            bcf = getattr(mat, "baseColorFactor", None)
            if bcf is not None:
                color = np.asarray(bcf[:3], np.float32) / (255.0 if np.max(bcf) > 1 else 1.0)
            has_texture = getattr(mat, "baseColorTexture", None) is not None
        elif ext == ".obj" and _obj_has_mtl(path):
            d = getattr(mat, "diffuse", None)
            if d is not None:
                color = np.asarray(d[:3], np.float32) / 255.0
            has_texture = _obj_mtl_has_map(path)
        if has_texture:
            warn(f"{path}: textures are not drawn (the material colour is used)")
        if color is not None:
            return None, np.broadcast_to(color, (len(mesh.faces), 3)).copy()
    return None, None


_OBJ_BAD_COLOR = re.compile(rb"^[ \t]*v(?:[ \t]+\S+){3}[ \t]+[^\n]*?(?:nan|inf)",
                            re.MULTILINE | re.IGNORECASE)


def _raw_colors_nonfinite(mesh, path: Path) -> bool:
    """NaN/inf in the colours as written: trimesh has already cast them to 0 (black)."""
    ext = path.suffix.lower()
    if ext == ".obj":
        try:
            return _OBJ_BAD_COLOR.search(path.read_bytes()) is not None
        except OSError:
            return False
    if ext == ".ply":
        raw = getattr(mesh, "metadata", {}).get("_ply_raw") or {}
        for element in raw.values():
            data = element.get("data") if isinstance(element, dict) else None
            items = data.items() if isinstance(data, dict) else (
                [(n, data[n]) for n in data.dtype.names] if getattr(data, "dtype", None) is not
                None and data.dtype.names else [])
            for key, values in items:
                if key in ("red", "green", "blue", "alpha", "r", "g", "b", "a") and \
                        np.asarray(values).dtype.kind == "f" and not np.isfinite(values).all():
                    return True
    return False


def _obj_mtllibs(path: Path) -> list[Path]:
    libs = []
    try:
        with open(path, "rb") as f:
            for line in f:
                if line.startswith(b"mtllib"):
                    libs.append(path.parent / line[6:].strip().decode("utf-8", "replace"))
    except OSError:
        pass
    return libs


def _obj_has_mtl(path: Path) -> bool:
    return any(p.is_file() for p in _obj_mtllibs(path))


def _obj_mtl_has_map(path: Path) -> bool:
    for p in _obj_mtllibs(path):
        try:
            if p.is_file() and b"map_Kd" in p.read_bytes():
                return True
        except OSError:
            pass
    return False


def _trimesh_load(path: Path):
    """trimesh's mesh, unprocessed. Not force="mesh": that drops the file's node normals
    and the nodes of a PLY without faces; scenes (several bodies, glTF) are concatenated."""
    import trimesh

    loaded = trimesh.load(str(path), process=False)
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
        if not parts:
            return None
        loaded = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    return loaded


def read_mesh(path: str | Path) -> RawMesh:
    """Load whatever trimesh loads, unprocessed (we merge with relative tolerances ourselves)."""
    path = Path(path)
    _check_file(path)
    ext = path.suffix.lower()
    try:
        mesh = _trimesh_load(path)
    except MemoryError:
        raise MeshError(f"{path}: too large to load into memory; decimate it first") from None
    except OSError as e:  # unreadable after all (permissions changed, I/O error)
        raise MeshError(f"{path}: cannot read the file ({e.strerror or e}); check that it is "
                        "readable") from None
    except Exception as e:  # noqa: BLE001 (trimesh raises many kinds for malformed files)
        if ext == ".obj":
            # trimesh gives up on a whole OBJ for one face with a bad index; we repair.
            return _read_obj_plain(path)
        strips = _strip_mesh(path) if ext == ".ply" else None
        if strips is not None and strips.nodes is not None:
            return strips  # trimesh cannot size a binary `tristrips` element
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MeshError(f"{path}: cannot parse the file ({msg}); check that it is a complete, "
                        f"valid {ext.lstrip('.').upper()} file (re-export it)") from None
    nodes = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if nodes.ndim != 2 or (nodes.size and nodes.shape[1] != 3):
        raise MeshError(f"{path}: nodes are not 3D points (shape {nodes.shape}); "
                        "check the file is a valid mesh")
    nodes = nodes.reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), np.int64)))
    if faces.ndim != 2 or (faces.size and faces.shape[1] != 3):
        raise MeshError(f"{path}: the faces could not be read (shape {faces.shape}): truncated "
                        "or malformed file; re-export it")
    faces = faces.astype(np.int64, copy=False).reshape(-1, 3)
    if len(faces) == 0 and ext == ".ply":
        strips = _strip_mesh(path, nodes)
        if strips is not None:
            return strips
    if mesh is None or not hasattr(mesh, "faces"):
        raise MeshError(f"{path}: holds no cells (faces), only points or lines; nothing to "
                        "draw (export it with faces)")
    node_colors, cell_colors = _file_colors(mesh, path)
    bad_colors = (node_colors is not None or cell_colors is not None) and \
        _raw_colors_nonfinite(mesh, path)
    file_normals = None
    try:
        # The cache's own dict: `in mesh._cache` first re-hashes every array (0.1 s at 1M cells).
        if "vertex_normals" in mesh._cache.cache:
            file_normals = np.asarray(mesh.vertex_normals, np.float64).reshape(-1, 3)
            if len(file_normals) != len(nodes):
                file_normals = None
    except Exception:  # noqa: BLE001 (trimesh internals vary by version)
        file_normals = None
    return RawMesh(nodes, faces, node_colors, cell_colors, file_normals, bad_colors)


def _strip_mesh(path: Path, nodes: np.ndarray | None = None) -> RawMesh | None:
    """A triangle-strip PLY (see plystrips.py), or None if the file has no strips."""
    from viewer.geometry.plystrips import read_strip_mesh

    got = read_strip_mesh(path)
    if got is None:
        return None
    strip_nodes, cells = got
    if strip_nodes is None:
        strip_nodes = nodes
    if strip_nodes is None:
        return RawMesh(None, cells, None, None, None)  # type: ignore[arg-type]
    return RawMesh(strip_nodes, cells, None, None, None)


def _read_obj_plain(path: Path) -> RawMesh:
    """A plain OBJ reader (v and f only) for files trimesh refuses, so build() can repair them.

    Polygons are fanned; relative (negative) indices are resolved; index 0 and unreadable
    coordinates become out-of-range and NaN, which build() drops with a warning.
    """
    nodes: list[list[float]] = []
    colors: list[list[float]] = []
    cells: list[tuple[int, int, int]] = []
    with open(path, "rb") as f:
        for raw in f:
            w = raw.split()
            if not w:
                continue
            if w[0] == b"v":
                vals = []
                for t in w[1:7]:
                    try:
                        vals.append(float(t))
                    except ValueError:
                        vals.append(float("nan"))
                nodes.append((vals[:3] + [float("nan")] * 3)[:3])
                colors.append(vals[3:6] if len(vals) >= 6 else [])
            elif w[0] == b"f":
                idx = []
                for t in w[1:]:
                    try:
                        i = int(t.split(b"/")[0])
                    except ValueError:
                        i = 0
                    idx.append(i - 1 if i > 0 else len(nodes) + i if i < 0 else -1)
                cells += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    node_colors = None
    if nodes and all(len(c) == 3 for c in colors):
        node_colors = np.clip(np.asarray(colors, np.float32), 0.0, 1.0)
    return RawMesh(np.asarray(nodes, np.float64).reshape(-1, 3),
                   np.asarray(cells, np.int64).reshape(-1, 3), node_colors, None, None,
                   node_colors is not None and not np.isfinite(node_colors).all())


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


def build(raw: RawMesh, path: Path, matrix: np.ndarray | None = None, *,
          use_file_colors: bool = True, file_normals: bool = False) -> Geometry:
    """Repair, transform to world space (float64), merge by position, fix winding.

    Cells with out-of-range or non-finite nodes, or fewer than 3 distinct nodes (after merging
    within the tolerance), are dropped with one warning line; duplicate cells silently.
    """
    name = str(path)
    nodes, cells = raw.nodes, raw.cells
    if nodes is None or len(nodes) == 0:
        if len(cells):
            raise MeshError(f"{name}: the mesh has {len(cells)} cells but no nodes; nothing to "
                            "draw (re-export it)")
        nodes = np.zeros((0, 3))
    n_nodes, n_cells = len(nodes), len(cells)
    if n_cells == 0:
        raise MeshError(f"{name}: the mesh has no cells (faces); nothing to draw (export it with "
                        "faces: a point cloud cannot be shaded)")
    # --- repair by index: out-of-range, non-finite
    in_range = ((cells >= 0) & (cells < n_nodes)).all(axis=1)
    safe = np.where(in_range[:, None], cells, 0)
    finite = np.isfinite(nodes).all(axis=1)[safe].all(axis=1) & in_range
    dropped = {"out-of-range": int((~in_range).sum()), "non-finite": int((in_range & ~finite).sum()),
               "fewer than 3 distinct nodes": 0}
    node_colors = raw.node_colors if use_file_colors else None
    cell_colors = raw.cell_colors if use_file_colors else None
    if cell_colors is not None and len(cell_colors) != n_cells:
        # trimesh keeps one colour per polygon face but splits (and regroups) the faces into
        # triangles, so the colours no longer say which cell is which.
        warn(f"{name}: {len(cell_colors)} face colours for {n_cells} cells (polygon faces "
             "split into triangles); file colours dropped")
        cell_colors = None
    if (node_colors is not None or cell_colors is not None) and (
            raw.colors_nonfinite or not np.isfinite(node_colors if node_colors is not None
                                                    else cell_colors).all()):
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
        warn(f"{name}: {too_large} non-convex polygon faces with more than {MAX_CORNERS} "
             "corners left fan-triangulated (they overlap themselves); triangulate them in "
             "a modeller")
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
        raise MeshError(f"{name}: node coordinates overflow after the transform; use a "
                        "smaller scale")
    extent = float(np.ptp(nodes, axis=0).max()) if len(nodes) else 0.0
    if 0.0 < extent < EXTENT_RANGE[0] or extent > EXTENT_RANGE[1]:
        raise MeshError(f"{name}: the mesh's extent {extent:.3g} is outside "
                        f"{EXTENT_RANGE[0]:g} .. {EXTENT_RANGE[1]:g}, where float32 shading "
                        "loses its precision; rescale it ([mesh.transform] scale)")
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
            raise MeshError(f"{name}: no valid cells left after dropping {parts}; nothing to "
                            "draw (repair the mesh in a modeller)")
        warn(f"{name}: dropped {n_bad} of {n_cells} cells ({parts})")
        cells, g = cells[distinct], g[distinct]
    keep = _canonical_unique(g)
    duplicates = len(cells) - len(keep)
    cells = cells[keep]
    if fnormals is not None:
        ln = np.sqrt(np.einsum("ij,ij->i", fnormals, fnormals))
        ok = np.isfinite(ln) & (ln > 0)
        fnormals = np.divide(fnormals, ln[:, None], out=np.zeros_like(fnormals), where=ok[:, None])
    geo = Geometry(nodes=nodes, cells=cells.astype(np.uint32), node_colors=node_colors,
                   file_normals=fnormals, groups=groups, name=name, duplicates=duplicates,
                   refanned=refanned)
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


def load_geometry(path: str | Path, matrix: np.ndarray | None = None, *,
                  use_file_colors: bool = True, file_normals: bool = False) -> Geometry:
    """Read, repair and prepare a mesh for rendering."""
    path = Path(path)
    return build(read_mesh(path), path, matrix, use_file_colors=use_file_colors,
                 file_normals=file_normals)
