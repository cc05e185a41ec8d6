"""`viewer show`'s loads: the head start before the window exists, and a thread per load
that posts what it has made as typed results, the coarse picture first.

A load parses the scene (if it is a reload), reads the meshes through the renderer's
geometry cache, builds the levels of detail of rendering/lod.py coarsest first, and computes
node normals off the event loop (G and P need them). Each step is posted as soon as it is
done (`Preview`, `Full` or `Failed`, `Proxy` for each level, `Built`) and the window's loop
takes them between events (`Loader.take`); the GL part, uploading, happens on the next draw.
Each result names its load (`gen`), so a result of a load that a newer one replaced is known.
The loader stamps each file before it reads it; the reload watch compares later stamps with
those (viewer/surfaces/reload.py).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from viewer.surfaces.reload import Stamps, stamps

if TYPE_CHECKING:
    from viewer.geometry.loading import GeometryCache, Loaded
    from viewer.rendering.lod import Level
    from viewer.scene.spec import Scene


class Coarse(NamedTuple):
    """A load's first part, before the first picture."""

    loaded: Loaded
    levels: Iterator[Level]  # the proxy levels still to build, finer each
    coarse: Level | None  # the coarsest level, its node normals computed (None: no proxies)


class Head(NamedTuple):
    """What the head start read: `Coarse` and the mesh stamps taken before the read."""

    stamps: Stamps
    loaded: Loaded
    levels: Iterator[Level]
    coarse: Level | None


@dataclass(frozen=True)
class Preview:
    """The coarse proxy of the first load: a picture before the full mesh is ready."""

    gen: int
    scene: Scene
    level: Level


@dataclass(frozen=True)
class Full:
    """The load's full meshes, read and prepared; `before`: the stamps of `paths` (the
    scene file, then the meshes) taken before they were read."""

    gen: int
    scene: Scene
    loaded: Loaded
    paths: list[Path]
    before: Stamps


@dataclass(frozen=True)
class Failed:
    """The load failed (a ViewerError, or a file a reader chokes on); `paths` and `before`
    as the last load left them, so the watch waits for the next change."""

    gen: int
    error: Exception
    paths: list[Path]
    before: Stamps


@dataclass(frozen=True)
class Proxy:
    """One more level of detail of the load's mesh, built."""

    gen: int
    level: Level


@dataclass(frozen=True)
class Built:
    """The load has built all its levels."""

    gen: int


LoadResult = Preview | Full | Failed | Proxy | Built


def prepare(loaded: Loaded) -> None:
    """Node normals in the loader thread, off the event loop (G and P need them)."""
    for g in loaded.geometries:
        g.with_node_normals()  # made once, kept by `g`: the draws find it


def load_coarse(scene: Scene, cache: GeometryCache) -> Coarse:
    """Read the scene's meshes and build its coarsest level of detail (with a frame budget)."""
    from viewer.geometry.loading import load_scene_geometry
    from viewer.rendering import lod

    loaded = load_scene_geometry(scene, cache)
    levels = lod.levels(loaded) if scene.render.frame_budget_ms > 0 else iter(())
    coarse = next(levels, None)  # the first picture of a large file
    if coarse is not None:
        prepare(coarse.loaded)
    return Coarse(loaded, levels, coarse)


class HeadStart:
    """The first load, started before the window exists: glfw's start and the window's
    context (about 0.2 s) overlap the read and the coarse proxy, so the first picture comes
    that much sooner. The loader thread takes up where it ends (`take`)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._out: Head | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="viewer-head")
        self._thread.start()

    def _run(self) -> None:
        from viewer.geometry.loading import GeometryCache

        try:
            before = stamps([Path(m.path) for m in self.scene.meshes])  # before the read
            self._out = Head(before, *load_coarse(self.scene, GeometryCache()))
        except BaseException as e:  # noqa: BLE001 (raised again in the loader, as its own)
            self._error = e

    def take(self) -> Head:
        """What the head start read; its error is raised here."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._out is not None
        return self._out


@dataclass(frozen=True)
class Request:
    """One load: what to read, and what the last load watched.

    `scene`: the scene to load (None: read it from disk again with `read_scene`, a reload);
    `old`: the paths the watch holds now (the scene file first, then the meshes);
    `n_toml`: how many of them are the scene file (0 or 1); `toml_before`: the scene file's
    stamp taken before `scene` was read from it; `head`: the head start of this scene."""

    scene: Scene | None
    old: list[Path]
    n_toml: int
    toml_before: Stamps | None = None
    head: HeadStart | None = None
    first: bool = False  # nothing on screen yet: post the coarse level as a preview


class Loader:
    """One thread per load, each posting its results; `wake` is called after each post
    (glfw.post_empty_event: the loop's wait returns)."""

    def __init__(
        self,
        cache: GeometryCache,
        read_scene: Callable[[], Scene],
        watched: Callable[[Scene], list[Path]],
        wake: Callable[[], None],
    ) -> None:
        self.cache, self.read_scene, self.watched, self.wake = cache, read_scene, watched, wake
        self.gen = 0  # loads started; a result names the load it came from
        self.job: threading.Thread | None = None
        self._results: list[LoadResult] = []  # what the threads posted, oldest first
        self._lock = threading.Lock()

    def start(self, req: Request) -> int:
        """Parse and load in a thread (numpy and trimesh release the GIL); the load's gen."""
        self.gen += 1
        gen = self.gen
        self.job = threading.Thread(
            target=self._job, args=(gen, req), daemon=True, name="viewer-load"
        )
        self.job.start()
        return gen

    def take(self) -> list[LoadResult]:
        """What the threads posted since the last call, oldest first."""
        with self._lock:
            out, self._results = self._results, []
        return out

    def _post(self, result: LoadResult) -> None:
        with self._lock:
            self._results.append(result)
        self.wake()

    def _job(self, gen: int, req: Request) -> None:
        old, n = req.old, req.n_toml
        before_old = stamps(old)
        t_before = req.toml_before if req.toml_before is not None else before_old[:n]
        before = t_before + before_old[n:]
        try:
            s = req.scene if req.scene is not None else self.read_scene()
            paths = self.watched(s)
            if req.head is not None:  # read before the window was made: the same scene
                head = req.head.take()
                loaded, levels, coarse = head.loaded, head.levels, head.coarse
                before = t_before + head.stamps
                for key, geo in zip(loaded.keys, loaded.geometries, strict=True):
                    assert key is not None  # load_scene_geometry keys each mesh by its file
                    self.cache[key] = geo  # a reload of unchanged files finds them
            else:
                if paths != old:  # other meshes now: stamp them before reading them
                    before = t_before + stamps(paths[n:])
                loaded, levels, coarse = load_coarse(s, self.cache)
            if coarse is not None and req.first:
                self._post(Preview(gen, s, coarse))
            prepare(loaded)  # node normals here, off the event loop (G and P need them)
        except Exception as e:  # ViewerError, or a file a loader chokes on
            self._post(Failed(gen, e, old, before))
            return
        self._post(Full(gen, s, loaded, paths, before))
        if coarse is not None:
            self._post(Proxy(gen, coarse))
        for level in levels:  # the finer proxies, each as soon as it is built
            prepare(level.loaded)
            self._post(Proxy(gen, level))
        self._post(Built(gen))
