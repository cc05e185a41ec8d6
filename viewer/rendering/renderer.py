"""The one draw path: Renderer.draw(loaded scene, frame state, target framebuffer).

The window and the screenshot CLI both call `draw`; nothing here knows which surface it
draws into. Geometry is uploaded once per mesh and reused across frames; programs come from
the cache keyed by their defines (see plan.py).
"""

from __future__ import annotations

import os
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from viewer.errors import SceneError, ViewerError
from viewer.geometry.mesh import Geometry, Part
from viewer.rendering import lifetime
from viewer.rendering.camera import world_up
from viewer.rendering.contexts import target_problem
from viewer.rendering.frame import (
    DEFAULT_CACHE_BYTES,
    Frame,
    GeometryCache,
    Loaded,
    load_scene_geometry,
    resolve_frame,
    resolved_scene,
    side_files_changed,
)
from viewer.rendering.materials import part_colored, part_emissive, part_material, part_textured
from viewer.rendering.plan import MeshPlan, check_drawable, marks_plan, mesh_plan
from viewer.rendering.programs import FROZEN_LIMIT, ProgramCache, ProgramKey, value_items
from viewer.rendering.targets import GpuMesh, Target
from viewer.rendering.uniforms import (
    mat_bytes,
    texture_transform_values,
    uniform_values,
    write_uniforms,
)
from viewer.scene.overrides import (
    as_scene,
    check_meshes,
    keyword_overrides,
    moved_camera,
    naming,
)
from viewer.scene.spec import Camera, Material, Scene

if TYPE_CHECKING:
    import moderngl

WIRE_COLOR = (0.05, 0.05, 0.05)
NORMAL_COLOR = (1.0, 0.85, 0.0)
NORMAL_LENGTH = 0.03  # of the scene's bounding radius
UPLOADED_NAMES = 1024  # `Renderer.uploaded` keeps the most recent this many buffer names
MEMO_FRAMES = 4  # frames whose set-up is kept (a draw and a render() of one frame alternate)
IN_USE = "Renderer is in use by another thread; use one Renderer per thread, or take turns"


@dataclass(frozen=True)
class DrawItem:
    """One draw call: part `index` of mesh `mesh`, its material and program plan."""

    mesh: int
    index: int
    part: Part
    material: Material
    plan: MeshPlan


# The keywords of a render() that only moves the camera of a Scene drawn before.
CAMERA_MOVES = ("eye", "target", "up")
_MOVES = frozenset(CAMERA_MOVES)


@dataclass(frozen=True)
class _Replay:
    """The settled draw of the last render() (`Renderer._replayable`): a Scene drawn again
    as it was (`last`: its (loaded, frame, target); None if it was drawn with a moved
    camera) or with its camera moved (`base`: the items' view-free uniform values; None
    where a moved camera changes them)."""

    scene: Scene
    seen: tuple  # its _seen entry: (scene, stamps, loaded, fitted frame)
    target: Target
    calls: list
    items: list
    base: list | None
    plans: list
    alpha: bool
    last: tuple | None


_bound = threading.local()  # .ctx: the moderngl context this module last made current here


def _stamps(scene: Scene) -> tuple:
    """Each mesh file's identity and state (inode, device, mtime, size; None if it cannot
    be read): equal stamps mean the files render() loaded are the files there now."""
    out = []
    for m in scene.meshes:
        if m.data is not None:
            out.append(None)  # in memory: the object is its own key
            continue
        try:
            st = os.stat(m.path)
        except (OSError, ValueError):
            return (False,)  # never equal to a stamp taken: checked again in full
        out.append((st.st_ino, st.st_dev, st.st_mtime_ns, st.st_size))
    return tuple(out)


def _recent(entries: dict, key: object, value: tuple, loaded_of: Callable) -> dict:
    """`entries` with `value` stored last under `key`, keeping only those of the same
    geometries as it (a scene let go of is not held: its GPU buffers go at the next draw),
    at most MEMO_FRAMES, the oldest dropped first."""
    geos = loaded_of(value).geometries
    kept = {}
    for k, v in entries.items():
        g = loaded_of(v).geometries
        if k != key and (
            g is geos or (len(g) == len(geos) and all(a is b for a, b in zip(g, geos, strict=True)))
        ):
            kept[k] = v
    kept[key] = value
    while len(kept) > MEMO_FRAMES:
        del kept[next(iter(kept))]
    return kept


