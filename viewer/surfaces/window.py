"""`viewer show`: the glfw window. A surface, events and a camera controller around the
renderer's one draw call; nothing about lighting lives here.

Each frame is `Renderer.draw(loaded, frame, target.fbo)` into an offscreen target of the
framebuffer's size (with the scene's MSAA), blitted 1:1 onto the window: the window shows
the pixels `viewer shot` writes. It draws only when something changed (glfw.wait_events);
every POLL_S it looks at the files' mtimes and reloads in a thread, so neither a slow load
nor a file change blocks input. Input that arrives during a slow frame is coalesced into
the next one. `ReloadWatch` decides when to reload (no GL, no threads: unit-tested alone).

Levels of detail (render.frame_budget_ms): while the camera moves (a drag held, or scroll and
key repeats less than SETTLE_INPUT_S apart) the window draws the finest level whose measured
cost fits the budget (`Budget`: the full scene, the full scene without MSAA, or a proxy of
rendering/lod.py, built in the loader thread, coarsest first); when it stops it draws the full
scene at full quality, in pieces of cells that fit the budget with input handled between
them, so a drag that starts during a slow full frame abandons it at once. The still frame is
the one `viewer shot` writes.
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import ViewerError
from viewer.files import describe
from viewer.rendering.lod import Budget
from viewer.surfaces import bindings
from viewer.surfaces import state as st

if TYPE_CHECKING:
    from types import ModuleType

    import moderngl

    from viewer.rendering.frame import Frame, GeometryCache, Loaded
    from viewer.rendering.lod import Level
    from viewer.rendering.targets import Target
    from viewer.scene.spec import Camera, Scene

POLL_S = 0.5  # how often the files are checked for changes while idle
SETTLE_INPUT_S = 0.2  # scroll and key repeats this far apart are one interaction
FIRST_PIECE_UNITS = 100_000  # cells in a full frame's first piece, before its rate is known
PIECE_SHARE = 1.0  # a piece of the full frame takes about this share of the budget
SETTLE_S = 0.15  # a changed file must keep its stamp this long (an editor mid-write)
NO_DISPLAY = (
    "no display to open a window on{why}; render headless instead: viewer shot SCENE -o out.png"
)

_GL_READ_FRAMEBUFFER, _GL_DRAW_FRAMEBUFFER = 0x8CA8, 0x8CA9
_GL_COLOR_BUFFER_BIT, _GL_NEAREST, _GL_LINEAR, _GL_BACK = 0x4000, 0x2600, 0x2601, 0x0405
HALF = -1  # a candidate's "samples" for the coarsest level at half resolution, scaled up
_GL_PACK_ALIGNMENT, _GL_RGB, _GL_RGBA, _GL_UNSIGNED_BYTE = 0x0D05, 0x1907, 0x1908, 0x1401


def add_arguments(p: argparse.ArgumentParser) -> None:
    from viewer.scene.overrides import add_mesh_flags, add_view_flags, size_flag

    p.add_argument(
        "input",
        nargs="?",
        help="scene .toml or mesh file (default: built-in scene); one file: for a folder, a "
        "glob or a manifest, 'viewer shot ... -o DIR' renders each",
    )
    p.add_argument(
        "--shading",
        choices=["flat", "gouraud", "phong"],
        help="shading method to start with (F, G, P switch it in the window)",
    )
    p.add_argument("--size", type=size_flag, metavar="WxH", help="framebuffer size of the window")
    p.add_argument("--samples", type=int, metavar="N", help="MSAA samples (0 = off)")
    add_view_flags(p)
    add_mesh_flags(p)


class _Surface:
    """The few raw GL calls moderngl lacks for a resizable default framebuffer.

    moderngl's `ctx.screen` keeps the size the window had when the context was made, so
    `copy_framebuffer` and `read` clip after a resize; these take the size each call.
    """

    def __init__(self, glfw: ModuleType) -> None:
        def fn(name: str, *args):
            return ctypes.CFUNCTYPE(None, *args)(glfw.get_proc_address(name))

        u, i = ctypes.c_uint, ctypes.c_int
        self._bind = fn("glBindFramebuffer", u, u)
        self._blit = fn("glBlitFramebuffer", i, i, i, i, i, i, i, i, u, u)
        self._read_buffer = fn("glReadBuffer", u)
        self._pixel_store = fn("glPixelStorei", u, i)
        self._read_pixels = fn("glReadPixels", i, i, i, i, u, u, ctypes.c_void_p)

    def present(
        self, src_fbo: moderngl.Framebuffer, w: int, h: int, src: tuple[int, int] | None = None
    ) -> None:
        """Copy the resolved target onto the window's back buffer, pixel for pixel; a
        smaller one (`src`: its size, a proxy at a lower resolution) scaled up, filtered."""
        self._bind(_GL_READ_FRAMEBUFFER, src_fbo.glo)
        self._bind(_GL_DRAW_FRAMEBUFFER, 0)
        sw, sh = src or (w, h)
        f = _GL_NEAREST if (sw, sh) == (w, h) else _GL_LINEAR
        self._blit(0, 0, sw, sh, 0, 0, w, h, _GL_COLOR_BUFFER_BIT, f)

    def read(self, w: int, h: int, alpha: bool) -> np.ndarray:
        """The window's back buffer (what the next swap shows), row 0 at the top."""
        c = 4 if alpha else 3
        out = np.empty((h, w, c), np.uint8)
        self._bind(_GL_READ_FRAMEBUFFER, 0)
        self._read_buffer(_GL_BACK)
        self._pixel_store(_GL_PACK_ALIGNMENT, 1)
        self._read_pixels(
            0, 0, w, h, _GL_RGBA if alpha else _GL_RGB, _GL_UNSIGNED_BYTE, out.ctypes.data
        )
        return np.ascontiguousarray(out[::-1])


