"""Mesh files -> RawMesh (nodes, cells, colours as the file has them): size and format checks
before parsing, trimesh for most formats, a plain OBJ reader and the PLY strip decoder where
trimesh fails. No repair here: mesh.py builds the geometric model from what this returns.
"""

from __future__ import annotations

import dataclasses
import io
import logging
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from viewer.errors import MeshError, warn
from viewer.files import describe
from viewer.geometry.raw import RawMesh

if TYPE_CHECKING:
    import trimesh

    from viewer.geometry.sidefiles import SideFiles

SUPPORTED = {".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".3mf", ".dae", ".xyz"}
# Formats trimesh reads through optional packages (the `formats` extra of pyproject.toml).
NEEDS = {".3mf": "networkx and lxml", ".dae": "pycollada"}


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


def check_file(path: Path) -> None:
    name = describe(path)
    try:
        path.stat()
    except FileNotFoundError:
        raise MeshError(f"{name}: no such mesh file; check the path") from None
    except OSError as e:  # a name too long, a loop of symlinks, a folder we may not enter
        raise MeshError(f"{name}: cannot open: {e.strerror}") from None
    if not path.exists():
        raise MeshError(f"{name}: no such mesh file; check the path")
    if path.is_dir():
        raise MeshError(f"{name}: is a directory, not a mesh file; name a mesh file inside it")
    if not path.is_file():  # a FIFO, socket or device: trimesh would block or read forever
        raise MeshError(f"{name}: not a regular file (a pipe, socket or device); name a file")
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
        if b"\0" not in sample and re.search(rb"\bfacet\b|\bendsolid\b", sample.lower()):
            return  # ASCII, with a name in another encoding (Latin-1 and the like)
    if size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if size < 84 + 50 * count:
            raise MeshError(
                f"{path}: truncated binary STL: header declares {count} cells "
                f"({84 + 50 * count} bytes) but the file has {size} bytes; re-export or "
                "re-download it"
            )
    raise MeshError(f"{path}: not a valid STL file (neither ASCII nor binary); re-export it")


def _file_colors(mesh: trimesh.Trimesh) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per-node or per-cell colours the file really carries (not trimesh's defaults)."""
    visual: Any = getattr(mesh, "visual", None)  # trimesh's visuals are untyped
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        return np.asarray(visual.vertex_colors[:, :3], np.float32) / 255.0, None
    if kind == "face":
        return None, np.asarray(visual.face_colors[:, :3], np.float32) / 255.0
    if kind == "texture":  # glTF COLOR_0 beside a material: trimesh keeps it aside
        return _attribute_colors(visual, len(getattr(mesh, "vertices", ()))), None
    return None, None


def _attribute_colors(visual: object, n: int) -> np.ndarray | None:
    """A textured visual's node colours (trimesh's vertex_attributes["color"], glTF COLOR_0
    as its accessor stores it: float, or normalized unsigned byte or short) in 0..1."""
    from viewer.geometry.nodealpha import color_attribute, color_columns

    return color_columns(color_attribute(visual), n, 3)


def _file_uv(mesh: trimesh.Trimesh) -> np.ndarray | None:
    visual = getattr(mesh, "visual", None)
    if getattr(visual, "kind", None) != "texture":
        return None
    uv = getattr(visual, "uv", None)
    if uv is None:
        return None
    uv = np.asarray(uv, np.float64)
    if uv.ndim != 2 or uv.shape[0] != len(mesh.vertices) or uv.shape[1] < 2:
        return None
    return uv[:, :2]


_OBJ_BAD_COLOR = re.compile(
    rb"^[ \t]*v(?:[ \t]+\S+){3}[ \t]+[^\n]*?(?:nan|inf)", re.MULTILINE | re.IGNORECASE
)


def _raw_colors_nonfinite(mesh: trimesh.Trimesh, path: Path) -> bool:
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
            # trimesh's: a dict of columns or a structured array
            data: Any = element.get("data") if isinstance(element, dict) else None
            items = (
                data.items()
                if isinstance(data, dict)
                else (
                    [(n, data[n]) for n in data.dtype.names]
                    if getattr(data, "dtype", None) is not None and data.dtype.names
                    else []
                )
            )
            for key, values in items:
                if (
                    key in ("red", "green", "blue", "alpha", "r", "g", "b", "a")
                    and np.asarray(values).dtype.kind == "f"
                    and not np.isfinite(values).all()
                ):
                    return True
    return False


@contextmanager
def _quiet_trimesh() -> Iterator[None]:
    """trimesh logs tracebacks for side files it cannot load; we say it in one line."""
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


_NON_ASCII = bytes(range(128)) + b"?" * 128  # a translation table: bytes >= 128 -> "?"


def _ascii_text(path: Path) -> io.BytesIO:
    """The file with non-ASCII bytes as "?" (a PLY: in its header only; the body may be binary)."""
    data = path.read_bytes()
    if path.suffix.lower() == ".ply":
        end = data.find(b"end_header")
        end = len(data) if end < 0 else end
        return io.BytesIO(data[:end].translate(_NON_ASCII) + data[end:])
    return io.BytesIO(data.translate(_NON_ASCII))


def _trimesh_load(path: Path, side: SideFiles, fed: dict):
    """trimesh's meshes, unprocessed: a list of parts (a scene's geometries with their node
    transforms applied, instances repeated), or a single non-mesh object (points, lines), or
    None. Not force="mesh": that drops the file's node normals and the nodes of a PLY
    without faces. Every side file is read through `side` (sidefiles.py); a 3MF or COLLADA
    file through archives.py (only the members and XML it needs, checked first). `fed`
    gets what the readers beside trimesh's need: a glTF's JSON materials (read once, also
    for the layout check and the poses), a 3MF's checked colour parts."""
    import trimesh

    from viewer.geometry.archives import prepare

    ext = path.suffix.lower()
    source: str | io.BytesIO = str(path)
    kind: dict = {}
    prepared = prepare(path)  # 3MF, COLLADA: only the members needed, budgeted, no DTD
    if prepared is not None:
        (source, fed["3mf colours"]), kind = prepared, {"file_type": ext[1:]}
    if ext in (".gltf", ".glb"):
        from viewer.geometry.gltf_pose import prepare as pose  # skins, morphs; Draco
        from viewer.geometry.gltfcheck import check_layout, gltf_json

        got = gltf_json(path)  # the JSON's one parse
        fed["json materials"] = got.doc.get("materials") if got is not None else None
        check_layout(path, side, got)  # every allocation bounded by the bytes the file holds
        posed = pose(path, side, got)
        if posed is not None:
            source, kind = io.BytesIO(posed), {"file_type": ext[1:]}
    elif ext == ".dae" and prepared is not None:
        from viewer.geometry.collada_pose import bind_shape  # skinned: its bind shape

        posed = bind_shape(prepared[0].getvalue())  # the checked document, never the file
        if posed is not None:
            source = io.BytesIO(posed)
    with _quiet_trimesh():
        try:
            loaded = trimesh.load(source, process=False, resolver=side, **kind)
        except (UnicodeDecodeError, ModuleNotFoundError) as e:
            if prepared is not None or (
                isinstance(e, ModuleNotFoundError) and e.name != "charset_normalizer"
            ):
                raise
            # A comment or name in another encoding (Latin-1, say): text formats hold such
            # bytes only there, so they become "?" and the numbers are read as written.
            loaded = trimesh.load(
                _ascii_text(path), file_type=path.suffix.lower()[1:], process=False, resolver=side
            )
    return trimesh_parts(loaded)


def trimesh_parts(loaded: object, label: str = "<mesh>") -> object:
    """A trimesh object as parts: [(Trimesh, world matrix or None)], a non-mesh object as it
    is (points, lines), or None. A scene's graph is walked as trimesh's dump() does, without
    its copies (which drop the file's normals); instances are repeated. A node the graph
    does not reach from its base frame (a cycle) is one line naming `label` and the node."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            try:
                matrix, name = loaded.graph[node]
            except (ValueError, KeyError, RecursionError) as e:  # "Iteration limit exceeded!"
                raise MeshError(
                    f"{label}: scene graph: no path from {loaded.graph.base_frame!r} to node "
                    f"{node!r} (a cycle or a detached node: {e})"
                ) from None
            g = loaded.geometry.get(name)
            if isinstance(g, trimesh.Trimesh):
                m = np.asarray(matrix, np.float64)
                parts.append((g, None if np.array_equal(m, np.eye(4)) else m))
        return parts or None
    if isinstance(loaded, trimesh.Trimesh):
        return [(loaded, None)]
    return loaded


def _file_normals(mesh: trimesh.Trimesh, n_nodes: int) -> np.ndarray | None:
    try:
        # The cache's own dict: `in mesh._cache` first re-hashes every array (0.1 s at 1M cells).
        if "vertex_normals" in mesh._cache.cache:
            normals = np.asarray(mesh.vertex_normals, np.float64).reshape(-1, 3)
            return normals if len(normals) == n_nodes else None
    except Exception:  # noqa: BLE001 (trimesh internals vary by version)
        pass
    return None


def joined(parts: list, path: Path, side: SideFiles, fed: dict | None = None) -> tuple:
    """Parts -> one indexed mesh: nodes, cells, colours, normals, UVs, and per part its cells'
    range and material (concatenated here: trimesh's own concatenation merges materials);
    `fed`: what _trimesh_load read for the materials (a glTF's JSON materials)."""
    from viewer.geometry.materials import from_visual, gltf_default
    from viewer.geometry.nodealpha import same_width, with_node_alpha

    nodes, cells, node_cols, cell_cols, normals, uvs = [], [], [], [], [], []
    part_of_cell, materials, colored = [], [], []
    cache: dict = {"json materials": (fed or {}).get("json materials")}
    offset = 0
    for k, (mesh, matrix) in enumerate(parts):
        v = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
        if v.ndim != 2 or (v.size and v.shape[1] != 3):
            raise MeshError(
                f"{path}: nodes are not 3D points (shape {v.shape}); check the file is a valid mesh"
            )
        v = v.reshape(-1, 3)
        f = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), np.int64)))
        if f.ndim != 2 or (f.size and f.shape[1] != 3):
            raise MeshError(
                f"{path}: the faces could not be read (shape {f.shape}): truncated "
                "or malformed file; re-export it"
            )
        f = f.astype(np.int64, copy=False).reshape(-1, 3)
        nc, cc = _file_colors(mesh)
        nrm = _file_normals(mesh, len(v))
        if matrix is not None:  # the node's transform (scene graph), as dump() applies it
            v = v @ matrix[:3, :3].T + matrix[:3, 3]
            if nrm is not None:
                nrm = nrm @ np.linalg.inv(matrix[:3, :3])  # rows: n' = M^-T n
            if np.linalg.det(matrix[:3, :3]) < 0:
                f = f[:, [0, 2, 1]]  # a mirror flips winding; keep normals outward
        nodes.append(v)
        cells.append(f + offset)
        node_cols.append(nc)
        cell_cols.append(cc)
        normals.append(nrm)
        uvs.append(_file_uv(mesh))
        part_of_cell.append(np.full(len(f), k, np.int32))
        fm = from_visual(getattr(mesh, "visual", None), path, side, cache)
        if fm is None and path.suffix.lower() in (".glb", ".gltf"):  # no material: glTF's
            fm = cache.setdefault("gltf default", gltf_default(describe(path)))
        materials.append(fm)
        if nc is not None:  # COLOR_0's alpha where BLEND or MASK reads it (nodealpha.py)
            reads = fm is not None and fm.alpha_mode in ("BLEND", "MASK")
            node_cols[-1] = with_node_alpha(nc, getattr(mesh, "visual", None), reads)
        colored.append(nc is not None or cc is not None)
        offset += len(v)
    for k, fm in enumerate(materials):
        if fm is not None and (fm.has_texture or fm.has_emissive_texture) and uvs[k] is None:
            warn(
                f"{describe(path)}: texture {describe(fm.texture_name or 'of a part')} has no "
                "texture coordinates (UVs) in the file; drawn without it"
            )
            materials[k] = dataclasses.replace(fm, texture=None, emissive_texture=None)
    maps = cache.get("not drawn")
    if maps:
        warn(
            f"{describe(path)}: {', '.join(sorted(maps))} textures are not drawn "
            "(base colour and emissive only)"
        )
    n = offset
    all_nodes = np.concatenate(nodes) if len(nodes) > 1 else nodes[0]
    all_cells = np.concatenate(cells) if len(cells) > 1 else cells[0]
    node_colors = cell_colors = None
    if any(c is not None for c in node_cols) or any(c is not None for c in cell_cols):
        if len(parts) == 1:
            node_colors, cell_colors = node_cols[0], cell_cols[0]
        else:  # per-cell colours for all (white where a part has none: its material says)
            per_cell: list[np.ndarray | None] = []
            for f, nc, cc in zip(cells, node_cols, cell_cols, strict=True):
                if cc is not None:
                    per_cell.append(cc)
                elif nc is not None:
                    per_cell.append(None)
                else:
                    per_cell.append(np.ones((len(f), 3), np.float32))
            if all(c is not None for c in per_cell):
                cell_colors = np.concatenate(cast(list[np.ndarray], per_cell))  # none is None
            else:  # some parts colour their nodes: colours per node for all
                cols = []
                for v, nc, cc in zip(nodes, node_cols, cell_cols, strict=True):
                    cols.append(nc if nc is not None else np.ones((len(v), 3), np.float32))
                    if cc is not None:  # rare: face colours beside node colours; mean per node
                        cols[-1] = np.ones((len(v), 3), np.float32)
                node_colors = np.concatenate(same_width(cols))
    file_normals = None
    if all(x is not None for x in normals):
        # none is None (checked just above)
        file_normals = (
            np.concatenate(cast(list[np.ndarray], normals)) if len(normals) > 1 else normals[0]
        )
    uv = None
    if any(u is not None for u in uvs):
        uv = np.concatenate(
            [u if u is not None else np.zeros((len(v), 2)) for u, v in zip(uvs, nodes, strict=True)]
        )
    cell_parts = np.concatenate(part_of_cell) if len(parts) > 1 else None
    assert len(all_nodes) == n
    return (
        all_nodes,
        all_cells,
        node_colors,
        cell_colors,
        file_normals,
        uv,
        cell_parts,
        tuple(materials),
        tuple(colored),
    )