def _units(geo: Geometry, part: Part) -> int:
    """Draw units of one item: its part's cells, or the points or segments of marks."""
    if geo.kind == "points":
        return len(geo.nodes)
    if geo.kind == "lines":
        return 0 if geo.segments is None else len(geo.segments)
    return part.count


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
        self._owns_ctx = ctx is None  # a context we made is ours to release
        self._life = lifetime.Life()  # what the finalizer may release (lifetime.py)
        if ctx is None:
            from viewer.rendering import contexts

            lifetime.retry_orphans()
            ctx = contexts.create(backend)
            self._life.ctx = ctx
            lifetime.watch(self, self._life)  # dropped without release(): released then
        self._ctx = ctx
        self._released = False
        self._guard = threading.Lock()  # held while a thread uses this renderer
        self._user: int | None = None  # that thread's ident
        self._depth = 0  # nested uses by that thread
        if self._owns_ctx:
            _bound.ctx = ctx  # creation made it current here
            self._current_in = threading.get_ident()
            self._hand_back()  # so that any thread may take it first
        self.cache_bytes = int(cache_bytes)
        self.programs = ProgramCache(ctx)
        # Weakly: the cache must not keep its renderer alive (a dropped one is then freed,
        # and finalized, at once rather than at the next cyclic collection).
        forget = weakref.WeakMethod(self._forget_vaos)
        self.programs.on_evict = lambda key: (f := forget()) is not None and f(key)
        self.freeze_after = freeze_after
        # (mesh, part) -> (key, values, draws in a row, frozen key)
        self._streaks: dict[tuple[int, int], tuple] = {}
        self._active: dict[ProgramKey, frozenset[str]] = {}  # names a program keeps
        # Recent frames' set-ups, reused while the same frame is drawn again: (loaded, frame) ids
        # -> (loaded, frame, mvp, items, uniform values[, settled calls, their program keys]).
        # Only frames of the geometries drawn last: a scene let go of is not held here.
        self._memos: dict[tuple[int, int], tuple] = {}
        self._written: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # prog -> values
        self.geometry_cache = GeometryCache(cache_bytes)
        self._gpu: dict[int, GpuMesh] = {}  # in insertion order: least recently drawn first
        self._targets: dict[tuple, Target] = {}
        self.timings: dict[str, float] = {}
        self._last: tuple | None = None  # (loaded, frame, target) of the last render()
        # Scenes render() drew lately: id -> (scene, its files' stamps, loaded, fitted frame);
        # the same Scene again skips the checks and the load.
        self._seen: dict[int, tuple] = {}
        self._looks: tuple | None = None  # the last frame's items and view-free values
        # (items, their calls, settled) of the last whole draw that set its calls up
        self._moved: tuple | None = None
        self._uprights: tuple | None = None  # (scene, loaded, its camera with up concrete)
        self._drawn: tuple | None = None  # (loaded, frame, items, calls) of a settled draw
        self._fast: _Replay | None = None  # the last render()'s, to draw it again (_replay)
        self._n_items = 0  # draw items of the frame being drawn (items())
        self.plans: list[MeshPlan] = []
        self.uploaded: dict[str, int] = {}
        self.frame_budget_ms = float(frame_budget_ms)
        self.level = "full"  # the level of detail the last render() drew
        # render(): wait for the draw before the read-back, so that timings["draw"] holds
        # the GPU's time (--explain); otherwise the read-back's own wait covers it.
        self.sync_draw = False
        self._lod: dict[tuple, tuple] = {}  # geometry ids -> (proxy levels, Budget, geos)
        self._piece_keys: dict[tuple[int, int], ProgramKey] = {}  # a frame's, by item

    # ------------------------------------------------------------------ threads, context

    @property
    def _current_in(self) -> int | None:
        """The thread our own context is current in (kept where the finalizer sees it)."""
        return self._life.current_in

    @_current_in.setter
    def _current_in(self, ident: int | None) -> None:
        self._life.current_in = ident

    @property
    def ctx(self) -> moderngl.Context:
        """The GL context, current in the calling thread (made so if it was not)."""
        self._bind()
        return self._ctx

    def _bind(self) -> None:
        """Make our own context current in this thread, unless it already is. A context
        passed in (the window's) is the caller's to make current (`make_current`)."""
        if not self._owns_ctx or self._released or getattr(_bound, "ctx", None) is self._ctx:
            return
        me = threading.get_ident()
        held = self._current_in
        if held not in (None, me) and held in {t.ident for t in threading.enumerate()}:
            # EGL binds a context to one thread at a time; that thread took it outside
            # render() and has not handed it back (it is idle: the guard is free).
            raise ViewerError(
                "Renderer: its GL context is still current in another thread (used there "
                "outside render()); call release_thread() there first"
            )
        self._ctx.__enter__()  # moderngl makes the context current
        _bound.ctx = self._ctx
        self._current_in = me

    def _hand_back(self) -> None:
        """Release our own context from this thread, so that another thread may take it."""
        if self._owns_ctx and not self._released and self._current_in == threading.get_ident():
            self._ctx.__exit__(None, None, None)
            self._current_in = None
            if getattr(_bound, "ctx", None) is self._ctx:
                _bound.ctx = None

    def release_thread(self) -> None:
        """Hand the context back from this thread (render() does so when it returns)."""
        with self._using(hand_back=True):
            pass

    def _enter(self) -> None:
        """Take the renderer for this thread (nested uses by it count), its context current."""
        if self._life.pid != os.getpid():
            raise ViewerError(
                f"Renderer: made in process {self._life.pid}, used in {os.getpid()} forked "
                "from it; its GL context cannot cross a fork: make the Renderer in the child "
                "process, with the 'spawn' or 'forkserver' start method"
            )
        me = threading.get_ident()
        if self._user != me:
            if not self._guard.acquire(blocking=False):
                raise ViewerError(IN_USE)
            self._user = me
        self._depth += 1
        try:
            self._bind()
        except BaseException:
            self._leave()
            raise

    def _leave(self, hand_back: bool = False) -> None:
        """Undo one `_enter`; the last one lets the renderer go (and the context, if asked)."""
        self._depth -= 1
        if self._depth == 0:
            try:
                if hand_back:
                    self._hand_back()
            finally:
                self._user = None
                self._guard.release()

    @contextmanager
    def _using(self, hand_back: bool = False) -> Iterator[None]:
        """One thread at a time; the context current in it for the duration."""
        self._enter()
        try:
            yield
        finally:
            self._leave(hand_back)

    # ------------------------------------------------------------------ scene level

    def load(self, scene: Scene) -> Loaded:
        return load_scene_geometry(scene, self.geometry_cache, self.timings)

    def check_samples(self, samples: int) -> None:
        mx = int(self._ctx.max_samples)  # read at creation: no need to make it current
        if samples > 1 and (samples > mx or samples & (samples - 1)):
            raise SceneError(
                f"render.samples: {samples} is not supported by this context "
                f"(powers of two up to {mx}; 0 = off)"
            )

    def target(self, width: int, height: int, samples: int) -> Target:
        key = (width, height, samples)
        t = self._targets.get(key)
        if t is None:
            with self._using():
                t = self._new_target(key)
        return t

    def _new_target(self, key: tuple) -> Target:
        width, height, samples = key
        t = self._targets.get(key)
        if t is None:
            self.check_samples(samples)
            problem = target_problem(self.ctx, width, height, samples)
            if problem is not None:
                raise SceneError(f"render: {problem}; use a smaller size or fewer samples")
            # Create before releasing: moderngl rebinds the framebuffer bound before a
            # creation, and rebinding a released one is GL_INVALID_OPERATION.
            try:
                t = Target(self.ctx, width, height, samples)
            except Exception as e:  # noqa: BLE001 (moderngl.Error: the driver's own limit)
                if "framebuffer is not complete" not in str(e):
                    raise
                raise SceneError(
                    f"render: {width}x{height} at {max(samples, 1)} sample(s) is more than "
                    "this OpenGL context can allocate (its framebuffer is incomplete); use a "
                    "smaller size or fewer samples"
                ) from None
            for old in self._targets.values():
                old.release()
            self._targets = {key: t}
        return t

    def make_current(self) -> None:
        """Several renderers may live in one process: draw into this one's context."""
        with self._using():
            if self._released:
                return
            self._ctx.__enter__()  # even if another renderer's context was made current
            _bound.ctx = self._ctx
            if self._owns_ctx:
                self._current_in = threading.get_ident()

    def check_scene(self, scene: Scene, samples_flag: bool = False) -> None:
        """What only the context can say: is the MSAA count supported?"""
        try:
            self.check_samples(scene.render.samples)
        except SceneError as e:
            if samples_flag:
                raise SceneError(str(e).replace("render.samples:", "--samples:", 1)) from None
            with naming(scene):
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
        plain = plain and (not overrides or (frame is None and overrides.keys() <= _MOVES))
        seen, moves = None, overrides if plain else {}
        if plain:
            s = scene
            seen = self._seen.get(id(scene))
            if seen is not None and (seen[0] is not scene or self._changed(seen)):
                seen = None  # another Scene at a freed one's id, or its files changed
        else:
            s = keyword_overrides(as_scene(scene), {**overrides, "shading": shading})
        with self._using(hand_back=True):
            if self._released:
                raise ViewerError("Renderer: used after release(); make a new one")
            if not self._owns_ctx:
                self.make_current()  # a shared context: another renderer may have drawn
            if seen is None:
                seen = self._prepare(s, samples_flag="samples" in overrides)
            loaded, fitted = seen[2:]
            fits = frame is None and not moves  # drawn with its own fitted frame
            if moves:
                frame = self._moved_frame(seen, moves)
            elif frame is None:
                if fitted is None:  # fitted once per scene, when first drawn without a frame
                    with naming(s):
                        fitted = resolve_frame(s, loaded)
                    seen = (*seen[:3], fitted)
                frame = fitted
            r = s.render  # (a target of another size may have replaced this one's since)
            target = self.target(r.width, r.height, r.samples if r.samples > 1 else 0)
            self._remember(seen)
            # Set first: the previous frame's scene is then let go before the draw trims
            # the GPU buffers of geometries that are gone.
            self._last = (loaded, frame, target)
            drawn, key, budget = self._budgeted(loaded)
            img = self._draw_and_read(drawn, frame, target, key, budget)
            if plain and budget is None and (fits or moves):
                self._fast = self._replayable(seen, target, fits)
            return img

    def _moved_frame(self, seen: tuple, moves: dict) -> Frame:
        """The frame of a scene drawn before with only its camera moved (CAMERA_MOVES)."""
        try:  # (naming's `with`, without its generator: an orbit's every frame)
            moved = moved_camera(self._upright(seen), *map(moves.get, CAMERA_MOVES))
            return resolve_frame(seen[0], seen[2], camera=moved)
        except SceneError:
            with naming(seen[0]):
                raise

    def _replayable(self, seen: tuple, target: Target, fits: bool) -> _Replay | None:
        """What `_replay` needs to draw this scene again, if the draw just made settled (its
        programs are the ones later draws choose: `_draw`) and nothing but its cells is
        drawn; for a camera moved, only where the lights stay fixed in the world (the
        default lights follow the eye: their values change with the view)."""
        loaded, frame, _ = self._last
        drew = self._drawn
        r = seen[0].render
        if drew is None or drew[0] is not loaded or drew[1] is not frame or self.sync_draw:
            return None
        if not self._owns_ctx or r.wireframe or r.node_normals:
            return None
        looks = self._looks
        fixed = seen[0].lights is not None and looks is not None and looks[2] is drew[2]
        return _Replay(
            scene=seen[0],
            seen=seen,
            target=target,
            calls=drew[3],
            items=drew[2],
            base=looks[3] if fixed else None,
            plans=self.plans,
            alpha=r.background is None,
            last=self._last if fits else None,
        )

    def _replay(self, f: _Replay, moves: dict) -> np.ndarray | None:
        """render() of the Scene the last render() drew, as it was or with only its camera
        moved: the settled draw calls again, without the set-up that found them (steady
        frames and orbits at small sizes spent a tenth of their time in it). None where the
        record no longer holds (files changed, a target or buffer remade, a budget set):
        render() then takes its full path, which makes a new record."""
        if moves:
            if f.base is None or not moves.keys() <= _MOVES:
                return None
        elif f.last is None:
            return None
        if self.frame_budget_ms > 0 or self.sync_draw or self._changed(f.seen):
            return None
        loaded = f.seen[2]
        self._enter()
        try:
            calls = self._valid_calls(f.calls)
            t = f.target  # still the one render() would take for this size?
            if calls is None or self._targets.get((*t.size, t.samples)) is not t:
                return None
            if moves:
                frame = self._moved_frame(f.seen, moves)
                per_item = self._view_values(loaded, frame, f.items, f.base)[1]
                calls = [(*c[:3], v, *c[4:]) for c, v in zip(calls, per_item, strict=True)]
                self._last = (loaded, frame, f.target)
            else:
                self._last = f.last
            self.plans, self.level = f.plans, "full"
            t0 = time.perf_counter()
            self._begin(f.target.fbo, loaded.scene.render)
            self._run_calls(calls)
            self._trim_gpu(loaded)
            t1 = time.perf_counter()
            img = f.target.read(alpha=f.alpha)
            timings = self.timings
            timings["draw"] = timings.get("draw", 0.0) + t1 - t0
            timings["read-back"] = timings.get("read-back", 0.0) + time.perf_counter() - t1
            return img
        finally:
            self._leave(hand_back=True)

    def _upright(self, seen: tuple) -> Camera:
        """The camera of a scene drawn before with its up made concrete (world_up), kept
        for the scene: a new eye or target leaves the up axis as it is (a new up is given,
        or "auto", which world_up then guesses again)."""
        s, loaded = seen[0], seen[2]
        last = self._uprights
        if last is None or last[0] is not s or last[1] is not loaded:
            camera = world_up(s.camera, [m.path for m in s.meshes], loaded.bounds)
            self._uprights = last = (s, loaded, camera)
        return last[2]

    def _prepare(self, s: Scene, samples_flag: bool) -> tuple:
        """(scene, stamps, loaded, fitted frame or None) for a scene not drawn
        as it is: checked and loaded, or its meshes taken from a recent render() of the same
        meshes whose files are unchanged (a new eye, light or size: nothing to read)."""
        stamps = _stamps(s)
        with naming(s):
            self.check_scene(s, samples_flag=samples_flag)
            loaded = None
            for old in reversed(self._seen.values()):
                o = old[2]
                if (
                    old[1] == stamps
                    and o.scene.meshes == s.meshes
                    and not any(side_files_changed(g) for g in o.geometries)
                ):
                    loaded = o if o.scene == s else replace(o, scene=s)
                    fitted = old[3] if o.scene == s else None
                    break
            if loaded is None:
                check_meshes(s)
                loaded = self.load(s)
                check_drawable(loaded.geometries)
                fitted = None
        return (s, stamps, loaded, fitted)

    def _changed(self, seen: tuple) -> bool:
        """Have the files of a scene drawn before changed since (mesh or side files)?"""
        return _stamps(seen[0]) != seen[1] or any(side_files_changed(g) for g in seen[2].geometries)

    def _remember(self, seen: tuple) -> None:
        """Keep the scenes drawn lately, of the geometries drawn now only (a scene let go
        of is not held here: its GPU buffers go at the next draw)."""
        if self._seen and next(reversed(self._seen.values())) is seen:
            return  # the most recent already (a steady frame, an orbit's next)
        self._seen = _recent(self._seen, id(seen[0]), seen, lambda v: v[2])
        up = self._uprights
        if up is not None and self._seen.get(id(up[0]), (None,))[0] is not up[0]:
            self._uprights = None  # a scene let go of is not held here either

    def _draw_and_read(
        self, drawn: Loaded, frame: Frame, target: Target, key: tuple, budget: Any
    ) -> np.ndarray:
        t_draw = time.perf_counter()
        # No ctx.finish() before the read-back unless the draw is timed on its own (a
        # budget, --explain): glReadPixels waits for the draw anyway, and a finish first
        # costs llvmpipe a second sync (0.5 ms a frame at 800x600).
        self._draw(drawn, frame, target.fbo, finish=budget is not None or self.sync_draw)
        self._trim_gpu(drawn)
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
        loaded, frame, _ = self._last
        return resolved_scene(loaded.scene, frame)

    @property
    def last_frame(self) -> tuple[Loaded, Frame, Target] | None:
        """(loaded scene, frame, target) of the last `render()`: what extra passes (depth,
        normals, mask) redraw, in the same context."""
        return self._last

    def _budgeted(self, loaded: Loaded) -> tuple[Loaded, tuple, Any]:
        """`frame_budget_ms`: the scene in full until a full draw is over budget, then the
        finest proxy level that fits (`lod.Budget` from the draws measured so far)."""
        self.level = "full"
        if self.frame_budget_ms <= 0:
            return loaded, (), None
        from viewer.rendering import lod

        ids = tuple(id(g) for g in loaded.geometries)
        entry = self._lod.get(ids)
        if entry is None:  # (it holds its geometries: their ids stay theirs)
            entry = self._lod[ids] = ([], lod.Budget(self.frame_budget_ms), loaded.geometries)
            while len(self._lod) > 2:  # the two most recent scenes' proxies only
                del self._lod[next(iter(self._lod))]
        levels, budget, _ = entry
        full = lod.full_level(loaded)
        if budget.cost.get((full.cells, 0), 0.0) <= self.frame_budget_ms:
            return loaded, (full.cells, 0), budget
        if not levels:
            levels.extend(lod.levels(loaded))  # once, at the first frame over budget
        cands = [full, *reversed(levels)]
        pick = cands[budget.pick([(lv.cells, 0) for lv in cands])]
        if pick.full:
            return loaded, (full.cells, 0), budget
        self.level = pick.label
        return replace(loaded, geometries=pick.loaded.geometries), (pick.cells, 0), budget

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    # ------------------------------------------------------------------ the draw path

    def plan(self, loaded: Loaded, frame: Frame) -> list[MeshPlan]:
        """One plan per draw item: each part of each mesh (see `items`)."""
        return [item.plan for item in self.items(loaded, frame)]

    def items(self, loaded: Loaded, frame: Frame) -> list[DrawItem]:
        """What one frame draws: each part of each mesh, with the material it is drawn with
        (rendering/materials.py) and its program plan."""
        r = loaded.scene.render
        srgb = loaded.scene.output == "srgb"
        out = []
        for i, (spec, geo) in enumerate(zip(loaded.scene.meshes, loaded.geometries, strict=True)):
            base = frame.materials[i] if frame.materials else spec.material
            if geo.kind != "cells":  # points, polylines: one mark program each
                colored = base.file_colors and geo.node_colors is not None
                part = Part(0, 0, None, colored)
                material = part_material(geo, part, base, frame.materials is not None)
                plan = marks_plan(
                    geo.kind,
                    material,
                    frame.lights,
                    loaded.scene.ambient,
                    has_node_colors=colored,
                    has_normals=geo.file_normals is not None,
                    orthographic=frame.view.projection == "orthographic",
                    terms=frame.terms,
                    srgb=srgb,
                    debug_nonfinite=r.debug_nonfinite,
                )
                out.append(DrawItem(i, 0, part, material, plan))
                continue
            for j, part in enumerate(geo.draw_parts):
                material = part_material(geo, part, base, frame.materials is not None)
                fm = part.material
                textured = part_textured(part, base)
                if (
                    fm is not None
                    and base.file_colors
                    and fm.alpha_mode == "MASK"
                    and not textured
                    and fm.alpha < fm.alpha_cutoff
                ):
                    continue  # glTF MASK: an untextured part below its cutoff is not drawn
                plan = mesh_plan(
                    frame.shading,
                    material,
                    frame.lights,
                    loaded.scene.ambient,
                    has_node_colors=part_colored(geo, part, base),
                    orthographic=frame.view.projection == "orthographic",
                    terms=frame.terms,
                    debug_nonfinite=r.debug_nonfinite,
                    has_texture=textured,
                    alpha_mask=textured and fm is not None and fm.alpha_mode == "MASK",
                    srgb=srgb,
                    has_emissive_texture=part_emissive(part, base),
                    transforms=(
                        fm is not None and fm.texture_transform is not None,
                        fm is not None and fm.emissive_transform is not None,
                    ),
                )
                out.append(DrawItem(i, j, part, material, plan))
        self._n_items = len(out)
        return out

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
        self._enter()  # (not _using's generator: the window's every frame)
        try:
            self._draw(loaded, frame, fbo, cells)
            self._trim_gpu(loaded)  # under the guard: another thread may be next
        finally:
            self._leave()

    def draw_units(self, loaded: Loaded, frame: Frame) -> int:
        """How many units `draw(loaded, frame, ...)` draws: cells, points and segments, then
        the overlays' lines (wireframe edges, node normals), in that order."""
        with self._using():
            geos = loaded.geometries
            items = sum(_units(geos[i.mesh], i.part) for i in self.items(loaded, frame))
            r = loaded.scene.render
            lines = self._overlay_runs(loaded, r.wireframe, r.node_normals)
        return items + sum(n for *_, n in lines)

    def _overlay_runs(self, loaded: Loaded, wire: bool, normals: bool) -> list[tuple]:
        """(geometry, "wire" or "normals", lines) of each overlay, in drawing order."""
        out = []
        for geo in loaded.geometries:
            if geo.kind != "cells":
                continue  # points and lines are their own wireframe
            g = self._gpu_mesh(geo, loaded.origin)
            if wire:
                self._buffer(g, "edges")
                out.append((geo, "wire", g.counts["edges"] // 2))
            if normals:
                self._buffer(g, "normal_lines")
                out.append((geo, "normals", g.counts["normal_lines"] // 6))
        return out

    def _draw(
        self,
        loaded: Loaded,
        frame: Frame,
        fbo: moderngl.Framebuffer,
        cells: tuple[int, int] | None = None,
        finish: bool = True,
    ) -> None:
        ctx = self._ctx
        t_start = time.perf_counter()
        setup = ("compile", "upload", "normals")  # timed on their own, not as drawing
        before = sum(self.timings.get(k, 0.0) for k in setup)
        r = loaded.scene.render
        self._begin(fbo, r, clear=cells is None or cells[0] <= 0)  # a later piece draws over
        memo = self._memos.pop((id(loaded), id(frame)), None)
        if memo is not None and memo[0] is loaded and memo[1] is frame:
            # The same frame again (both are frozen dataclasses): skip the Python set-up.
            self._memos[(id(loaded), id(frame))] = memo  # the most recent now
            mvp_b, items, per_item = memo[2:5]
            calls = self._settled(memo) if cells is None else None
        else:
            memo, calls = self._frame_setup(loaded, frame), None
            mvp_b, items, per_item = memo[2:5]
            moved = self._moved
            if cells is None and moved is not None and moved[0] is items and moved[2]:
                # Only the camera moved since a settled whole draw of these items (an orbit):
                # its calls with this frame's uniform values (the view's are all that differ).
                calls = self._valid_calls(moved[1])
                if calls is not None:
                    calls = [(*c[:3], v, *c[4:]) for c, v in zip(calls, per_item, strict=True)]
        self.plans = [item.plan for item in items]
        settled = calls is not None  # replayed: chosen by the draws before
        if calls is None:  # the set-up of each item's draw: program, vertex array, range
            calls = self._calls(loaded, items, per_item, cells)
            if cells is None:
                keys = tuple(c[6] for c in calls)
                # Settled once two whole draws of this frame chose the same programs (the
                # frozen ones are chosen by then): later draws replay the calls.
                settled = len(memo) > 6 and memo[6] == keys
                memo = (*memo[:5], calls if settled else None, keys)
                self._memos[(id(loaded), id(frame))] = memo
                # Two whole draws of these items in a row with the same programs, whatever
                # the camera: a later frame that only moves it may reuse these calls.
                moved = self._moved
                same = moved is not None and moved[0] is items
                self._moved = (items, calls, same and tuple(c[6] for c in moved[1]) == keys)
                settled = settled or self._moved[2]
        self._drawn = (loaded, frame, items, calls) if settled and cells is None else None
        self._run_calls(calls)
        if r.wireframe or r.node_normals:
            at = sum(_units(loaded.geometries[i.mesh], i.part) for i in items)  # before them
            lo, hi = cells if cells is not None else (0, None)
            if cells is None or hi > at:
                span = None if cells is None else (max(lo - at, 0), hi - at)
                self._overlays(loaded, mvp_b, r.wireframe, r.node_normals, span)
        if finish:  # GL is asynchronous: drawing is done when the driver says so
            ctx.finish()
        spent = sum(self.timings.get(k, 0.0) for k in setup) - before
        self.timings["draw"] = self.timings.get("draw", 0.0) + time.perf_counter() - t_start - spent

    def _begin(self, fbo: moderngl.Framebuffer, r: Any, clear: bool = True) -> None:
        """Bind `fbo`, clear it (to the background `r.background`, None: transparent) and
        set the depth test and culling every draw of the scene's render settings `r` uses."""
        import moderngl

        ctx = self._ctx
        fbo.use()
        w, h = fbo.size
        ctx.viewport = (0, 0, w, h)
        bg = r.background
        if clear:
            a = (0.0, 0.0, 0.0, 0.0) if bg is None else (bg[0], bg[1], bg[2], 1.0)
            fbo.clear(*a, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        ctx.front_face = "ccw"
        if r.cull_back:
            ctx.enable(moderngl.CULL_FACE)
            ctx.cull_face = "back"
        else:
            ctx.disable(moderngl.CULL_FACE)

    def _view_values(
        self, loaded: Loaded, frame: Frame, items: list, base: list
    ) -> tuple[bytes, list[dict]]:
        """(mvp bytes, each item's uniform values): the view-free `base` with the view's."""
        view = frame.view
        mvp_b = mat_bytes(view.projection_matrix() @ view.view_matrix(loaded.origin))
        eye = tuple(view.eye_relative(loaded.origin))
        to_viewer = tuple(-view.forward)
        per_item = []
        for item, values in zip(items, base, strict=True):
            values = {**values, "u_eye": eye, "u_to_viewer": to_viewer, "u_mvp": mvp_b}
            if item.plan.key.method == "marks":
                values.update(self._mark_values(item, frame, loaded))
            per_item.append(values)
        return mvp_b, per_item

    def _frame_setup(self, loaded: Loaded, frame: Frame) -> tuple:
        """(loaded, frame, mvp bytes, items, per-item uniform values): what a frame's draws
        share, computed once per frame."""
        items, base = self._look(loaded, frame)
        mvp_b, per_item = self._view_values(loaded, frame, items, base)
        memo = (loaded, frame, mvp_b, items, per_item)
        self._memos = _recent(self._memos, (id(loaded), id(frame)), memo, lambda m: m[0])
        return memo

    def _look(self, loaded: Loaded, frame: Frame) -> tuple[list[DrawItem], list[dict]]:
        """The items of a frame and their uniform values but for the view's (u_eye,
        u_to_viewer, u_mvp, the marks' facing): the same while only the camera moves (an
        orbit's frames), so computed once for them."""
        sc = loaded.scene
        key = (
            [(id(g), g.version) for g in loaded.geometries],
            sc.meshes,
            sc.render,
            sc.ambient,
            frame.lights,
            frame.shading,
            frame.terms,
            frame.materials,
            frame.view.projection,
            tuple(loaded.origin),
            loaded.radius,
        )
        last = self._looks
        if last is not None and last[0] == key:
            self._n_items = len(last[2])
            return last[2], last[3]
        items = self.items(loaded, frame)
        base = []
        for item in items:
            values = self._uniform_values(item.plan, item.material, frame, loaded)
            for name in ("u_eye", "u_to_viewer"):  # the view's: set per frame
                values.pop(name, None)
            fm = item.part.material
            if fm is not None and "ALPHA_MASK" in dict(item.plan.key.defines):
                # T.a * alpha < cutoff, as T.a < cutoff / alpha (alpha 0: nothing drawn)
                values["u_alpha_cutoff"] = fm.alpha_cutoff / fm.alpha if fm.alpha else 2.0
            if fm is not None:  # glTF's UV transforms, where the program has them
                values.update(
                    texture_transform_values(
                        item.plan.key.defines, fm.texture_transform, fm.emissive_transform
                    )
                )
            base.append(values)
        # (the geometries held: their ids in the key stay theirs while it lives)
        self._looks = (key, list(loaded.geometries), items, base)
        return items, base

    def _settled(self, memo: tuple) -> list | None:
        """The calls of a settled frame (see `_draw`), if every GL object they use is still
        the one drawn with: none was released, re-made or evicted since."""
        return self._valid_calls(memo[5] if len(memo) > 5 else None)

    def _valid_calls(self, calls: list | None) -> list | None:
        """`calls`, if every GL object they use is still the one drawn with."""
        if calls is None:
            return None
        gpu = self._gpu
        for c in calls:
            geo, g, key, vao, tex = c[7]
            if gpu.get(id(geo)) is not g or g.vaos.get(key) is not vao:
                return None
            if g.version != geo.version or any(t is not g.textures.get(k) for k, t in tex):
                return None
        return calls

    def _calls(
        self, loaded: Loaded, items: list, per_item: list, cells: tuple[int, int] | None
    ) -> list[tuple]:
        """Each item's draw (or its share of the piece `cells`): (program, vertex array,
        texture, uniform values, their names, (mode, vertices, first, points), key, what
        the call depends on)."""
        import moderngl

        origin = loaded.origin
        lo, hi = cells if cells is not None else (0, None)
        if lo <= 0:
            self._piece_keys = {}  # the programs of this frame's items, for its pieces
        whole = {i: len(g.draw_parts) == 1 for i, g in enumerate(loaded.geometries)}
        modes = {"points": moderngl.POINTS, "lines": moderngl.LINES}
        calls = []
        at = 0  # draw units before this item
        for item, values in zip(items, per_item, strict=True):
            geo, plan = loaded.geometries[item.mesh], item.plan
            n = _units(geo, item.part)
            at, start = at + n, at
            a, b = max(lo - start, 0), n if hi is None else min(hi - start, n)
            if cells is not None and a >= b:
                continue  # outside this piece
            t0 = time.perf_counter()
            prog = self.programs.get(plan.key)
            if cells is not None and a > 0:  # a later piece: the program the first one had
                key = self._piece_keys.get((item.mesh, item.index), plan.key)
            else:
                key = self._frozen_key((item.mesh, item.index), plan.key, prog, values)
                self._piece_keys[(item.mesh, item.index)] = key
            if key is not plan.key:
                prog = self.programs.get(key)
            t_compile = time.perf_counter() - t0
            vao = self._vao(geo, origin, plan, prog, key)
            tex = []  # (key, texture) at units 0 (diffuse) and 1 (emissive)
            defines = dict(plan.key.defines)
            for which, define in (("diffuse", "HAS_TEXTURE"), ("emissive", "HAS_EMISSIVE_TEXTURE")):
                if define in defines:
                    t = self._texture(geo, origin, item, loaded.scene, which)
                    tex.append((self._texture_key(item, loaded.scene, which), t))
            tex = tuple(tex)
            t0 = time.perf_counter()
            self.programs.warm(vao, geo.kind)  # deferred code generation counts as compile
            t_compile += time.perf_counter() - t0
            self.timings["compile"] = self.timings.get("compile", 0.0) + t_compile
            mode = modes.get(geo.kind, moderngl.TRIANGLES)
            if cells is not None and (a, b) != (0, n):  # part of the item: a range of it
                per = {"points": 1, "lines": 2}.get(geo.kind, 3)
                first_unit = item.part.start if geo.kind == "cells" else 0
                call = (mode, per * (b - a), per * (first_unit + a))
            elif geo.kind != "cells" or whole[item.mesh]:
                call = (mode, -1, 0)
            else:
                call = (mode, 3 * item.part.count, 3 * item.part.start)
            deps = (geo, self._gpu[id(geo)], key, vao, tex)
            names = self._names(key, prog)  # compiled-in values are not uniforms
            calls.append((prog, vao, tex, values, names, (*call, geo.kind == "points"), key, deps))
        return calls

    def _run_calls(self, calls: list[tuple]) -> None:
        """Issue the draws: uniforms a program does not hold already, texture, draw call."""
        import moderngl

        ctx, written = self._ctx, self._written
        for prog, vao, tex, values, names, (mode, count, first, points), _, _ in calls:
            before = written.get(prog)
            if before is not values:  # a program keeps its uniforms' values
                if before is not None:  # only those that are other objects (a new view's)
                    changed = {k: v for k, v in values.items() if before.get(k) is not v}
                    write_uniforms(prog, changed, names)
                else:
                    write_uniforms(prog, values, names)
                written[prog] = values
            for key, t in tex:
                t.use(location=1 if key[-1] == "emissive" else 0)
            if points:
                ctx.enable(moderngl.PROGRAM_POINT_SIZE)
            vao.render(mode, vertices=count, first=first)
            if points:
                ctx.disable(moderngl.PROGRAM_POINT_SIZE)

    def _mark_values(self, item: DrawItem, frame: Frame, loaded: Loaded) -> dict:
        """Points and lines: disc size, the viewer's side for lit points, the unlit colour."""
        view = frame.view
        colored = "HAS_NODE_COLOR" in dict(item.plan.key.defines)
        return {
            "u_point_size": float(loaded.scene.render.point_size),
            "u_facing_eye": tuple(view.eye_relative(loaded.origin)),
            "u_facing_dir": tuple(-view.forward),
            "u_unlit": (1.0, 1.0, 1.0) if colored else tuple(item.material.diffuse_color),
        }

    def _uniform_values(
        self, plan: MeshPlan, material: Material, frame: Frame, loaded: Loaded
    ) -> dict:
        return uniform_values(
            plan.key.defines, material, frame, loaded.scene.ambient, loaded.origin, loaded.extent
        )

    def _frozen_key(
        self, i: tuple[int, int], key: ProgramKey, prog: moderngl.Program, values: dict
    ) -> ProgramKey:
        """`key`, or its frozen variant once mesh i has been drawn `freeze_after` times in a
        row with this program and these material and light values. Not with more draw items
        than half the frozen-program cache holds (a glTF of 412 parts would compile, evict and
        recompile hundreds of programs every frame)."""
        if not self.freeze_after or self._n_items > FROZEN_LIMIT // 2:
            return key
        seen = value_items(values, self._names(key, prog))
        last = self._streaks.get(i)
        if last is not None and last[0] == key and last[1] == seen:
            count, frozen = last[2] + 1, last[3]
        else:
            count, frozen = 1, None
        if count >= self.freeze_after and seen and frozen is None:
            frozen = key.frozen(seen)
        self._streaks[i] = (key, seen, count, frozen)
        return frozen or key

    def _names(self, key: ProgramKey, prog: moderngl.Program) -> frozenset[str]:
        """The members `prog` keeps (`name in prog` would scan them on every draw)."""
        names = self._active.get(key)
        if names is None:
            names = self._active[key] = frozenset(prog)
        return names

    def _forget_vaos(self, key: ProgramKey) -> None:
        self._active.pop(key, None)
        for g in self._gpu.values():
            vao = g.vaos.pop(key, None)
            if vao is not None:
                vao.release()

    # ------------------------------------------------------------------ uploads

    def _gpu_mesh(self, geo: Geometry, origin: np.ndarray) -> GpuMesh:
        g = self._gpu.get(id(geo))
        if (
            g is None
            or g.geometry is not geo
            or g.version != geo.version  # its nodes were split at creases since
            or not np.array_equal(g.origin, origin)
        ):
            if g is not None:
                g.release()
            g = self._gpu[id(geo)] = GpuMesh(weakref.ref(geo), origin.copy(), geo.version)
        else:
            self._gpu[id(geo)] = self._gpu.pop(id(geo))  # the most recently drawn: last
        return g

    @property
    def gpu_bytes(self) -> int:
        """Bytes of the GPU buffers uploaded and kept (bounded by `cache_bytes`)."""
        return sum(g.nbytes for g in self._gpu.values())

    def _trim_gpu(self, loaded: Loaded) -> None:
        """Free the buffers of geometries that are gone, then the least recently drawn ones
        beyond `cache_bytes`; never those of the frame just drawn."""
        keep = {id(g) for g in loaded.geometries}
        dead = [k for k, g in self._gpu.items() if g.geometry is None]
        if not dead and keep.issuperset(self._gpu):
            return  # every upload is this frame's: nothing may go (a steady frame's case)
        total = self.gpu_bytes
        if not dead and total <= self.cache_bytes:
            return
        with self._using():
            for k in dead:
                self._gpu.pop(k).release()
            total = self.gpu_bytes
            for k in list(self._gpu):  # oldest first
                if total <= self.cache_bytes:
                    break
                if k not in keep:
                    g = self._gpu.pop(k)
                    total -= g.nbytes
                    g.release()

    def _buffer(self, g: GpuMesh, name: str):
        buf = g.buffers.get(name)
        if buf is not None:
            return buf
        t0 = time.perf_counter()
        t_normals = 0.0  # node normals are their own stage, not part of the upload
        geo = g.geometry
        if name == "a_pos":
            data = (geo.nodes - g.origin).astype("f4")
        elif name == "a_normal":
            t1 = time.perf_counter()
            normals = geo.node_normals()
            t_normals = time.perf_counter() - t1
            self.timings["normals"] = self.timings.get("normals", 0.0) + t_normals
            data = normals.astype("f4")
        elif name == "a_color":
            data = np.asarray(geo.node_colors, "f4")
        elif name == "a_uv":
            data = np.asarray(geo.uv, "f4")
        elif name == "segments":
            data = np.ascontiguousarray(geo.segments, dtype="u4")
        elif name == "cells":
            data = np.ascontiguousarray(geo.cells, dtype="u4")
        elif name == "edges":
            e = np.sort(geo.cells[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
            key = np.unique(e[:, 0] << 32 | e[:, 1])
            data = np.stack([key >> 32, key & 0xFFFFFFFF], axis=1).astype("u4")
        elif name == "normal_lines":
            n = geo.node_normals()
            p = geo.nodes - g.origin
            length = NORMAL_LENGTH * max(geo.bounding_sphere()[1], 1e-300)
            data = np.stack([p, p + n * length], axis=1).astype("f4")
        else:  # pragma: no cover
            raise KeyError(name)
        buf = self.ctx.buffer(np.ascontiguousarray(data))  # buffer protocol: no bytes copy
        g.buffers[name] = buf
        g.counts[name] = data.size
        label = f"{Path(geo.name).name}:{name}"
        self.uploaded.pop(label, None)  # a plain dict keeps insertion order: newest last
        self.uploaded[label] = data.nbytes
        while len(self.uploaded) > UPLOADED_NAMES:
            del self.uploaded[next(iter(self.uploaded))]
        self.timings["upload"] = (
            self.timings.get("upload", 0.0) + time.perf_counter() - t0 - t_normals
        )
        return buf

    def _vao(
        self,
        geo: Geometry,
        origin: np.ndarray,
        plan: MeshPlan,
        prog: moderngl.Program,
        key: ProgramKey,
    ) -> moderngl.VertexArray:
        """The vertex array of `geo` for the program of `key` (plan.key or its frozen one)."""
        if plan.needs_node_normals and geo._node_normals is None:
            # First: "auto" normals may split the nodes at creases (and re-index them).
            t0 = time.perf_counter()
            geo.node_normals()
            self.timings["normals"] = self.timings.get("normals", 0.0) + time.perf_counter() - t0
        g = self._gpu_mesh(geo, origin)
        vao = g.vaos.get(key)
        if vao is None:
            content = [
                (self._buffer(g, a), "2f" if a == "a_uv" else "3f", a)
                for a in plan.attributes
                if a in prog
            ]
            if geo.kind == "points":
                vao = self.ctx.vertex_array(prog, content)
            else:
                index = self._buffer(g, "segments" if geo.kind == "lines" else "cells")
                vao = self.ctx.vertex_array(prog, content, index_buffer=index, index_element_size=4)
            g.vaos[key] = vao
        return vao

    @staticmethod
    def _texture_key(item: DrawItem, scene: Scene, which: str = "diffuse") -> tuple:
        """(part, sRGB, nearest, which map): glTF's base colour and emissive texels are
        sRGB, decoded to linear."""
        fm = item.part.material
        return (
            item.index,
            fm.emissive_srgb if which == "emissive" else fm.texture_srgb,
            scene.render.texture_filter == "nearest",
            which,
        )

    def _texture(self, geo: Geometry, origin: np.ndarray, item: DrawItem, scene: Scene, which: str):
        """The part's texture `which` on the GPU (made once per part, encoding and filter)."""
        import moderngl

        g = self._gpu_mesh(geo, origin)
        fm = item.part.material
        key = self._texture_key(item, scene, which)
        srgb, nearest = key[1:3]
        tex = g.textures.get(key)
        if tex is None:
            t0 = time.perf_counter()
            source = fm.emissive_texture if which == "emissive" else fm.texture
            image = source[::-1]  # row 0 at the bottom: GL's t = 0 is v = 0 (OBJ's UVs)
            h, w = image.shape[:2]
            limit = self._ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384)
            if max(w, h) > limit:
                step = -(-max(w, h) // limit)
                image = image[::step, ::step]
                h, w = image.shape[:2]
            tex = self._ctx.texture(
                (w, h),
                4,
                np.ascontiguousarray(image),
                alignment=1,
                internal_format=0x8C43 if srgb else None,  # GL_SRGB8_ALPHA8: decoded by GL
            )
            f = moderngl.NEAREST if nearest else moderngl.LINEAR
            tex.filter = (f, f)
            tex.repeat_x = tex.repeat_y = True
            g.textures[key] = tex
            kind = "emissive" if which == "emissive" else "texture"
            label = f"{Path(geo.name).name}:{kind}[{item.index}]"
            self.uploaded[label] = image.nbytes
            self.timings["upload"] = self.timings.get("upload", 0.0) + time.perf_counter() - t0
        return tex

    def _overlays(
        self,
        loaded: Loaded,
        mvp_b: bytes,
        wire: bool,
        normals: bool,
        span: tuple[int, int] | None = None,
    ) -> None:
        """The wireframe and normals overlays; `span`: only that range of their lines (a
        piece of a frame drawn in pieces, `draw(cells=...)`)."""

        prog = self.programs.get(ProgramKey("lines", ()))
        prog["u_mvp"].write(mvp_b)
        # Lines without multisampling, in an MSAA target too: each line pixel's samples all
        # take the line's colour (a crisp 1-px line, exactly WIRE_COLOR), and llvmpipe draws
        # them 2.3x faster (1.3M cells with 4x MSAA: the wireframe frame 1.26x the shaded one,
        # against 1.9x with multisampled lines).
        self._ctx.multisample = False
        try:
            self._overlay_lines(loaded, prog, wire, normals, span)
        finally:
            self._ctx.multisample = True

    def _overlay_lines(
        self, loaded: Loaded, prog: moderngl.Program, wire: bool, normals: bool, span: tuple | None
    ) -> None:
        import moderngl

        ranges: dict[tuple[int, str], tuple[int, int]] = {}
        if span is not None:
            at = 0
            for geo, kind, n in self._overlay_runs(loaded, wire, normals):
                a, b = max(span[0] - at, 0), min(span[1] - at, n)
                ranges[(id(geo), kind)] = (a, b) if a < b else (0, 0)
                at += n

        def render(vao: moderngl.VertexArray, geo: Geometry, kind: str) -> None:
            a, b = ranges.get((id(geo), kind), (0, -1))
            if b < 0:
                vao.render(moderngl.LINES)
            elif b > a:
                vao.render(moderngl.LINES, vertices=2 * (b - a), first=2 * a)

        for geo in loaded.geometries:
            if geo.kind != "cells":
                continue  # points and lines are their own wireframe
            g = self._gpu_mesh(geo, loaded.origin)
            if wire:
                key = ("wire",)
                vao = g.vaos.get(key)
                if vao is None:
                    vao = g.vaos[key] = self.ctx.vertex_array(
                        prog,
                        [(self._buffer(g, "a_pos"), "3f", "a_pos")],
                        index_buffer=self._buffer(g, "edges"),
                        index_element_size=4,
                    )
                prog["u_color"].value = WIRE_COLOR
                prog["u_depth_bias"].value = 2e-4
                render(vao, geo, "wire")
            if normals:
                key = ("normals",)
                vao = g.vaos.get(key)
                if vao is None:
                    vao = g.vaos[key] = self.ctx.vertex_array(
                        prog, [(self._buffer(g, "normal_lines"), "3f", "a_pos")]
                    )
                prog["u_color"].value = NORMAL_COLOR
                prog["u_depth_bias"].value = 0.0
                render(vao, geo, "normals")

    def forget_unused(self, loaded: Loaded) -> None:
        """After a reload: free the buffers and cached geometry `loaded` no longer uses."""
        keep = {id(g): g for g in loaded.geometries}
        self._fast = None
        with self._using():
            for k in [k for k, g in self._gpu.items() if keep.get(k) is not g.geometry]:
                self._gpu.pop(k).release()
        self.geometry_cache.retain(loaded.geometries)

    def release_uploads(self) -> None:
        """Free the GPU buffers and targets; keep the context and its compiled programs."""
        if self._released:
            return
        with self._using():
            for g in self._gpu.values():
                g.release()
            self._gpu.clear()
            for t in self._targets.values():
                t.release()
            self._targets.clear()
            self._last, self._seen, self._memos, self._looks = None, {}, {}, None
            self._moved = self._uprights = self._drawn = self._fast = None

    def release(self) -> None:
        """Free the uploads, targets and caches, and the context too if this renderer made
        it. What it uploaded is released; so are the programs of a context it made."""
        if self._released:
            return
        if self._life.pid != os.getpid():  # a forked child's copy: the parent's to release
            self._released = self._life.released = True
            return
        with self._using():
            self.release_uploads()
            self.geometry_cache.clear()
            self._memos, self._seen, self.plans, self._last = {}, {}, [], None
            self._looks = self._moved = self._uprights = self._drawn = self._fast = None
            self._streaks.clear()
            self._lod.clear()
            self.uploaded.clear()
            owned, self._owns_ctx = self._owns_ctx, False
            self._released = owned  # a context passed in stays usable
            self._life.released, self._life.ctx = True, None  # nothing left to finalize
            if owned:
                ctx = self._ctx
                loader = (getattr(ctx, "extra", None) or {}).get("osmesa_loader")
                ctx.release()
                if getattr(_bound, "ctx", None) is ctx:
                    _bound.ctx = None
                self._current_in = None
                if loader is not None:
                    loader.release()
