"""A scene's meshes loaded in world space (`Loaded`), through a bounded cache of built
geometries (`GeometryCache`, keyed by each file's stamp): what the renderer, the window's
loader thread and the checking tools all start from. No GL, no camera.
"""

from __future__ import annotations

import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from viewer import files
from viewer.geometry.mesh import Geometry, load_geometry
from viewer.scene.spec import MeshSpec, Scene


@dataclass
class Loaded:
    """A scene's meshes in world space, with the scene origin for camera-relative upload."""

    scene: Scene
    geometries: list[Geometry]
    centre: np.ndarray
    radius: float
    origin: np.ndarray
    keys: list[tuple | None]  # per mesh its file's key; None for a geometry given in memory
    # The scene's axis-aligned bounds (lo, hi), float64 world space: framing fits these.
    bounds: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def extent(self) -> float:
        return 2.0 * self.radius

    @property
    def points(self) -> list[np.ndarray]:
        """The meshes' nodes (float64 world): the default framing fits their projection."""
        return [g.nodes for g in self.geometries]


DEFAULT_CACHE_BYTES = 512 * 2**20  # Renderer(cache_bytes=...): host geometry, and GPU buffers


def geometry_bytes(geo: Geometry) -> int:
    """The bytes of a geometry's arrays, the normals it has computed so far and its crease
    split (Geometry.with_node_normals) included."""
    own = sum(v.nbytes for v in vars(geo).values() if isinstance(v, np.ndarray))
    split = geo.drawn()
    return own if split is geo else own + geometry_bytes(split)


class GeometryCache:
    """Loaded geometries by file key, least recently used first out, bounded by bytes.

    A key is (resolved path, (mtime_ns, size), ...): a file rewritten on disk (same path, new
    stamp) replaces its entries instead of adding one. The entry just stored is never
    evicted, so a mesh larger than the bound still loads (and goes at the next store).
    Thread-safe: the window's loader thread stores while the event loop reads.
    """

    def __init__(self, max_bytes: int = DEFAULT_CACHE_BYTES) -> None:
        if max_bytes < 0:
            raise ValueError(f"cache_bytes must be >= 0, got {max_bytes}")
        self.max_bytes = int(max_bytes)
        self._entries: OrderedDict[tuple, Geometry] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple, default: Geometry | None = None) -> Geometry | None:
        with self._lock:
            geo = self._entries.get(key)
            if geo is None:
                return default
            self._entries.move_to_end(key)
            return geo

    def __setitem__(self, key: tuple, geo: Geometry) -> None:
        with self._lock:
            stale = [
                k
                for k in self._entries
                if (k[0] == key[0] and k[1] != key[1])
                or (
                    len(k) > 2 and isinstance(k[2], _Same) and k[2].dead
                )  # an in-memory mesh let go of
            ]
            for k in stale:  # the same file, rewritten since: its old geometry is gone
                del self._entries[k]
            self._entries[key] = geo
            self._entries.move_to_end(key)
            self._evict()

    def __getitem__(self, key: tuple) -> Geometry:
        geo = self.get(key)
        if geo is None:
            raise KeyError(key)
        return geo

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def __iter__(self) -> Iterator[tuple]:
        with self._lock:
            return iter(list(self._entries))

    def values(self) -> list[Geometry]:
        with self._lock:
            return list(self._entries.values())

    @property
    def bytes(self) -> int:
        with self._lock:
            return sum(geometry_bytes(g) for g in self._entries.values())

    def _evict(self) -> None:
        total = sum(geometry_bytes(g) for g in self._entries.values())
        while total > self.max_bytes and len(self._entries) > 1:
            _, old = self._entries.popitem(last=False)
            total -= geometry_bytes(old)

    def retain(self, keep: Iterable[Geometry]) -> None:
        """Keep only the entries whose geometry is one of `keep` (after a reload)."""
        ids = {id(g) for g in keep}
        with self._lock:
            for k in [k for k, g in self._entries.items() if id(g) not in ids]:
                del self._entries[k]

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()


