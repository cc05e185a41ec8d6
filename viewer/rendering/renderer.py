"""The one draw path: Renderer.draw(loaded scene, frame state, target framebuffer).

The window and the screenshot CLI both call `draw`; nothing here knows which surface it
draws into. The Renderer orchestrates; the jobs are its parts' own: the thread/context
guard (guard.py), the GPU resources (gpumeshes.py: `GpuMeshes`, shared by draws,
overlays and passes), draw items and calls (draws.py), the record of settled frames and
their replay (replay.py) and the overlays (overlays.py). Programs come from the cache
keyed by their defines (plan.py, programs.py).
"""

from __future__ import annotations

import os
import time
import weakref
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from viewer.errors import SceneError, ViewerError
from viewer.geometry.loading import DEFAULT_CACHE_BYTES, GeometryCache, Loaded, load_scene_geometry
from viewer.rendering import lifetime, replay
from viewer.rendering.draws import DrawItem, Draws, begin, units, with_values
from viewer.rendering.figuredraw import bar_for, figures_over, with_room
from viewer.rendering.frame import Frame, resolved_scene
from viewer.rendering.gpumeshes import GpuMeshes
from viewer.rendering.guard import ContextGuard
from viewer.rendering.overlays import overlay_runs, overlays_after
from viewer.rendering.peeling import Peeler
from viewer.rendering.plan import MeshPlan, check_drawable
from viewer.rendering.programs import ProgramCache
from viewer.rendering.replay import (
    MOVES,
    LastFrame,
    Replay,
    Seen,
    Upright,
)
from viewer.rendering.targets import Target, Targets
from viewer.rendering.transparency import transparent_scene
from viewer.scene.spec import Render, Scene

if TYPE_CHECKING:
    import moderngl

    from viewer.rendering import lod
    from viewer.rendering.figures import Figure, ScalarBar
    from viewer.rendering.peeling import Peeled

__all__ = ["DrawItem", "Renderer"]