def _stamp(paths: list[Path]) -> tuple:
    out = []
    for p in paths:
        try:
            s = p.stat()
            out.append((s.st_mtime_ns, s.st_size))
        except OSError:
            out.append(None)
    return tuple(out)


class ReloadWatch:
    """When to reload, from the watched files' stamps (mtime_ns, size); pure: the clock
    comes in as `now`, the stamps from `stamp`.

    The baseline is what the last load read: the stamps its loader took *before* reading
    (`finished(paths, before, now)`). An edit during a load, or right after one, differs
    from that baseline and so always brings another load; a baseline taken when the change
    was seen, or after the load, would hide an edit that landed while the load ran.
    A changed stamp must hold `settle_s` (an editor mid-write) before a load starts.
    """

    def __init__(
        self,
        paths: Sequence[Path],
        now: float,
        stamp: Callable[[list[Path]], tuple] | None = None,
        before: tuple | None = None,
        poll_s: float = POLL_S,
        settle_s: float = SETTLE_S,
    ) -> None:
        self.stamp = stamp or _stamp
        self.paths = list(paths)
        self.baseline = before if before is not None else self.stamp(self.paths)
        self.poll_s, self.settle_s = poll_s, settle_s
        self.next_poll = now + poll_s
        self.loading = False  # a load is running
        self.wanted = False  # a change settled while it ran: load again when it ends
        self._changed: tuple | None = None  # stamps seen changed, waiting to settle

    def started(self) -> None:
        self.loading, self.wanted = True, False

    def finished(self, paths: Sequence[Path], before: tuple, now: float) -> bool:
        """A load ended (read or failed); `before`: the stamps of `paths` its loader took
        before reading them. True: load again now (a change settled while it ran)."""
        self.loading = False
        self.paths, self.baseline = list(paths), before
        again = self.wanted and self.stamp(self.paths) != before
        self.wanted = False
        self.next_poll = min(self.next_poll, now)  # look at once: an edit during the load
        return again

    def poll(self, now: float) -> bool:
        """True: start a load now."""
        if now < self.next_poll:
            return False
        self.next_poll = now + self.poll_s
        stamps = self.stamp(self.paths)
        if stamps == self.baseline:
            self._changed = None
            return False
        if stamps != self._changed:  # changed (again): look once more after settle_s
            self._changed = stamps
            self.next_poll = now + self.settle_s
            return False
        # the same new stamps settle_s apart: the write is done; the baseline is this until
        # the load says what it read
        self.baseline, self._changed = stamps, None
        if self.loading:
            self.wanted = True
            return False
        return True


