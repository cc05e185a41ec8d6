"""`viewer show` of a figure (--grid, --views, a figure file): one window, every panel in
its own rectangle, as `viewer shot` lays them out.

One renderer draws each panel at the panel's size into its offscreen target, with the
panel's own camera controller, and the raw GL blit (surfaces/blit.py) copies it into the
panel's rectangle of the window's back buffer, over a backdrop holding the label strips
(`offscreen.grid_image` of empty panels): the window shows the figure `viewer shot` writes.
The mouse acts on the panel under the cursor (a drag on the panel it began in); keys act
on every panel; `S` writes the whole figure and its figure file. The meshes are read once
at the start, each panel drawn whole: no reload on a file change, no levels of detail.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import ViewerError
from viewer.surfaces import bindings, commands
from viewer.surfaces import state as st

if TYPE_CHECKING:
    from types import ModuleType

    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.scene.panels import Figure
    from viewer.scene.spec import Scene
    from viewer.surfaces.controller import Controller

__all__ = ["FigureWindow", "layout", "run"]


def layout(figure: Figure) -> tuple[tuple[int, int], list[tuple[int, int]]]:
    """((width, height) of the figure's picture, each panel's top-left corner in it), as
    `offscreen.grid_image` places them: row by row from the top left, the label strip (when
    there are labels) under each panel's row."""
    from viewer.scene.figureflags import LABEL_HEIGHT

    w, h = figure.panel_size()
    strip = LABEL_HEIGHT if figure.labels else 0
    corners = [
        ((i % figure.columns) * w, (i // figure.columns) * (h + strip))
        for i in range(len(figure.panels))
    ]
    return (figure.columns * w, figure.rows * (h + strip)), corners


class PanelView:
    """One panel on screen: its scene, its meshes, the keys' state and its own camera; the
    `Host` that surfaces/commands.py runs a key's command on."""

    def __init__(self, owner: FigureWindow, scene: Scene, label: str, loaded: Loaded) -> None:
        from viewer.surfaces.controller import Controller
        from viewer.surfaces.window import camera_of

        self.owner, self.scene, self.label, self.loaded = owner, scene, label, loaded
        self.state = st.State.of(scene)
        r = scene.render
        self.controller: Controller | None = Controller(
            camera_of(scene, loaded),
            loaded.centre,
            loaded.radius,
            r.width / r.height,
            loaded.bounds,
            loaded.points,
        )
        self.samples = r.samples if r.samples > 1 else 0

    @property
    def n_lights(self) -> int:
        return commands.n_lights(self.scene)

    def screenshot(self) -> None:
        self.owner.screenshot()

    def help(self) -> None:
        self.owner.help()

    def quit(self) -> None:
        self.owner.quit()


class FigureWindow:
    """The glfw window of a figure: one renderer, one controller per panel."""

    def __init__(self, glfw: ModuleType, figure: Figure, name: str) -> None:
        from viewer.rendering import contexts
        from viewer.rendering.renderer import Renderer
        from viewer.scene.overrides import naming
        from viewer.surfaces.blit import Blit

        self.glfw, self.figure, self.name = glfw, figure, name
        (fw, fh), self.corners = layout(figure)
        self.size = (fw, fh)
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.SAMPLES, 0)  # MSAA happens in each panel's target
        glfw.window_hint(glfw.ALPHA_BITS, 8)
        glfw.window_hint(glfw.SCALE_TO_MONITOR, False)
        glfw.window_hint(glfw.RESIZABLE, False)  # the panels keep the figure's layout
        self.win = glfw.create_window(fw, fh, f"viewer: {name} (loading)", None, None)
        if not self.win:
            raise ViewerError(
                "cannot open an OpenGL 3.3 core window on this display; "
                "render headless instead: viewer shot SCENE -o out.png"
            )
        glfw.make_context_current(self.win)
        glfw.swap_interval(1)
        self.renderer = Renderer(ctx=contexts.from_window(), freeze_after=0)
        self.surface = Blit(glfw)
        self.panels: list[PanelView] = []
        for panel in figure.panels:
            with naming(panel.scene):
                self.renderer.check_scene(panel.scene)
                loaded = self.renderer.load(panel.scene)
            self.panels.append(PanelView(self, panel.scene, panel.label, loaded))
        self.backdrop = self._backdrop()
        self.dirty, self.shot_pending = True, False
        self.drag: tuple[str, int, float, float] | None = None  # (kind, panel, x, y)
        self.pressed = (0.0, 0.0)
        self._install_callbacks()

    def _backdrop(self) -> moderngl.Framebuffer:
        """The figure without its panels (black cells, the label strips), as a framebuffer
        the blit copies from: `grid_image`'s pixels, so the strips are the shot's."""
        from viewer.surfaces.offscreen import grid_image

        w, h = self.figure.panel_size()
        empty = [np.zeros((h, w, 3), np.uint8)] * len(self.panels)
        labels = [p.label for p in self.panels] if self.figure.labels else None
        img = grid_image(empty, self.figure.columns, self.figure.rows, labels)
        rgba = np.full((*img.shape[:2], 4), 255, np.uint8)
        rgba[..., :3] = img[..., :3]
        ctx = self.renderer.ctx
        tex = ctx.texture(self.size, 4, np.ascontiguousarray(rgba[::-1]).tobytes())
        return ctx.framebuffer([tex])

    # ------------------------------------------------------------------ input

    def _install_callbacks(self) -> None:
        from viewer.surfaces.window import install_callbacks

        install_callbacks(self)  # the same handlers' names; no resize (a fixed-size window)

    def _touch(self) -> None:
        self.dirty = True

    def _to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """Window coordinates -> the figure's pixels (a HiDPI framebuffer is larger)."""
        ww, wh = self.glfw.get_window_size(self.win)
        return x * self.size[0] / (ww or 1), y * self.size[1] / (wh or 1)

    def panel_at(self, x: float, y: float) -> int | None:
        """The panel under window position (x, y), None over a label strip or empty cell."""
        px, py = self._to_pixels(x, y)
        w, h = self.figure.panel_size()
        for i, (cx, cy) in enumerate(self.corners):
            if cx <= px < cx + w and cy <= py < cy + h:
                return i
        return None

    def _on_key(self, _w: object, key: int, _scancode: int, action: int, _mods: int) -> None:
        g = self.glfw
        if action not in (g.PRESS, g.REPEAT):
            return
        name = {g.KEY_TAB: "Tab", g.KEY_ESCAPE: "Esc", g.KEY_F12: "F12"}.get(key)
        if name:
            self.command(bindings.lookup(name))

    def _on_char(self, _w: object, codepoint: int) -> None:
        self.command(bindings.lookup(chr(codepoint)))

    def _on_button(self, _w: object, button: int, action: int, mods: int) -> None:
        g = self.glfw
        x, y = g.get_cursor_pos(self.win)
        if action == g.RELEASE:
            press, self.drag = self.drag, None
            if press is not None and press[0] == "camera orbit":
                if abs(x - self.pressed[0]) + abs(y - self.pressed[1]) < 3:  # a click
                    self._pick(press[1], x, y)
            return
        i = self.panel_at(x, y)
        if i is None:
            return
        self.pressed = (x, y)
        kind = bindings.glfw_drag(g, button, mods)
        if kind is None:
            return
        self.drag = (kind, i, x, y)

    def _pick(self, i: int, x: float, y: float) -> None:
        """A click without drag: the node under the cursor in panel `i`, printed."""
        p = self.panels[i]
        if not p.state.picking or p.controller is None:
            return
        from viewer.rendering.picking import pick

        px, py = self._to_pixels(x, y)
        cx, cy = self.corners[i]
        w, h = self.figure.panel_size()
        got = pick(p.loaded.geometries, p.controller.view, px - cx, py - cy, w, h)
        where = f"panel {i}: "
        print(where + (got.line() if got else "pick: no surface under the cursor"), flush=True)

    def _on_cursor(self, _w: object, x: float, y: float) -> None:
        if self.drag is None:
            return
        kind, i, x0, y0 = self.drag
        self.drag = (kind, i, x, y)
        c = self.panels[i].controller
        assert c is not None
        if kind == "camera orbit":
            c.orbit(x - x0, y - y0)
        else:
            c.pan(x - x0, y - y0, self.glfw.get_window_size(self.win)[1] / self.figure.rows or 1)
        self.dirty = True

    def _on_scroll(self, _w: object, _dx: float, dy: float) -> None:
        x, y = self.glfw.get_cursor_pos(self.win)
        i = self.panel_at(x, y)
        if i is not None and self.panels[i].controller is not None:
            self.panels[i].controller.zoom(dy)  # type: ignore[union-attr]
            self.dirty = True

    # ------------------------------------------------------------------ commands

    def command(self, name: str | None) -> None:
        """A key's command: screenshot, help and quit once, every other on every panel."""
        if name is None:
            return
        if name in ("screenshot", "help", "quit"):
            getattr(self, name)()
            return
        for p in self.panels:
            commands.run(p, name)
        self.dirty = True

    def screenshot(self) -> None:
        self.shot_pending = True
        self.dirty = True

    def help(self) -> None:
        print(bindings.help_text(), flush=True)
        print("a figure: keys act on every panel, the mouse on the panel under it", flush=True)

    def quit(self) -> None:
        self.glfw.set_window_should_close(self.win, True)

    # ------------------------------------------------------------------ drawing

    def draw(self) -> None:
        """Every panel drawn whole at its size and copied into its rectangle."""
        self.dirty = False
        fw, fh = self.size
        w, h = self.figure.panel_size()
        self.surface.copy(self.backdrop, (fw, fh), (0, 0))
        for p, (cx, cy) in zip(self.panels, self.corners, strict=True):
            assert p.controller is not None
            shown = dataclasses.replace(p.loaded, scene=st.render_scene(p.state, p.scene))
            frame = st.frame(p.state, p.scene, p.controller.view)
            target = self.renderer.target(w, h, p.samples)
            self.renderer.draw(shown, frame, target.fbo)
            self.surface.copy(target.resolve(), (w, h), (cx, fh - cy - h))  # GL rows: bottom up
        if self.shot_pending:
            self.shot_pending = False
            self._screenshot()
        self.glfw.swap_buffers(self.win)
        target.fbo.use()  # hand moderngl back a binding it knows about
        self.glfw.set_window_title(self.win, self.title())

    def title(self) -> str:
        p = self.panels[0]
        d = st.describe(
            p.state, p.n_lights, None, p.controller.view.projection if p.controller else ""
        )
        f = self.figure
        return f"viewer: {self.name} | figure {f.columns}x{f.rows} | {d}"

    def _screenshot(self) -> None:
        """The back buffer (the whole figure) as viewer-NNNN.png, and its figure file (every
        panel's state as a scene) as viewer-NNNN.toml: `viewer shot` of it draws the same."""
        from viewer.scene.panels import Panel, figure_to_toml
        from viewer.surfaces import screenshots
        from viewer.surfaces.offscreen import write_png

        size = self.figure.panel_size()
        drawn = []
        for p in self.panels:
            assert p.controller is not None
            drawn.append(Panel(st.snapshot(p.state, p.scene, p.controller.view, size), p.label))
        fig = dataclasses.replace(self.figure, panels=tuple(drawn))
        alpha = any(p.scene.render.background is None for p in self.panels)
        img = self.surface.read(self.size[0], self.size[1], alpha)
        text = figure_to_toml(fig)
        png, toml = screenshots.free_name(Path.cwd())
        screenshots.write_text(toml, text)
        write_png(png, img, {"viewer:scene": text, "Software": "viewer show"})
        print(f"{png}\n{toml}", flush=True)

    # ------------------------------------------------------------------ loop

    def loop(self) -> None:
        g = self.glfw
        while not g.window_should_close(self.win):
            if self.dirty:
                self.draw()
            g.wait_events_timeout(0.5)


def run(figure: Figure, args: argparse.Namespace) -> int:
    """`viewer show` of a figure: the window until Esc or its close button."""
    from viewer.surfaces.window import require_display, start_glfw

    require_display()
    glfw = start_glfw()
    inputs = list(args.input or [])
    name = Path(inputs[0]).name if len(inputs) == 1 else f"{len(inputs) or 1} inputs"
    try:
        FigureWindow(glfw, figure, name).loop()
    finally:
        glfw.terminate()
    return 0
