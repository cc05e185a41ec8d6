"""`viewer show`: the glfw window. A surface, events and a camera controller around the
renderer's one draw call; nothing about lighting lives here.

Each frame is `Renderer.draw(loaded, frame, target.fbo)` into an offscreen target of the
framebuffer's size (with the scene's MSAA), blitted 1:1 onto the window (surfaces/blit.py):
the window shows the pixels `viewer shot` writes. It draws only when something changed
(glfw.wait_events); every POLL_S it looks at the files' stamps (surfaces/reload.py) and
reloads in a thread (surfaces/loader.py), so neither a slow load nor a file change blocks
input. Input that arrives during a slow frame is coalesced into the next one. Keys run the
commands every surface shares (surfaces/commands.py); `S` writes a screenshot
(surfaces/screenshots.py). While the camera moves it draws the level of detail that fits
render.frame_budget_ms, and the full frame in pieces when it stops (surfaces/progressive.py).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from viewer.errors import ViewerError
from viewer.files import describe
from viewer.surfaces import bindings, commands
from viewer.surfaces import state as st
from viewer.surfaces.arguments import scene_file, scene_from_args
from viewer.surfaces.blit import Blit
from viewer.surfaces.loader import (
    Built,
    Failed,
    Full,
    HeadStart,
    Loader,
    Preview,
    Proxy,
    Request,
)
from viewer.surfaces.progressive import Progressive
from viewer.surfaces.reload import POLL_S, ReloadWatch, Stamps
from viewer.surfaces.reload import stamps as _stamp

if TYPE_CHECKING:
    from types import ModuleType

    from viewer.geometry.loading import Loaded
    from viewer.rendering.camera import View
    from viewer.rendering.frame import Frame
    from viewer.rendering.lod import Level
    from viewer.rendering.targets import Target
    from viewer.scene.spec import Camera, Scene
    from viewer.surfaces.controller import Controller

__all__ = ["HeadStart", "ReloadWatch", "Window", "add_arguments", "run"]

SETTLE_INPUT_S = 0.2  # scroll and key repeats this far apart are one interaction
NO_DISPLAY = (
    "no display to open a window on{why}; render headless instead: viewer shot SCENE -o out.png"
)


class Shown(NamedTuple):
    """What a frame in pieces shows: new input (any field changed) abandons the frame."""

    state: st.State  # replaced, never mutated, when it changes: compared by identity
    view: View  # likewise
    shot_pending: bool  # a screenshot asked for
    no_drag: bool  # no drag under way (`Window.drag is None`)

    def changed_since(self, before: Shown) -> bool:
        """The state or view replaced, a screenshot asked for, or a drag begun or ended."""
        return (
            self.state is not before.state
            or self.view is not before.view
            or (self.shot_pending, self.no_drag) != (before.shot_pending, before.no_drag)
        )


def add_arguments(p: argparse.ArgumentParser) -> None:
    from viewer.scene.overlayflags import add_overlay_flags
    from viewer.scene.sceneflags import add_scene_flags

    p.add_argument(
        "input",
        nargs="*",
        help="scene .toml or mesh file (default: built-in scene); one file, or several with "
        "--grid (one figure); for a folder, a glob or a manifest, 'viewer shot ... -o DIR' "
        "renders each",
    )
    p.add_argument(
        "--shading",
        choices=["flat", "gouraud", "phong"],
        help="shading method to start with (F, G, P switch it in the window)",
    )
    add_scene_flags(p, "framebuffer size of the window", camera=False)
    add_overlay_flags(p, window=True)


class Window:
    """The glfw surface and its loop: input in, frames out, loads taken as they come."""

    def __init__(
        self,
        glfw: ModuleType,
        scene: Scene,
        args: argparse.Namespace,
        before: Stamps | None = None,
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
        self.surface = Blit(glfw)
        self.samples = r.samples if r.samples > 1 else 0
        self.renderer.check_samples(self.samples)
        self.scene, self.state = scene, st.State.of(scene)
        self.loaded: Loaded | None = None
        self.controller: Controller | None = None
        self.dirty, self.shot_pending = True, False
        self.frame_ms: float | None = None
        self.drag: tuple[str, float, float] | None = None
        self.pressed = (0.0, 0.0)  # where the last button went down: a click or a drag
        self.last_input = -1e9  # the last scroll or key repeat (time.monotonic)
        self.lod = Progressive(self.renderer, self.samples, r.frame_budget_ms)
        self.loader = Loader(
            self.renderer.geometry_cache,
            lambda: scene_from_args(self.args),
            self._watched,
            glfw.post_empty_event,
        )
        self._shown_gen = 0  # the load whose mesh is on screen
        toml = scene_file(args.input)
        first = before if before is not None and len(before) == len(toml) else _stamp(toml)
        self.reload = ReloadWatch(self._watched(scene), time.monotonic())
        self._install_callbacks()
        self._start_load(scene, first, head if head is not None and head.scene is scene else None)

    @property
    def watch(self) -> list[Path]:
        return self.reload.paths

    # ------------------------------------------------------------------ loading

    def _watched(self, scene: Scene) -> list[Path]:
        return scene_file(self.args.input) + [Path(m.path) for m in scene.meshes]

    def _start_load(
        self,
        scene: Scene | None = None,
        toml_before: Stamps | None = None,
        head: HeadStart | None = None,
    ) -> None:
        """A load in the loader's thread; the watch knows one runs."""
        req = Request(
            scene,
            list(self.reload.paths),
            len(scene_file(self.args.input)),
            toml_before,
            head,
            first=self.loaded is None,
        )
        self.reload.started()
        self.loader.start(req)

    def _take_results(self) -> None:
        for res in self.loader.take():
            if isinstance(res, (Full, Failed)):
                self._take_full(res)
            elif isinstance(res, Proxy) and res.gen == self._shown_gen:
                self.lod.add(res.level)
                self.dirty = self.dirty or self.lod.level != "full"
            elif isinstance(res, Preview) and self.loaded is None:
                self._take_preview(res.scene, res.level)
            elif isinstance(res, Built) and res.gen == self._shown_gen:
                self.lod.building = False
                if self.controller is not None:
                    self.glfw.set_window_title(self.win, self.title())

    def _take_preview(self, scene: Scene, level: Level) -> None:
        """The coarse proxy of the first load: a picture before the full mesh is ready."""
        self.scene, self.lod.preview = scene, level
        self._make_controller(scene, level.loaded)
        self.dirty = True

    def _make_controller(self, scene: Scene, loaded: Loaded) -> None:
        from viewer.surfaces.controller import Controller

        fw, fh = self.glfw.get_framebuffer_size(self.win)
        self.controller = Controller(
            camera_of(scene, loaded),
            loaded.centre,
            loaded.radius,
            fw / fh if fw and fh else scene.render.width / scene.render.height,
            loaded.bounds,
            loaded.points,
        )

    def _take_full(self, res: Full | Failed) -> None:
        self.loader.job = None
        again = self.reload.finished(res.paths, res.before, time.monotonic())
        if isinstance(res, Failed):
            err = res.error
            if self.loaded is None:
                raise err  # the first load: nothing to show, exit 2 with the one line
            why = (
                str(err)
                if isinstance(err, ViewerError)
                else f"{self.watch[0]}: {type(err).__name__}: {err}"
            )
            print(f"viewer show: error: {describe(str(why))}", file=sys.stderr, flush=True)
        else:
            scene, loaded = res.scene, res.loaded
            first = self.loaded is None
            self.scene, self.loaded = scene, loaded
            self.renderer.forget_unused(loaded)
            self._shown_gen = res.gen
            self.lod.reset(scene.render.frame_budget_ms)
            c = self.controller
            if first and (c is None or c.view is c.home):
                self._make_controller(scene, loaded)  # the framing itself: shot's pixels
            else:  # a reload, or the preview's controller has moved: keep its view
                assert c is not None
                if not first:
                    self.state = self.state.reloaded(scene)
                c.rebound(
                    camera_of(scene, loaded),
                    loaded.centre,
                    loaded.radius,
                    loaded.bounds,
                    loaded.points,
                )
                if not first:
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
        install_callbacks(self)
        self.glfw.set_framebuffer_size_callback(self.win, self._on_resize)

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
        x, y = g.get_cursor_pos(self.win)
        if action == g.RELEASE:
            press, self.drag = self.drag, None
            if press is not None and press[0] == "camera orbit" and self.state.picking:
                if abs(x - self.pressed[0]) + abs(y - self.pressed[1]) < 3:  # a click
                    self._pick(x, y)
            return
        self.pressed = (x, y)
        kind = bindings.glfw_drag(g, button, mods)
        if kind is None:
            return
        self.drag = (kind, x, y)

    def _pick(self, x: float, y: float) -> None:
        """A click without drag: the node under the cursor, printed (rendering/picking.py)."""
        if self.loaded is None or self.controller is None:
            return
        from viewer.rendering.picking import pick

        ww, wh = self.glfw.get_window_size(self.win)
        got = pick(self.loaded.geometries, self.controller.view, x, y, ww or 1, wh or 1)
        print(got.line() if got else "pick: no surface under the cursor", flush=True)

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

    # ------------------------------------------------------------------ commands

    def command(self, name: str | None) -> None:
        """A command of the bindings table (surfaces/commands.py, shared with the notebook);
        all but help and quit change what the window shows."""
        if name is None:
            return
        commands.run(self, name)
        if name not in ("help", "quit"):
            self.dirty = True

    @property
    def n_lights(self) -> int:
        return commands.n_lights(self.scene)

    def screenshot(self) -> None:
        self.shot_pending = True  # taken when the next full frame is on the back buffer

    def help(self) -> None:
        print(bindings.help_text(), flush=True)
        print(f"state: {self.title().split(' | ', 1)[-1]}", flush=True)

    def quit(self) -> None:
        self.glfw.set_window_should_close(self.win, True)

    # ------------------------------------------------------------------ drawing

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
        cand = self.lod.pick(self.loaded, self.interacting())
        level, samples = cand
        if level.full and samples == self.samples:
            self._draw_full(level, fw, fh, t0)
            return
        loaded = self.lod.view_loaded(level.loaded, self.state, self.scene)
        frame = self.lod.frame(self.state, self.scene, self.controller.view)
        target = self.lod.draw_moving(cand, loaded, frame, (fw, fh), t0)
        self.lod.owed_full = self.loaded is not None  # the preview: the full mesh is coming
        self._show(target, fw, fh, t0)

    def measure_proxy(self) -> None:
        """Measure a proxy not drawn yet, offscreen: the budget then knows it before a drag."""
        fw, fh = self.glfw.get_framebuffer_size(self.win)
        if not self.lod.unmeasured or self.controller is None or not fw or not fh:
            return
        self.lod.measure_one(self.state, self.scene, self.controller.view, fw, fh)

    def _draw_full(self, level: Level, fw: int, fh: int, t0: float) -> None:
        """The full frame in pieces that fit the budget, input handled between them; new
        input (a drag, a key) abandons it: the next frame starts from the new state."""
        assert self.controller is not None
        frame = self.lod.frame(self.state, self.scene, self.controller.view)
        loaded = self.lod.view_loaded(level.loaded, self.state, self.scene)
        shown = self._shown_state()

        def between() -> bool:
            self.glfw.poll_events()  # input between the pieces
            if self._shown_state().changed_since(shown) or self.glfw.window_should_close(self.win):
                self.lod.owed_full = self.dirty = True  # abandoned: the new state is next
                return True
            self.dirty = False  # a refresh asked for no more than this frame
            if (fw, fh) != tuple(self.glfw.get_framebuffer_size(self.win)):
                self.dirty = True
                return True
            return False

        target = self.lod.draw_full(level, loaded, frame, (fw, fh), between)
        if target is not None:
            self._show(target, fw, fh, t0, frame)

    def _shown_state(self) -> Shown:
        """What a frame shows now (`Shown`: the state, the view, a screenshot asked for,
        whether no drag is under way)."""
        assert self.controller is not None
        return Shown(self.state, self.controller.view, self.shot_pending, self.drag is None)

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
        self.lod.budget.presented((time.perf_counter() - t1) * 1000.0)

    def title(self) -> str:
        name = Path(self.args.input).name if self.args.input else "default scene"
        if self.controller is None:
            return f"viewer: {name} (loading)"
        lod = self.lod
        d = st.describe(
            self.state,
            self.n_lights,
            self.frame_ms,
            self.controller.view.projection,
            level=lod.level or None,
            loading="full mesh" if self.loaded is None else "proxies" if lod.building else "",
        )
        return f"viewer: {name} | {d}"

    def _screenshot(self, fw: int, fh: int) -> None:
        from viewer.surfaces import screenshots

        assert self.controller is not None
        img = self.surface.read(fw, fh, self.scene.render.background is None)
        screenshots.save(img, self.state, self.scene, self.controller.view, (fw, fh))

    # ------------------------------------------------------------------ loop

    def loop(self) -> None:
        g, lod = self.glfw, self.lod
        while not g.window_should_close(self.win):
            self._take_results()
            if self.dirty or (lod.owed_full and not self.interacting()):
                self.draw()
            elif lod.unmeasured and not self.interacting():
                self.measure_proxy()
            wait = min(POLL_S, self.reload.next_poll - time.monotonic())
            if lod.unmeasured or self.dirty:
                wait = 0.0  # an abandoned full frame, or a proxy to measure: after the events
            if lod.owed_full and self.drag is None:  # the settle time of scroll and keys
                wait = min(wait, self.last_input + SETTLE_INPUT_S - time.monotonic())
            g.wait_events_timeout(max(1e-3, wait))
            self._poll_files()