def read_mesh(path: str | Path, side_files: Path | None = None) -> RawMesh:
    """Load whatever trimesh loads, unprocessed (we merge with relative tolerances ourselves).

    Side files come only from the mesh's folder or `side_files` (sidefiles.py); what was not
    read is one warning line, or the error when the geometry needed it."""
    path = Path(path)
    check_file(path)
    from viewer.geometry.fastread import read_fast  # plain binary PLY/STL, plain OBJ

    fast = read_fast(path)
    if fast is not None:
        return fast  # the same RawMesh as below, without trimesh's import and copies
    from viewer.geometry.plystrips import strip_raw_mesh
    from viewer.geometry.sidefiles import SideFiles

    ext = path.suffix.lower()
    side = SideFiles(path, side_files)
    fed: dict = {}
    try:
        mesh = _trimesh_load(path, side, fed)
    except MemoryError:
        raise MeshError(f"{path}: too large to load into memory; decimate it first") from None
    except OSError as e:  # unreadable after all (permissions changed, I/O error)
        raise MeshError(
            f"{path}: cannot read the file ({e.strerror or e}); check that it is readable"
        ) from None
    except ImportError as e:  # an optional reader package (3MF, COLLADA) is missing
        what = NEEDS.get(ext, getattr(e, "name", None) or "an optional package")
        raise MeshError(
            f"{describe(path)}: reading {ext.lstrip('.').upper()} files needs {what}; "
            "install them with: pip install 'viewer[formats]'"
        ) from None
    except MeshError:
        raise  # refused before parsing (archives.py, gltfcheck.py): already one line
    except Exception as e:  # noqa: BLE001 (trimesh raises many kinds for malformed files)
        if side.refused and ext in (".gltf", ".glb"):  # its buffers hold the geometry
            raise MeshError(
                f"{describe(path)}: needs side files that were not read: {side.summary()}; "
                "keep them in the mesh file's folder, or allow theirs with --side-files DIR"
            ) from None
        if ext == ".obj":
            # trimesh gives up on a whole OBJ for one face with a bad index; we repair.
            return _read_obj_plain(path)
        strips = strip_raw_mesh(path) if ext == ".ply" else None
        if strips is not None and strips.nodes is not None:
            return strips  # trimesh cannot size a binary `tristrips` element
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MeshError(
            f"{path}: cannot parse the file ({msg}); check that it is a complete, "
            f"valid {ext.lstrip('.').upper()} file (re-export it)"
        ) from None
    if mesh is None or not isinstance(mesh, list):
        if ext == ".ply":
            strips = strip_raw_mesh(path, _point_nodes(mesh))
            if strips is not None:
                return strips
        got = marks(mesh, path)
        if got is not None:
            return got
        raise MeshError(
            f"{path}: holds no cells (faces), only points or lines; nothing to "
            "draw (export it with faces)"
        )
    if ext == ".3mf":  # colour groups and base materials, which trimesh does not read
        from viewer.geometry.colors3mf import colored_parts

        mesh = colored_parts(path, mesh, fed.get("3mf colours"))
    nodes, faces, node_colors, cell_colors, file_normals, uv, cell_parts, materials, colored = (
        joined(mesh, path, side, fed)
    )
    if len(faces) == 0 and ext == ".ply":
        strips = strip_raw_mesh(path, nodes)
        if strips is not None:
            return strips
    if ext == ".ply" and len(mesh) == 1:  # colours by every common name (plycolors.py)
        node_colors, cell_colors, colored = _ply_named_colors(
            mesh[0][0], len(nodes), len(faces), node_colors, cell_colors, colored
        )
    if ext == ".ply" and len(mesh) == 1:  # MeshLab's several TextureFiles (plytextures.py)
        from viewer.geometry.plytextures import texture_parts

        split = texture_parts(path, side, mesh[0][0], len(faces), colored[0])
        if split is not None:
            cell_parts, materials, colored = split
    if side.refused:
        warn(f"{describe(path)}: side files not read: {side.summary()}")
    from viewer.geometry.texturecheck import warn_unreadable_side_textures

    warn_unreadable_side_textures(path, side)  # what trimesh dropped at debug level
    bad_colors = (node_colors is not None or cell_colors is not None) and _raw_colors_nonfinite(
        mesh[0][0], path
    )
    raw = RawMesh(
        nodes,
        faces,
        node_colors,
        cell_colors,
        file_normals,
        bad_colors,
        side.sources(),
        uv=uv,
        cell_parts=cell_parts,
        part_materials=materials,
        part_colored=colored,
    )
    if ext in (".gltf", ".glb"):  # custom `_NAME` attributes: scalar fields (fields.py)
        from viewer.geometry.fields import attribute_fields

        raw.node_fields = attribute_fields([part for part, _ in mesh])
    return raw