class Renderer:
    """Keeps a GL context, its program cache and uploaded meshes; renders many frames.

        with Renderer() as r:
            img = r.render("mesh.ply", shading="flat", size=(640, 480))

    Without `ctx` it makes its own headless context (EGL or OSMesa, `backend`) and releases
    it with `release()`; the window passes its own. Programs are compiled once per variant
    (`r.programs.compiled`), meshes uploaded once.

    `freeze_after`: once a mesh has been drawn this many times in a row with the same
    program and the same material and light values, it is drawn with a program that has
    those values compiled in as constants (the camera stays a uniform, so an orbit keeps
    it). llvmpipe folds them, which makes fragment-bound Phong frames 1.3-1.5x faster;
    one draw (a screenshot) never pays the extra compile. 0 turns it off.

    `cache_bytes` (default 512 MiB) bounds each of its two mesh caches, least recently used
    first out: the loaded geometries (host memory, `geometry_cache`) and the uploaded GPU
    buffers. What the frame being drawn uses is never evicted; a file rewritten on disk
    replaces its entry. `release()` empties both.

    `frame_budget_ms` (default 0: off), for turntables and previews: once a scene's full
    draw has taken longer than this, `render` draws it with the finest proxy whose measured
    (or estimated) draw fits (rendering/lod.py, built once per mesh at the first frame over
    budget); `level` says what the last `render` drew ("full", "proxy 20k"). A still picture
    that must be exact leaves it off.

    The same Scene object again (a loop's next frame, or with only `eye`, `target`, `up`
    moved where its lights are fixed in the world: an orbit) replays the last render()'s
    settled draw calls, without the set-up that found them (`_replay`).

    Threads: a Renderer may pass from thread to thread in turn (`render` makes the context
    current in the calling thread and hands it back when it returns); used from two threads
    at once it raises `ViewerError` ("Renderer is in use by another thread").
    """

    def __init__(
        self,
        ctx: moderngl.Context | None = None,
        backend: str = "auto",
        freeze_after: int = 2,
        cache_bytes: int = DEFAULT_CACHE_BYTES,
        frame_budget_ms: float = 0.0,
    ) -> None:
        owns = ctx is None  # a context we made is ours to release
        self._life = lifetime.Life()  # what the finalizer may release (lifetime.py)
        if ctx is None:
            from viewer.rendering import contexts

            lifetime.retry_orphans()
            ctx = contexts.create(backend)
            self._life.ctx = ctx
            lifetime.watch(self, self._life)  # dropped without release(): released then
        self._ctx = ctx
        self.guard = ContextGuard(ctx, owns, self._life)
        self.cache_bytes = int(cache_bytes)
        self.programs = ProgramCache(ctx)
        self.timings: dict[str, float] = {}
        self.geometry_cache = GeometryCache(cache_bytes)
        self.gpu = GpuMeshes(self.guard, cache_bytes, self.timings)
        self.draws = Draws(ctx, self.programs, self.gpu, self.timings, freeze_after)
        # Weakly: the cache must not keep its renderer alive (a dropped one is then freed,
        # and finalized, at once rather than at the next cyclic collection).
        forget = weakref.WeakMethod(self.draws.forget_program)
        self.programs.on_evict = lambda key: (f := forget()) is not None and f(key)
        self.record = replay.Recorder(self.draws)  # frames' set-ups and settled calls
        self.targets = Targets(self.guard)  # the offscreen framebuffer of the last size
        self._last: LastFrame | None = None  # the last render()'s
        # Scenes render() drew lately, by id: the same Scene again skips the checks and load.
        self._seen: dict[int, Seen] = {}
        self._uprights: Upright | None = None
        self._fast: Replay | None = None  # the last render()'s, to draw it again (_replay)
        self.plans: list[MeshPlan] = []
        self.frame_budget_ms = float(frame_budget_ms)
        self.level = "full"  # the level of detail the last render() drew
        # render(): wait for the draw before the read-back, so that timings["draw"] holds
        # the GPU's time (--explain); otherwise the read-back's own wait covers it.
        self.sync_draw = False
        self._lod: dict[tuple[int, ...], lod.Entry] = {}  # geometry ids -> proxies, budget
        # The scalar bar a frame with render.scalar_bar draws (figures.scalar_bar(...)); the
        # figures the last frame drew (None: none asked, nothing compiled or drawn).
        self.legend: ScalarBar | None = None
        self.figure: Figure | None = None
        self._peeler = Peeler(ctx, self.programs)  # transparency's float targets, when used
        self.peeled: Peeled | None = None  # what the last frame peeled (None: nothing)

    # ------------------------------------------------------------------ threads, context

    @property
    def freeze_after(self) -> int:
        """Draws in a row after which an item's values are compiled in (0: never)."""
        return self.draws.freeze_after

    @freeze_after.setter
    def freeze_after(self, n: int) -> None:
        self.draws.freeze_after = n

    @property
    def uploaded(self) -> dict[str, int]:
        """Bytes per uploaded buffer name, the most recent ones (`--explain`)."""
        return self.gpu.uploaded

    @property
    def ctx(self) -> moderngl.Context:
        """The GL context, current in the calling thread (made so if it was not)."""
        self.guard.bind()
        return self._ctx

    def using(self, hand_back: bool = False) -> AbstractContextManager[None]:
        """A use of this renderer by one thread, its context current (ViewerError if another
        thread uses it); `hand_back`: release the context from this thread at the end."""
        return self.guard.using(hand_back)

    def release_thread(self) -> None:
        """Hand the context back from this thread (render() does so when it returns)."""
        with self.guard.using(hand_back=True):
            pass

    def begin(self, fbo: moderngl.Framebuffer, r: Render, clear: bool = True) -> None:
        """Bind `fbo` with the depth test and culling of the scene's render settings `r`
        (cleared to its background unless `clear` is False), as every draw does."""
        begin(self._ctx, fbo, r, clear)

    def make_current(self) -> None:
        """Several renderers may live in one process: draw into this one's context."""
        self.guard.make_current()

    # ------------------------------------------------------------------ scene level

    def load(self, scene: Scene) -> Loaded:
        return load_scene_geometry(scene, self.geometry_cache, self.timings)

    def check_samples(self, samples: int) -> None:
        self.targets.check_samples(samples)

    def target(self, width: int, height: int, samples: int) -> Target:
        """The offscreen target of this size and sample count (the one kept: targets.py)."""
        return self.targets.get(width, height, samples)

    def check_scene(self, scene: Scene, samples_flag: bool = False) -> None:
        """What only the context can say: is the MSAA count supported?"""
        try:
            self.check_samples(scene.render.samples)
        except SceneError as e:
            if samples_flag:
                raise SceneError(str(e).replace("render.samples:", "--samples:", 1)) from None
            with replay.naming(scene):
                raise

    def render(
        self,
        scene: Scene | str | Path | None = None,
        shading: str | None = None,
        frame: Frame | None = None,
        **overrides: Any,
    ) -> np.ndarray:
        """Scene, scene file, mesh file, a mesh in memory (trimesh object, (vertices, faces),
        viewer.Mesh, or a list of meshes) or None (the default scene) -> (H, W, 3) uint8, row
        0 at the top; (H, W, 4) when the background is "none". Keywords override the scene as
        the CLI's flags do (`size=(w, h)`, `samples`, `eye`, `view`, ...), and set every mesh's
        material (`color`, `kd`, ...), the lights and the ambient intensity
        (scene.overrides.keyword_overrides). `last_scene` is the scene just drawn."""
        fast = self._fast
        if fast is not None and fast.scene is scene and frame is None and shading is None:
            img = self._replay(fast, overrides)
            if img is not None:
                return img
        self._fast = None
        # A Scene as it is, or with only its camera moved (an orbit, a turntable): the Scene
        # itself is checked and loaded (once: later frames find it in _seen), and the new
        # eye framed as keyword_overrides' scene would be, without making that scene.
        plain = isinstance(scene, Scene) and shading is None
        plain = plain and (not overrides or (frame is None and overrides.keys() <= MOVES))
        seen, moves = None, overrides if plain else {}
        if plain and isinstance(scene, Scene):
            s = scene
            seen = self._seen.get(id(scene))
            if seen is not None and (seen.scene is not scene or replay.changed(seen)):
                seen = None  # another Scene at a freed one's id, or its files changed
        else:
            s = replay.scene_of(scene, shading, overrides)
        with self.guard.using(hand_back=True):
            if self.guard.released:
                raise ViewerError("Renderer: used after release(); make a new one")
            if not self.guard.owns:
                self.make_current()  # a shared context: another renderer may have drawn
            if seen is None:
                seen = self._prepare(s, samples_flag="samples" in overrides)
            loaded = seen.loaded
            fits = frame is None and not moves  # drawn with its own fitted frame
            if moves:
                frame = self._moved_frame(seen, moves)
            elif frame is None:
                fitted = seen.fitted
                if fitted is None:  # fitted once per scene, when first drawn without one
                    fitted = replay.fitted_frame(seen)
                    seen = seen._replace(fitted=fitted)
                frame = fitted
            r = s.render  # (a target of another size may have replaced this one's since)
            target = self.target(r.width, r.height, r.samples if r.samples > 1 else 0)
            frame = with_room(s, frame, (r.width, r.height), bar_for(loaded, self.legend))
            self._seen, self._uprights = replay.remember(self._seen, seen, self._uprights)
            # Set first: the previous frame's scene is then let go before the draw trims
            # the GPU buffers of geometries that are gone.
            self._last = LastFrame(loaded, frame, target)
            drawn, key, budget = self._budgeted(loaded)
            img = self._draw_and_read(drawn, frame, target, key, budget)
            if plain and budget is None and (fits or moves):
                self._fast = self._replayable(seen, fits)
            return img

    def _moved_frame(self, seen: Seen, moves: dict[str, Any]) -> Frame:
        """The frame of a scene drawn before with only its camera moved (CAMERA_MOVES)."""
        frame, self._uprights = replay.moved_frame(seen, moves, self._uprights)
        return frame

    def _replayable(self, seen: Seen, fits: bool) -> Replay | None:
        """What `_replay` needs to draw this scene again (replay.Recorder.replayable)."""
        last = self._last
        if last is None or self.sync_draw or not self.guard.owns or self.peeled is not None:
            return None
        return self.record.replayable(seen, last, fits, self.plans)

    def _replay(self, f: Replay, moves: dict[str, Any]) -> np.ndarray | None:
        """render() of the Scene the last render() drew, as it was or with only its camera
        moved: the settled draw calls again, without the set-up that found them (steady
        frames and orbits at small sizes spent a tenth of their time in it). None where the
        record no longer holds (files changed, a target or buffer remade, a budget set):
        render() then takes its full path, which makes a new record."""
        base = f.base
        if moves:
            if base is None or not moves.keys() <= MOVES:
                return None
        elif f.last is None:
            return None
        if self.frame_budget_ms > 0 or self.sync_draw or replay.changed(f.seen):
            return None
        loaded = f.seen.loaded
        self.guard.enter()
        try:
            calls = self.draws.valid(f.calls)
            t = f.target  # still the one render() would take for this size?
            if calls is None or self.targets.held.get((*t.size, t.samples)) is not t:
                return None
            if moves and base is not None:
                frame = self._moved_frame(f.seen, moves)
                _, per_item = self.draws.view_values(loaded, frame, f.items, base)
                calls = with_values(calls, per_item)
                self._last = LastFrame(loaded, frame, f.target)
            else:
                self._last = f.last
            self.plans, self.level = f.plans, "full"
            t0 = time.perf_counter()
            begin(self._ctx, f.target.fbo, loaded.scene.render)
            self.draws.run(calls)
            self.gpu.trim(loaded)
            t1 = time.perf_counter()
            img = f.target.read(alpha=f.alpha)
            timings = self.timings
            timings["draw"] = timings.get("draw", 0.0) + t1 - t0
            timings["read-back"] = timings.get("read-back", 0.0) + time.perf_counter() - t1
            return img
        finally:
            self.guard.leave(hand_back=True)

    def _prepare(self, s: Scene, samples_flag: bool) -> Seen:
        """A scene not drawn as it is: checked and loaded, or its meshes taken from a
        recent render() of the same meshes whose files are unchanged."""
        stamps = replay.stamps(s)
        with replay.naming(s):
            self.check_scene(s, samples_flag=samples_flag)
            seen = replay.reuse(self._seen, s, stamps)
            if seen is None:
                replay.check_meshes(s)
                loaded = self.load(s)
                check_drawable(loaded.geometries)
                seen = Seen(s, stamps, loaded, None)
        return seen

    def _draw_and_read(
        self,
        drawn: Loaded,
        frame: Frame,
        target: Target,
        key: tuple[int, int],
        budget: lod.Budget | None,
    ) -> np.ndarray:
        t_draw = time.perf_counter()
        # No ctx.finish() before the read-back unless the draw is timed on its own (a
        # budget, --explain): glReadPixels waits for the draw anyway, and a finish first
        # costs llvmpipe a second sync (0.5 ms a frame at 800x600).
        self._draw(drawn, frame, target.fbo, finish=budget is not None or self.sync_draw)
        self.gpu.trim(drawn)
        if budget is not None:
            budget.measured(key, (time.perf_counter() - t_draw) * 1000.0)
        t0 = time.perf_counter()
        img = target.read(alpha=drawn.scene.render.background is None)
        spent = time.perf_counter() - t0
        self.timings["read-back"] = self.timings.get("read-back", 0.0) + spent
        return img

    @property
    def last_scene(self) -> Scene | None:
        """The scene of the last `render()` with its fitted camera and lights made explicit
        (it re-renders to the same pixels and round-trips through TOML), or None."""
        if self._last is None:
            return None
        return resolved_scene(self._last.loaded.scene, self._last.frame)

    @property
    def last_frame(self) -> LastFrame | None:
        """(loaded scene, frame, target) of the last `render()`: what extra passes (depth,
        normals, mask) redraw, in the same context."""
        return self._last

    def _budgeted(self, loaded: Loaded) -> tuple[Loaded, tuple[int, int], lod.Budget | None]:
        """`frame_budget_ms`: the scene in full until a full draw is over budget, then the
        finest proxy level that fits (lod.budgeted)."""
        self.level = "full"
        if self.frame_budget_ms <= 0:
            return loaded, (0, 0), None  # (no budget: the key is not used)
        from viewer.rendering import lod

        drawn, key, budget, self.level = lod.budgeted(self._lod, loaded, self.frame_budget_ms)
        return drawn, key, budget

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    # ------------------------------------------------------------------ the draw path

    def items(self, loaded: Loaded, frame: Frame) -> list[DrawItem]:
        """What one frame draws: each part of each mesh, with the material it is drawn with
        (rendering/materials.py) and its program plan."""
        return self.draws.items(loaded, frame)

    def draw(
        self,
        loaded: Loaded,
        frame: Frame,
        fbo: moderngl.Framebuffer,
        cells: tuple[int, int] | None = None,
    ) -> None:
        """Draw the frame into `fbo` (any framebuffer: offscreen target or window).

        `cells=(lo, hi)`: only that range of the frame's draw units (`draw_units`: cells,
        points, segments, in draw order over its items), so that a slow frame can be drawn
        in pieces with input handled between them (the window's full frame). The first
        piece clears, the last draws the overlays; the pieces drawn in turn give the
        pixels of one whole draw: the same cells in the same order, the same programs."""
        self.guard.enter()  # (not using()'s generator: the window's every frame)
        try:
            self._draw(loaded, frame, fbo, cells)
            self.gpu.trim(loaded)  # under the guard: another thread may be next
        finally:
            self.guard.leave()

    def draw_units(self, loaded: Loaded, frame: Frame) -> int:
        """How many units `draw(loaded, frame, ...)` draws: cells, points and segments, then
        the overlays' lines (wireframe edges, node normals), in that order."""
        with self.guard.using():
            geos = loaded.geometries
            items = sum(units(geos[i.mesh], i.part) for i in self.items(loaded, frame))
            r = loaded.scene.render
            lines = overlay_runs(self.gpu, loaded, r.wireframe, r.node_normals)
        return items + sum(run.lines for run in lines)

    def _draw(
        self,
        loaded: Loaded,
        frame: Frame,
        fbo: moderngl.Framebuffer,
        cells: tuple[int, int] | None = None,
        finish: bool = True,
    ) -> None:
        t_start = time.perf_counter()
        timings, draws = self.timings, self.draws
        setup = ("compile", "upload", "normals")  # timed on their own, not as drawing
        before = sum(timings.get(k, 0.0) for k in setup)
        r = loaded.scene.render
        bar = bar_for(loaded, self.legend)  # the scalar bar: set by code, or the field's
        frame = with_room(loaded.scene, frame, fbo.size, bar)
        begin(self._ctx, fbo, r, clear=cells is None or cells[0] <= 0)  # a later piece: over
        self.peeled, memo, figured = None, None, True
        if transparent_scene(loaded, frame):  # peeled whole, in the first piece (peeling.py)
            if figured := cells is None or cells[0] <= 0:  # a later piece: nothing more
                self.peeled, self.plans = self._peeler.frame(self, loaded, frame, fbo)
        else:
            memo, calls = self.record.calls(loaded, frame, cells)
            self.plans = [item.plan for item in memo.items]
            draws.run(calls)
        if memo is not None:  # wireframe, normals (peeling draws its own)
            overlays_after(self._ctx, self.programs, self.gpu, loaded, memo, cells)
        if figured:  # axes, bounds, title, labels, scalar bar (or None), over the whole frame
            pieces, items = (cells, memo.items) if memo is not None else (None, [])
            self.figure = figures_over(
                self._ctx, self.programs, self.gpu, loaded, frame, fbo, pieces, items, bar
            )
        if finish:  # GL is asynchronous: drawing is done when the driver says so
            self._ctx.finish()
        spent = sum(timings.get(k, 0.0) for k in setup) - before
        timings["draw"] = timings.get("draw", 0.0) + time.perf_counter() - t_start - spent

    # ------------------------------------------------------------------ uploads

    @property
    def gpu_bytes(self) -> int:
        """Bytes of the GPU buffers uploaded and kept (bounded by `cache_bytes`)."""
        return self.gpu.nbytes

    def forget_unused(self, loaded: Loaded) -> None:
        """After a reload: free the buffers and cached geometry `loaded` no longer uses."""
        self._fast = None
        self.gpu.forget_unused(loaded)
        self.geometry_cache.retain(loaded.geometries)

    def _forget_frames(self) -> None:
        self._last, self._seen, self.draws.looks = None, {}, None
        self._uprights = self._fast = None
        self.record.forget()

    def release_uploads(self) -> None:
        """Free the GPU buffers and targets; keep the context and its compiled programs."""
        if self.guard.released:
            return
        with self.guard.using():
            self.gpu.release()
            self.targets.release()
            self._peeler.release()
            self._forget_frames()

    def release(self) -> None:
        """Free the uploads, targets and caches, and the context too if this renderer made
        it. What it uploaded is released; so are the programs of a context it made."""
        if self.guard.released:
            return
        if self._life.pid != os.getpid():  # a forked child's copy: the parent's to release
            self.guard.released = self._life.released = True
            return
        with self.guard.using():
            self.release_uploads()
            self.geometry_cache.clear()
            self.plans = []
            self.draws.streaks.clear()
            self._lod.clear()
            self.uploaded.clear()
            self.guard.release_context()