def _free_name(folder: Path) -> tuple[Path, Path]:
    for i in range(1, 100000):
        png, toml = folder / f"viewer-{i:04d}.png", folder / f"viewer-{i:04d}.toml"
        if not png.exists() and not toml.exists():
            return png, toml
    raise ViewerError(f"{folder}: no free viewer-NNNN.png name")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _prepare(loaded: Loaded) -> None:
    """Node normals in the loader thread, off the event loop (G and P need them)."""
    for g in loaded.geometries:
        g.split_and_node_normals()


def _load_coarse(scene: Scene, cache: GeometryCache) -> tuple:
    """A load's first part, before the first picture: (loaded, the proxy levels still to
    build, the coarse level with its normals computed, or None)."""
    from viewer.rendering import lod
    from viewer.rendering.frame import load_scene_geometry

    loaded = load_scene_geometry(scene, cache)
    levels = lod.levels(loaded) if scene.render.frame_budget_ms > 0 else iter(())
    coarse = next(levels, None)  # the first picture of a large file
    if coarse is not None:
        _prepare(coarse.loaded)
    return loaded, levels, coarse


class HeadStart:
    """The first load, started before the window exists: glfw's start and the window's
    context (about 0.2 s) overlap the read and the coarse proxy, so the first picture comes
    that much sooner. The loader thread takes up where it ends (`take`)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._out: tuple | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="viewer-head")
        self._thread.start()

    def _run(self) -> None:
        from viewer.rendering.frame import GeometryCache

        try:
            stamps = _stamp([Path(m.path) for m in self.scene.meshes])  # before the read
            self._out = (stamps, *_load_coarse(self.scene, GeometryCache()))
        except BaseException as e:  # noqa: BLE001 (raised again in the loader, as its own)
            self._error = e

    def take(self) -> tuple:
        """(mesh stamps before the read, loaded, the levels still to build, the coarse
        level or None); the head start's error is raised here."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._out