def _ply_named_colors(
    mesh: object,
    n_nodes: int,
    n_cells: int,
    node_colors: np.ndarray | None,
    cell_colors: np.ndarray | None,
    colored: tuple,
) -> tuple:
    """The PLY's node or cell colours as plycolors.py reads them (node colours first, as
    trimesh and fastread.py choose), in place of trimesh's; trimesh's where it has none."""
    from viewer.geometry.plycolors import ply_colors

    vc, fc = ply_colors((getattr(mesh, "metadata", None) or {}).get("_ply_raw"))
    if vc is not None and len(vc) == n_nodes:
        return vc, None, (True,)
    if fc is not None and len(fc) == n_cells:
        return None, fc, (True,)
    return node_colors, cell_colors, colored


def _obj_segments(path: Path, n_nodes: int) -> np.ndarray | None:
    """The OBJ's `l` records (polylines) as node index pairs; None if it has none."""
    pairs: list[tuple[int, int]] = []
    count = 0
    with open(path, "rb") as f:
        for raw in f:
            w = raw.split()
            if not w:
                continue
            if w[0] == b"v":
                count += 1
            elif w[0] == b"l":
                idx = []
                for t in w[1:]:
                    try:
                        i = int(t.split(b"/")[0])
                    except ValueError:
                        i = 0
                    idx.append(i - 1 if i > 0 else count + i if i < 0 else -1)
                pairs += [(idx[k], idx[k + 1]) for k in range(len(idx) - 1)]
    if not pairs:
        return None
    seg = np.asarray(pairs, np.int64).reshape(-1, 2)
    ok = ((seg >= 0) & (seg < n_nodes)).all(axis=1) & (seg[:, 0] != seg[:, 1])
    if not ok.all():
        warn(
            f"{describe(path)}: dropped {int((~ok).sum())} of {len(seg)} line segments "
            "(out-of-range or repeated nodes)"
        )
    return seg[ok]


