"""Mesh files -> RawMesh (nodes, cells, colours as the file has them): size and format checks
before parsing, trimesh for most formats, a plain OBJ reader and the PLY strip decoder where
trimesh fails. No repair here: mesh.py builds the geometric model from what this returns.
"""

from __future__ import annotations

import io
import logging
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import MeshError, warn
from viewer.files import describe

if TYPE_CHECKING:
    import trimesh

    from viewer.geometry.sidefiles import SideFiles

SUPPORTED = {".obj", ".stl", ".ply", ".off", ".glb", ".gltf"}


@dataclass
class RawMesh:
    nodes: np.ndarray
    cells: np.ndarray
    node_colors: np.ndarray | None
    cell_colors: np.ndarray | None
    file_normals: np.ndarray | None
    colors_nonfinite: bool = False  # the file's colours had NaN/inf (trimesh casts them to 0)
    sources: tuple = ()  # (path, mtime_ns, size) of each side file read, for cache checks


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


def _file_colors(
    mesh: trimesh.Trimesh, path: Path, side: SideFiles
) -> tuple[np.ndarray | None, np.ndarray | None]:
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
        elif ext == ".obj" and _mtl_files(side):
            d = getattr(mat, "diffuse", None)
            if d is not None:
                color = np.asarray(d[:3], np.float32) / 255.0
            has_texture = any(b"map_kd" in data.lower() for data in _mtl_files(side))
        if has_texture:
            warn(f"{path}: textures are not drawn (the material colour is used)")
        if color is not None:
            return None, np.broadcast_to(color, (len(mesh.faces), 3)).copy()
    return None, None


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
            data = element.get("data") if isinstance(element, dict) else None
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


def _mtl_files(side: SideFiles) -> list[bytes]:
    """The OBJ's material files, as trimesh read them through the resolver (bounded)."""
    return [data for name, data in side.read.items() if name.lower().endswith(".mtl")]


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


def _trimesh_load(path: Path, side: SideFiles):
    """trimesh's mesh, unprocessed. Not force="mesh": that drops the file's node normals
    and the nodes of a PLY without faces; scenes (several bodies, glTF) are concatenated.
    Every side file is read through `side` (sidefiles.py)."""
    import trimesh

    with _quiet_trimesh():
        try:
            loaded = trimesh.load(str(path), process=False, resolver=side)
        except (UnicodeDecodeError, ModuleNotFoundError) as e:
            if isinstance(e, ModuleNotFoundError) and e.name != "charset_normalizer":
                raise
            # A comment or name in another encoding (Latin-1, say): text formats hold such
            # bytes only there, so they become "?" and the numbers are read as written.
            loaded = trimesh.load(
                _ascii_text(path), file_type=path.suffix.lower()[1:], process=False, resolver=side
            )
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
        if not parts:
            return None
        loaded = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts)
    return loaded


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
    from viewer.geometry.sidefiles import SideFiles

    ext = path.suffix.lower()
    side = SideFiles(path, side_files)
    try:
        mesh = _trimesh_load(path, side)
    except MemoryError:
        raise MeshError(f"{path}: too large to load into memory; decimate it first") from None
    except OSError as e:  # unreadable after all (permissions changed, I/O error)
        raise MeshError(
            f"{path}: cannot read the file ({e.strerror or e}); check that it is readable"
        ) from None
    except Exception as e:  # noqa: BLE001 (trimesh raises many kinds for malformed files)
        if side.refused and ext in (".gltf", ".glb"):  # its buffers hold the geometry
            raise MeshError(
                f"{describe(path)}: needs side files that were not read: {side.summary()}; "
                "keep them in the mesh file's folder, or allow theirs with --side-files DIR"
            ) from None
        if ext == ".obj":
            # trimesh gives up on a whole OBJ for one face with a bad index; we repair.
            return _read_obj_plain(path)
        strips = _strip_mesh(path) if ext == ".ply" else None
        if strips is not None and strips.nodes is not None:
            return strips  # trimesh cannot size a binary `tristrips` element
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MeshError(
            f"{path}: cannot parse the file ({msg}); check that it is a complete, "
            f"valid {ext.lstrip('.').upper()} file (re-export it)"
        ) from None
    nodes = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if nodes.ndim != 2 or (nodes.size and nodes.shape[1] != 3):
        raise MeshError(
            f"{path}: nodes are not 3D points (shape {nodes.shape}); check the file is a valid mesh"
        )
    nodes = nodes.reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3), np.int64)))
    if faces.ndim != 2 or (faces.size and faces.shape[1] != 3):
        raise MeshError(
            f"{path}: the faces could not be read (shape {faces.shape}): truncated "
            "or malformed file; re-export it"
        )
    faces = faces.astype(np.int64, copy=False).reshape(-1, 3)
    if len(faces) == 0 and ext == ".ply":
        strips = _strip_mesh(path, nodes)
        if strips is not None:
            return strips
    if mesh is None or not hasattr(mesh, "faces"):
        raise MeshError(
            f"{path}: holds no cells (faces), only points or lines; nothing to "
            "draw (export it with faces)"
        )
    if side.refused:
        warn(f"{describe(path)}: side files not read: {side.summary()}")
    node_colors, cell_colors = _file_colors(mesh, path, side)
    bad_colors = (node_colors is not None or cell_colors is not None) and _raw_colors_nonfinite(
        mesh, path
    )
    file_normals = None
    try:
        # The cache's own dict: `in mesh._cache` first re-hashes every array (0.1 s at 1M cells).
        if "vertex_normals" in mesh._cache.cache:
            file_normals = np.asarray(mesh.vertex_normals, np.float64).reshape(-1, 3)
            if len(file_normals) != len(nodes):
                file_normals = None
    except Exception:  # noqa: BLE001 (trimesh internals vary by version)
        file_normals = None
    return RawMesh(nodes, faces, node_colors, cell_colors, file_normals, bad_colors, side.sources())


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