class _Same:
    """An object compared and hashed by identity (trimesh hashes a mesh's whole contents),
    held weakly: a cache entry never keeps the caller's mesh alive (a kept Renderer used to
    hold every in-memory input, 23 MB a render of a 1M-node array, while it counted only the
    built geometry). Once the object is gone the key equals nothing (a new object at its id
    is another key) and the cache drops it at its next store. An object that cannot be
    referenced weakly is held, as before."""

    __slots__ = ("_ref", "_id")

    def __init__(self, obj: object) -> None:
        self._id = id(obj)
        self._ref: Callable[[], object | None]
        try:
            self._ref = weakref.ref(obj)
        except TypeError:

            def held() -> object:
                return obj

            self._ref = held

    @property
    def obj(self) -> object | None:
        return self._ref()

    @property
    def dead(self) -> bool:
        return self._ref() is None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, _Same):
            return False
        a = self._ref()
        return a is not None and a is other._ref()

    def __hash__(self) -> int:
        return self._id


def _file_key(spec: MeshSpec) -> tuple:
    if spec.data is not None:  # in memory: the object itself (a Mesh never changes)
        return (
            ("memory", id(spec.data)),
            None,
            _Same(spec.data),  # held: its id is not reused while the entry lives
            spec.transform,
            spec.normals,
            spec.crease_angle if spec.normals == "auto" else None,
            spec.material.file_colors,
            spec.scalars,
        )
    p = Path(spec.path)
    s = files.stamp(p)
    return (
        str(p.resolve()),
        (s.mtime_ns, s.size) if s.exists else None,
        spec.transform,
        spec.normals,
        spec.crease_angle if spec.normals == "auto" else None,
        spec.material.file_colors,
        spec.side_files,
        spec.scalars,
    )


def side_files_changed(geo: Geometry) -> bool:
    if not geo.sources:
        return False  # none read (and sidefiles.py imports trimesh: 0.2 s cold)
    from viewer.geometry.sidefiles import stamp

    return any(stamp(Path(path)) != (path, mtime, size) for path, mtime, size in geo.sources)


def _memory_geometry(spec: MeshSpec) -> Geometry:
    """A mesh given in memory, built (and refused) by the same code as a file's."""
    from viewer.geometry.memory import raw_from_data
    from viewer.geometry.mesh import build

    name = str(spec.path)
    m = None if spec.transform.is_identity else spec.transform.matrix()
    return build(
        raw_from_data(spec.data, name),
        Path(name),
        m,
        use_file_colors=spec.material.file_colors,
        normals=spec.normals,
        crease_angle=spec.crease_angle,
        scalars=spec.scalars,
    )


def load_scene_geometry(
    scene: Scene, cache: GeometryCache | dict | None = None, timings: dict | None = None
) -> Loaded:
    """Load (or reuse) each mesh of the scene in world space."""
    t0 = time.perf_counter()
    geos: list[Geometry] = []
    keys: list[tuple | None] = []
    for spec in scene.meshes:
        key = _file_key(spec)
        geo = cache.get(key) if cache is not None else None
        if geo is not None and side_files_changed(geo):
            geo = None  # its MTL, texture or buffer was rewritten: load again (and replace)
        if geo is None and spec.data is not None:
            geo = _memory_geometry(spec)
            if cache is not None:
                cache[key] = geo
        if geo is None:
            m = None if spec.transform.is_identity else spec.transform.matrix()
            geo = load_geometry(
                spec.path,
                m,
                use_file_colors=spec.material.file_colors,
                normals=spec.normals,
                crease_angle=spec.crease_angle,
                side_files=spec.side_files,
                scalars=spec.scalars,
            )
            if cache is not None:
                cache[key] = geo
        geos.append(geo)
        keys.append(key)
    if len(geos) == 1:  # the general case below, without a second pass over the nodes
        lo, hi = geos[0].bounds
        centre, radius = geos[0].bounding_sphere()
    else:
        bounds = [g.bounds for g in geos]
        lo = np.min([b[0] for b in bounds], axis=0)
        hi = np.max([b[1] for b in bounds], axis=0)
        centre = (lo + hi) * 0.5
        radius = 0.0
        for g in geos:
            c, r = g.bounding_sphere()
            radius = max(radius, float(np.linalg.norm(c - centre)) + r)
    if timings is not None:
        timings["load"] = timings.get("load", 0.0) + time.perf_counter() - t0
    return Loaded(scene, geos, centre, radius if radius > 0 else 1.0, centre.copy(), keys, (lo, hi))