def marks(obj: object, path: Path) -> RawMesh | None:
    """A point cloud (PLY, XYZ, an OBJ of nodes) or an OBJ's polylines, or None."""
    nodes = _point_nodes(obj)
    if nodes is None or len(nodes) == 0:
        return None
    from viewer.geometry.plycolors import ply_colors

    colors = None
    raw_colors = getattr(obj, "colors", None)
    named = ply_colors((getattr(obj, "metadata", None) or {}).get("_ply_raw"))[0]
    if named is not None and len(named) == len(nodes):
        colors = named  # a PLY's colours by any common name and type (plycolors.py)
    elif raw_colors is not None and len(raw_colors) == len(nodes):
        c = np.asarray(raw_colors)
        if c.ndim == 2 and c.shape[1] >= 3:
            scale = 255.0 if c.dtype.kind in "ui" or c[:, :3].max() > 1.0 else 1.0
            colors = (c[:, :3].astype(np.float32) / scale).astype(np.float32)
    normals = None
    raw = (getattr(obj, "metadata", None) or {}).get("_ply_raw") or {}
    vertex: Any = raw.get("vertex", {}).get("data") if isinstance(raw, dict) else None
    # ASCII: a dict of columns; binary: a structured array (its fields)
    fields = vertex if isinstance(vertex, dict) else getattr(vertex, "dtype", None)
    fields = getattr(fields, "names", fields) or ()
    if all(k in fields for k in ("nx", "ny", "nz")):
        normals = np.column_stack(
            [np.asarray(vertex[k], np.float64).reshape(-1) for k in ("nx", "ny", "nz")]
        )
        if len(normals) != len(nodes):
            normals = None
    if path.suffix.lower() == ".obj":
        seg = _obj_segments(path, len(nodes))
        if seg is not None:
            if len(seg) == 0:
                return None
            return RawMesh(
                nodes, np.zeros((0, 3), np.int64), colors, None, None, kind="lines", segments=seg
            )
    return RawMesh(nodes, np.zeros((0, 3), np.int64), colors, None, normals, kind="points")


def _point_nodes(obj: object) -> np.ndarray | None:
    v = getattr(obj, "vertices", None)
    if v is None:
        return None
    v = np.asarray(v, np.float64)
    return v.reshape(-1, 3) if v.ndim == 2 and v.shape[1:] == (3,) else None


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
                    if abs(i) > 1 << 62:  # beyond int64: out of range, dropped like index 0
                        i = 0
                    idx.append(i - 1 if i > 0 else len(nodes) + i if i < 0 else -1)
                cells += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    node_colors = None
    if nodes and all(len(c) == 3 for c in colors):
        node_colors = np.clip(np.asarray(colors, np.float32), 0.0, 1.0)
    return RawMesh(
        np.asarray(nodes, np.float64).reshape(-1, 3),
        np.asarray(cells, np.int64).reshape(-1, 3),
        node_colors,
        None,
        None,
        node_colors is not None and not np.isfinite(node_colors).all(),
    )