class Window:
    def __init__(
        self,
        glfw: ModuleType,
        scene: Scene,
        args: argparse.Namespace,
        before: tuple | None = None,
        head: HeadStart | None = None,
    ) -> None:
        """`before`: the scene file's stamp taken before `scene` was read from it; `head`:
        the first load of `scene`, started before the window."""
        from viewer.rendering import contexts
        from viewer.rendering.renderer import Renderer

        self.glfw, self.args = glfw, args
        r = scene.render
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.SAMPLES, 0)  # MSAA happens in the target, as in `viewer shot`
        glfw.window_hint(glfw.ALPHA_BITS, 8)
        glfw.window_hint(glfw.SCALE_TO_MONITOR, False)
        self.win = glfw.create_window(r.width, r.height, "viewer", None, None)
        if not self.win:
            raise ViewerError(
                "cannot open an OpenGL 3.3 core window on this display; "
                "render headless instead: viewer shot SCENE -o out.png"
            )
        glfw.make_context_current(self.win)
        fw, fh = glfw.get_framebuffer_size(self.win)
        if (fw, fh) != (r.width, r.height) and fw and fh:  # HiDPI: ask for framebuffer pixels
            ww, wh = glfw.get_window_size(self.win)
            glfw.set_window_size(self.win, round(r.width * ww / fw), round(r.height * wh / fh))
        glfw.swap_interval(1)
        # No programs frozen mid-interaction: a compile (hundreds of ms on llvmpipe) would
        # land in a drag or in the first piece of a full frame and hold input.
        self.renderer = Renderer(ctx=contexts.from_window(), freeze_after=0)
        self.surface = _Surface(glfw)
        self.samples = r.samples if r.samples > 1 else 0
        self.renderer.check_samples(self.samples)
        self.scene, self.loaded, self.controller = scene, None, None
        self.state = st.State.of(scene)
        self.dirty, self.shot_pending, self.frame_ms = True, False, None
        self.drag: tuple[str, float, float] | None = None
        self._job: threading.Thread | None = None
        self._results: list[tuple] = []  # what loader threads posted, oldest first
        self._lock = threading.Lock()
        # Levels of detail: the proxies of the mesh on screen (coarsest first), a preview
        # (the coarse proxy, before the full mesh is ready), what each level cost, the level
        # on screen, and whether the screen still owes the full frame.
        self.proxies: list = []
        self.preview = None
        self.budget = Budget(scene.render.frame_budget_ms)
        self.level = ""  # the label of the level on screen ("full", "proxy 20k")
        self.owed_full = False
        self.building = False  # the loader is still building proxies of the mesh on screen
        self.last_input = -1e9  # the last scroll or key repeat (time.monotonic)
        self._gen = 0  # loads started; a result names the load it came from
        self._shown_gen = 0  # the load whose mesh is on screen
        self._views: dict = {}  # the overhead fix: one Loaded per (mesh, toggles)
        self._frame: tuple | None = None  # (state, view, Frame): one Frame per view
        self._proxy_targets: dict = {}  # single-sample targets by size: full and half
        self._unmeasured: list = []  # proxies not drawn yet: measured when the window idles
        toml = self._toml()
        first = before if before is not None and len(before) == len(toml) else _stamp(toml)
        self.reload = ReloadWatch(self._watched(scene), time.monotonic())
        self._install_callbacks()
        self._start_load(scene, first, head if head is not None and head.scene is scene else None)

    @property
    def watch(self) -> list[Path]:
        return self.reload.paths

    @property
    def _next_poll(self) -> float:
        return self.reload.next_poll

    # ------------------------------------------------------------------ loading

    def _toml(self) -> list[Path]:
        a = self.args.input
        return [Path(a)] if a and Path(a).suffix.lower() == ".toml" else []

    def _watched(self, scene: Scene) -> list[Path]:
        return self._toml() + [Path(m.path) for m in scene.meshes]

    def _scene_from_disk(self):
        from viewer.scene import spec as sc
        from viewer.scene.overrides import (
            apply_overrides,
            as_flags,
            mesh_overrides,
            view_overrides,
        )

        a = self.args
        base = sc.load(a.input)
        with as_flags():
            return apply_overrides(
                base,
                shading=a.shading,
                size=a.size,
                samples=a.samples,
                **view_overrides(a),
                **mesh_overrides(a),
            )

    def _start_load(
        self,
        scene: Scene | None = None,
        toml_before: tuple | None = None,
        head: HeadStart | None = None,
    ) -> None:
        """Parse and load in a thread (numpy and trimesh release the GIL); the GL part,
        uploading, happens on the next draw. The loader stamps each file before it reads
        it; the watch compares later stamps with those (`ReloadWatch`)."""

        cache = self.renderer.geometry_cache
        old = list(self.reload.paths)
        toml = self._toml()
        self.reload.started()
        self._gen += 1
        gen, first = self._gen, self.loaded is None

        def post(result: tuple) -> None:
            with self._lock:
                self._results.append((gen, *result))
            self.glfw.post_empty_event()

        def job() -> None:
            before_old = _stamp(old)
            t_before = toml_before if toml_before is not None else before_old[: len(toml)]
            paths, before = old, t_before + before_old[len(toml) :]
            try:
                s = scene if scene is not None else self._scene_from_disk()
                paths = self._watched(s)
                if head is not None:  # read before the window was made: the same scene
                    stamps, loaded, levels, coarse = head.take()
                    before = t_before + stamps
                    for key, geo in zip(loaded.keys, loaded.geometries, strict=True):
                        cache[key] = geo  # a reload of unchanged files finds them
                else:
                    if paths != old:  # other meshes now: stamp them before reading them
                        before = t_before + _stamp(paths[len(toml) :])
                    loaded, levels, coarse = _load_coarse(s, cache)
                if coarse is not None and first:
                    post(("preview", s, coarse))
                _prepare(loaded)  # node normals here, off the event loop (G and P need them)
                result = (s, loaded, None, paths, before)
            except Exception as e:  # ViewerError, or a file a loader chokes on
                post(("full", None, None, e, old, before))
                return
            post(("full", *result))
            if coarse is not None:
                post(("level", coarse))
            for level in levels:  # the finer proxies, each as soon as it is built
                _prepare(level.loaded)
                post(("level", level))
            post(("built",))

        self._job = threading.Thread(target=job, daemon=True, name="viewer-load")
        self._job.start()

    def _take_result(self) -> None:
        with self._lock:
            results, self._results = self._results, []
        for gen, kind, *result in results:
            if kind == "full":
                self._take_full(gen, *result)
            elif kind == "level" and gen == self._shown_gen:
                self.proxies.append(result[0])
                self._unmeasured.append(result[0])
                self.dirty = self.dirty or self.level != "full"
            elif kind == "preview" and self.loaded is None:
                self._take_preview(*result)
            elif kind == "built" and gen == self._shown_gen:
                self.building = False
                if self.controller is not None:
                    self.glfw.set_window_title(self.win, self.title())

    def _take_preview(self, scene: Scene, level: Level) -> None:
        """The coarse proxy of the first load: a picture before the full mesh is ready."""
        self.scene, self.preview = scene, level
        self._make_controller(scene, level.loaded)
        self.dirty = True

    def _make_controller(self, scene: Scene, loaded: Loaded) -> None:
        from viewer.surfaces.controller import Controller

        fw, fh = self.glfw.get_framebuffer_size(self.win)
        self.controller = Controller(
            _camera_of(scene, loaded),
            loaded.centre,
            loaded.radius,
            fw / fh if fw and fh else scene.render.width / scene.render.height,
            loaded.bounds,
            loaded.points,
        )

    def _take_full(
        self,
        gen: int,
        scene: Scene | None,
        loaded: Loaded | None,
        err: Exception | None,
        paths: list[Path],
        before: tuple,
    ) -> None:
        self._job = None
        again = self.reload.finished(paths, before, time.monotonic())
        if err is not None:
            if self.loaded is None:
                raise err  # the first load: nothing to show, exit 2 with the one line
            why = (
                str(err)
                if isinstance(err, ViewerError)
                else f"{self.watch[0]}: {type(err).__name__}: {err}"
            )
            print(f"viewer show: error: {describe(str(why))}", file=sys.stderr, flush=True)
        else:
            first = self.loaded is None
            self.scene, self.loaded = scene, loaded
            self.renderer.forget_unused(loaded)
            self.proxies, self._shown_gen, self._views = [], gen, {}
            self.building = scene.render.frame_budget_ms > 0
            self._unmeasured = []
            self.budget = Budget(scene.render.frame_budget_ms)
            if first and self.controller is None:
                self._make_controller(scene, loaded)
            elif first and self.controller.view is self.controller.home:
                self._make_controller(scene, loaded)  # the framing itself: shot's pixels
            elif first:  # the preview's controller has moved: keep its view
                self.controller.rebound(
                    _camera_of(scene, loaded),
                    loaded.centre,
                    loaded.radius,
                    loaded.bounds,
                    loaded.points,
                )
            else:
                self.state = self.state.reloaded(scene)
                self.controller.rebound(
                    _camera_of(scene, loaded),
                    loaded.centre,
                    loaded.radius,
                    loaded.bounds,
                    loaded.points,
                )
                shown = describe(self.watch[0])
                print(f"viewer show: reloaded {shown}", file=sys.stderr, flush=True)
            self.dirty = True
        if again:
            self._start_load()

    def _poll_files(self) -> None:
        if self.reload.poll(time.monotonic()):
            self._start_load()

    # ------------------------------------------------------------------ input

    def _install_callbacks(self) -> None:
        g, w = self.glfw, self.win
        g.set_key_callback(w, self._on_key)
        g.set_char_callback(w, self._on_char)
        g.set_mouse_button_callback(w, self._on_button)
        g.set_cursor_pos_callback(w, self._on_cursor)
        g.set_scroll_callback(w, self._on_scroll)
        g.set_framebuffer_size_callback(w, self._on_resize)
        g.set_window_refresh_callback(w, lambda _w: self._touch())

    def _touch(self) -> None:
        self.dirty = True

    def _on_key(self, _w: object, key: int, _scancode: int, action: int, _mods: int) -> None:
        g = self.glfw
        if action not in (g.PRESS, g.REPEAT):
            return
        if action == g.REPEAT:
            self.last_input = time.monotonic()  # a held key: one interaction
        name = {g.KEY_TAB: "Tab", g.KEY_ESCAPE: "Esc", g.KEY_F12: "F12"}.get(key)
        if name:
            self.command(bindings.lookup(name))

    def _on_char(self, _w: object, codepoint: int) -> None:
        self.command(bindings.lookup(chr(codepoint)))

    def interacting(self) -> bool:
        """A drag held, or scroll and key repeats still coming: draw what fits the budget."""
        return self.drag is not None or time.monotonic() - self.last_input < SETTLE_INPUT_S

    def _on_button(self, _w: object, button: int, action: int, mods: int) -> None:
        g = self.glfw
        if action == g.RELEASE:
            self.drag = None
            return
        x, y = g.get_cursor_pos(self.win)
        if button == g.MOUSE_BUTTON_LEFT:
            kind = "camera pan" if mods & g.MOD_SHIFT else "camera orbit"
        elif button == g.MOUSE_BUTTON_RIGHT:
            kind = "camera pan"
        else:
            return
        self.drag = (kind, x, y)

    def _on_cursor(self, _w: object, x: float, y: float) -> None:
        if self.drag is None or self.controller is None:
            return
        kind, x0, y0 = self.drag
        self.drag = (kind, x, y)
        if kind == "camera orbit":
            self.controller.orbit(x - x0, y - y0)
        else:
            self.controller.pan(x - x0, y - y0, self.glfw.get_window_size(self.win)[1] or 1)
        self.dirty = True

    def _on_scroll(self, _w: object, _dx: float, dy: float) -> None:
        if self.controller is not None:
            self.controller.zoom(dy)
            self.last_input = time.monotonic()
            self.dirty = True

    def _on_resize(self, _w: object, fw: int, fh: int) -> None:
        if self.controller is not None and fw and fh:
            self.controller.resize(fw / fh)
        self.dirty = True

    def command(self, name: str | None) -> None:
        if name is None:
            return
        if name in st.COMMANDS:
            self.state = st.COMMANDS[name](self.state)
        elif name == "lights cycle":
            self.state = st.cycle_light(self.state, self.n_lights)
        elif name == "camera projection" and self.controller is not None:
            self.controller.toggle_projection()
        elif name == "camera reset" and self.controller is not None:
            self.controller.reset()
        elif name == "screenshot":
            self.shot_pending = True
        elif name == "help":
            print(bindings.help_text(), flush=True)
            print(f"state: {self.title().split(' | ', 1)[-1]}", flush=True)
            return
        elif name == "quit":
            self.glfw.set_window_should_close(self.win, True)
            return
        self.dirty = True

    @property
    def n_lights(self) -> int:
        return len(self.scene.lights) if self.scene.lights is not None else 1

    # ------------------------------------------------------------------ drawing

    def _view_loaded(self, loaded: Loaded) -> Loaded:
        """`loaded` with the overlay and culling toggles, one object per (mesh, toggles):
        the renderer reuses a frame's set-up only for the very same objects."""
        key = (id(loaded), self.state.wireframe, self.state.node_normals, self.state.cull_back)
        out = self._views.get(key)
        if out is None or out[0] is not loaded:
            scene = st.render_scene(self.state, self.scene)
            out = self._views[key] = (loaded, dataclasses.replace(loaded, scene=scene))
        return out[1]

    def _current_frame(self) -> Frame:
        """The renderer's Frame for the state and view, made again only when they change."""
        view = self.controller.view
        f = self._frame
        if f is None or f[0] is not self.state or f[1] is not view:
            f = self._frame = (self.state, view, st.frame(self.state, self.scene, view))
        return f[2]

    def _candidates(self) -> list[tuple]:
        """(level, samples) finest first: the full scene with and without MSAA, the
        proxies without."""
        from viewer.rendering import lod

        if self.loaded is None:
            return [(self.preview, 0)] if self.preview is not None else []
        full = lod.full_level(self.loaded)
        out = [(full, self.samples)]
        if self.budget.budget_ms <= 0:
            return out  # no budget: the full scene at full quality, always
        if self.samples:
            out.append((full, 0))
        out += [(p, 0) for p in reversed(self.proxies)]
        return [*out, (out[-1][0], HALF)]  # the last resort: half the pixels

    def _proxy_fbo(self, fw: int, fh: int, samples: int) -> Target:
        if samples == HALF:
            fw, fh = max(1, (fw + 1) // 2), max(1, (fh + 1) // 2)
        elif samples == self.samples:
            return self.renderer.target(fw, fh, self.samples)
        t = self._proxy_targets.get((fw, fh))
        if t is None:
            from viewer.rendering.targets import Target

            if len(self._proxy_targets) >= 2:  # a resize: the full and half sizes only
                for old in self._proxy_targets.values():
                    old.release()
                self._proxy_targets = {}
            t = self._proxy_targets[(fw, fh)] = Target(self.renderer.ctx, fw, fh, 0)
        return t

    def draw(self) -> None:
        """One frame: while interacting the level that fits the budget; else the full scene
        at full quality (in pieces), which is what `viewer shot` writes."""
        g = self.glfw
        fw, fh = g.get_framebuffer_size(self.win)
        if not fw or not fh:
            return  # minimised
        self.dirty = False
        t0 = time.perf_counter()
        if self.controller is None:
            target = self.renderer.target(fw, fh, self.samples)
            bg = self.scene.render.background or (0.0, 0.0, 0.0)
            target.fbo.clear(bg[0], bg[1], bg[2], 1.0, depth=1.0)
            self._show(target, fw, fh, t0)
            return
        self.controller.resize(fw / fh)
        cands = self._candidates()
        moving = self.interacting()
        i = self.budget.pick([(lv.cells, smp) for lv, smp in cands]) if moving else 0
        level, samples = cands[i]
        if level.full and samples == self.samples:
            self._draw_full(level, fw, fh, t0)
            return
        target = self._proxy_fbo(fw, fh, samples)
        self.renderer.draw(self._view_loaded(level.loaded), self._current_frame(), target.fbo)
        self.budget.measured((level.cells, samples), (time.perf_counter() - t0) * 1000.0)
        self.level = f"{level.label} no MSAA" if level.full else level.label
        if samples == HALF:
            self.level += " half res"
        self.owed_full = self.loaded is not None  # the preview: the full mesh is on its way
        self._show(target, fw, fh, t0)

    def measure_proxy(self) -> None:
        """Draw one proxy that has not been drawn yet offscreen, twice (the first uploads
        it), and keep what the second took: the budget then knows it before a drag."""
        fw, fh = self.glfw.get_framebuffer_size(self.win)
        if not self._unmeasured or self.controller is None or not fw or not fh:
            return
        level = self._unmeasured.pop(0)
        target = self._proxy_fbo(fw, fh, 0)
        loaded, frame = self._view_loaded(level.loaded), self._current_frame()
        self.renderer.draw(loaded, frame, target.fbo)
        t0 = time.perf_counter()
        self.renderer.draw(loaded, frame, target.fbo)
        self.budget.measured((level.cells, 0), (time.perf_counter() - t0) * 1000.0)

    def _draw_full(self, level: Level, fw: int, fh: int, t0: float) -> None:
        """The full frame in pieces that fit the budget, input handled between them; new
        input (a drag, a key) abandons it: the next frame starts from the new state."""
        target = self.renderer.target(fw, fh, self.samples)
        frame = self._current_frame()
        loaded = self._view_loaded(level.loaded)
        total = self.renderer.draw_units(loaded, frame)
        budget = self.budget.budget_ms
        rate = self.budget.full_rate  # ms per unit of the full frame, once measured
        lo, spent = 0, 0.0
        shown = self._shown_state()
        while True:
            if budget <= 0:
                hi = total
            elif rate is None:
                hi = min(total, lo + FIRST_PIECE_UNITS)
            else:
                hi = min(total, lo + max(1000, int(PIECE_SHARE * budget / max(rate, 1e-9))))
            t1 = time.perf_counter()
            self.renderer.draw(
                loaded, frame, target.fbo, cells=(lo, hi) if lo or hi < total else None
            )
            piece_ms = (time.perf_counter() - t1) * 1000.0
            spent += piece_ms
            if hi > lo:
                r = piece_ms / (hi - lo)
                rate = r if rate is None else 0.5 * rate + 0.5 * r
                self.budget.full_rate = rate
            lo = hi
            if lo >= total:
                break
            self.glfw.poll_events()  # input between the pieces
            now = self._shown_state()
            changed = any(a is not b for a, b in zip(now[:2], shown[:2], strict=True))
            if changed or now[2:] != shown[2:] or self.glfw.window_should_close(self.win):
                self.owed_full = self.dirty = True  # abandoned: the new state is drawn next
                return
            self.dirty = False  # a refresh asked for no more than this frame
            if (fw, fh) != tuple(self.glfw.get_framebuffer_size(self.win)):
                self.dirty = True
                return
        self.level, self.owed_full = "full", False
        self.budget.measured((level.cells, self.samples), spent)
        self._show(target, fw, fh, t0, frame)

    def _shown_state(self) -> tuple:
        """What a frame shows: the state and view (replaced when they change), a screenshot
        asked for, a drag."""
        return (self.state, self.controller.view, self.shot_pending, self.drag is None)

    def _show(
        self,
        target: Target,
        fw: int,
        fh: int,
        t0: float,
        frame: Frame | None = None,
    ) -> None:
        """Copy the frame onto the window, swap, and say what it cost."""
        g = self.glfw
        t1 = time.perf_counter()
        self.surface.present(target.resolve(), fw, fh, target.size)
        self.frame_ms = (time.perf_counter() - t0) * 1000.0  # draw and copy, not vsync
        if self.shot_pending and frame is not None:
            self.shot_pending = False
            self._screenshot(fw, fh)
        g.swap_buffers(self.win)
        target.fbo.use()  # hand moderngl back a binding it knows about
        g.set_window_title(self.win, self.title())
        self.budget.presented((time.perf_counter() - t1) * 1000.0)

    def title(self) -> str:
        name = Path(self.args.input).name if self.args.input else "default scene"
        if self.controller is None:
            return f"viewer: {name} (loading)"
        d = st.describe(
            self.state,
            self.n_lights,
            self.frame_ms,
            self.controller.view.projection,
            level=self.level or None,
            loading="full mesh" if self.loaded is None else "proxies" if self.building else "",
        )
        return f"viewer: {name} | {d}"

    def _screenshot(self, fw: int, fh: int) -> None:
        from viewer.scene.spec import to_toml
        from viewer.surfaces.offscreen import write_png

        alpha = self.scene.render.background is None
        img = self.surface.read(fw, fh, alpha)
        text = to_toml(st.snapshot(self.state, self.scene, self.controller.view, (fw, fh)))
        png, toml = _free_name(Path.cwd())
        _write_text(toml, text)
        write_png(png, img, {"viewer:scene": text, "Software": "viewer show"})
        print(f"{png}\n{toml}", flush=True)

    # ------------------------------------------------------------------ loop

    def loop(self) -> None:
        g = self.glfw
        while not g.window_should_close(self.win):
            self._take_result()
            if self.dirty or (self.owed_full and not self.interacting()):
                self.draw()
            elif self._unmeasured and not self.interacting():
                self.measure_proxy()
            wait = min(POLL_S, self._next_poll - time.monotonic())
            if self._unmeasured or self.dirty:
                wait = 0.0  # an abandoned full frame, or a proxy to measure: after the events
            if self.owed_full and self.drag is None:  # the settle time of scroll and keys
                wait = min(wait, self.last_input + SETTLE_INPUT_S - time.monotonic())
            g.wait_events_timeout(max(1e-3, wait))
            self._poll_files()


def _camera_of(scene: Scene, loaded: Loaded) -> Camera:
    """The scene's camera with its up made concrete (the format's, or --up auto's guess), as
    resolve_frame makes it for `viewer shot`."""
    from viewer.rendering.camera import world_up

    return world_up(scene.camera, [m.path for m in scene.meshes], loaded.bounds)


def _require_display() -> None:
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ViewerError(NO_DISPLAY.format(why=" (DISPLAY and WAYLAND_DISPLAY are unset)"))


def run(args: argparse.Namespace) -> int:
    from viewer.scene import spec as sc
    from viewer.scene.overrides import apply_overrides, as_flags, mesh_overrides, view_overrides

    toml = [Path(args.input)] if args.input and Path(args.input).suffix.lower() == ".toml" else []
    before = _stamp(toml)  # before the scene file is read: an edit from now on reloads
    base = sc.load(args.input)
    with as_flags():  # an error names the flag the user typed
        scene = apply_overrides(
            base,
            shading=args.shading,
            size=args.size,
            samples=args.samples,
            **view_overrides(args),
            **mesh_overrides(args),
        )
    _require_display()
    head = HeadStart(scene)  # the file is read while glfw starts and the window opens
    try:
        import glfw
    except ImportError as e:  # the glfw package is there but not its shared library
        raise ViewerError(NO_DISPLAY.format(why=f" (glfw: {e})")) from None
    glfw.ERROR_REPORTING = "ignore"  # its messages become our one line, below
    if not glfw.init():
        raise ViewerError(NO_DISPLAY.format(why=" (glfw cannot connect to it)"))
    try:
        Window(glfw, scene, args, before, head).loop()
    finally:
        glfw.terminate()
    return 0