def camera_of(scene: Scene, loaded: Loaded) -> Camera:
    """The scene's camera with its up made concrete (the format's, or --up auto's guess), as
    resolve_frame makes it for `viewer shot`; the figure window's panels start from it too."""
    from viewer.rendering.upright import world_up

    return world_up(scene.camera, [m.path for m in scene.meshes], loaded.bounds)


def install_callbacks(host: Any) -> None:
    """A window's input callbacks (`host`: a Window or a figure's window, each with glfw,
    win and the _on_* handlers); a refresh only marks it dirty."""
    g, w = host.glfw, host.win
    g.set_key_callback(w, host._on_key)
    g.set_char_callback(w, host._on_char)
    g.set_mouse_button_callback(w, host._on_button)
    g.set_cursor_pos_callback(w, host._on_cursor)
    g.set_scroll_callback(w, host._on_scroll)
    g.set_window_refresh_callback(w, lambda _w: host._touch())


def require_display() -> None:
    """A ViewerError (one line) before any work where no display is named: the mesh and
    figure windows both refuse the same way."""
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise ViewerError(NO_DISPLAY.format(why=" (DISPLAY and WAYLAND_DISPLAY are unset)"))


def start_glfw() -> ModuleType:
    """The glfw module, initialised, or a ViewerError (one line) where its library is missing
    or it cannot connect to the display; the caller calls glfw.terminate() at the end."""
    try:
        import glfw
    except ImportError as e:  # the glfw package is there but not its shared library
        raise ViewerError(NO_DISPLAY.format(why=f" (glfw: {e})")) from None
    glfw.ERROR_REPORTING = "ignore"  # its messages become our one line, below
    if not glfw.init():
        raise ViewerError(NO_DISPLAY.format(why=" (glfw cannot connect to it)"))
    return glfw


def run(args: argparse.Namespace) -> int:
    before = _stamp(scene_file(args.input))  # before the scene file is read: edits reload
    scene = scene_from_args(args)
    require_display()
    head = HeadStart(scene)  # the file is read while glfw starts and the window opens
    glfw = start_glfw()
    try:
        Window(glfw, scene, args, before, head).loop()
    finally:
        glfw.terminate()
    return 0
