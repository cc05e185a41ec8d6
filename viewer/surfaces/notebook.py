"""The notebook surface: `viewer show` in Jupyter, through a remote-frame-buffer widget.

jupyter_rfb sends the browser's pointer, wheel, key and resize events to the kernel as
dicts and shows the arrays the kernel returns. `View` is the surface-neutral part (no
jupyter_rfb, testable without a browser): the window's `State`, its `Controller` and its
bindings table turn events into a new state and view, and `frame()` draws that with the one
`Renderer` the window and `viewer shot` use, only when something changed (render on demand).
`make_widget` wraps a View in a `RemoteFrameBuffer` subclass, made when first asked for, so
this module imports without jupyter_rfb.

The pixels equal `viewer.render(view.scene_now())`: the state's snapshot scene (terms baked
into the coefficients, the camera explicit), exactly what the window's `S` key writes.
"""

from __future__ import annotations

import dataclasses
from typing import Any, cast

import numpy as np

from viewer.errors import ViewerError
from viewer.rendering.renderer import Renderer
from viewer.scene.overrides import as_scene, keyword_overrides
from viewer.scene.spec import Scene, Vec3
from viewer.surfaces import bindings, commands
from viewer.surfaces import state as st
from viewer.surfaces.controller import Controller

WHEEL_PX_PER_STEP = 100.0  # browsers report a wheel notch as deltaY = 100 (pixel mode)
NAMED = {"Escape": "Esc", "Tab": "Tab", "F12": "F12"}  # DOM key names -> the table's
INSTALL = "viewer.widget needs jupyter_rfb: pip install 'viewer[notebook]'"


class View:
    """Events in, frames out: the window's input handling without a window.

    `handle_event(event)` takes jupyter_rfb's event dicts (`type` resize, pointer_down,
    pointer_move, pointer_up, wheel, key_down) and returns True when the picture changed;
    `frame()` draws the current state and view at the current size (logical size times the
    pixel ratio) and returns (H, W, 3) uint8, or the last frame again if nothing changed."""

    def __init__(self, scene: Any = None, *, renderer: Renderer | None = None, **overrides: Any):
        self._own = renderer is None
        backend = overrides.pop("backend", "auto")
        # Keywords checked as the CLI's flags are, before a context is made (a typo is one line)
        self.scene: Scene = keyword_overrides(as_scene(scene), overrides, "widget")
        # freeze_after=0, as the window: a compile with the values built in takes hundreds
        # of ms on llvmpipe (inside a drag) and its pixels may differ from viewer.render's
        # by a level; every frame then equals viewer.render of the same scene exactly.
        self.renderer = renderer or Renderer(backend=backend, freeze_after=0)
        try:
            self.last = self.renderer.render(self.scene)  # the framing; errors raise here
        except BaseException:
            self.release()
            raise
        last_frame = self.renderer.last_frame
        assert last_frame is not None  # render() just set it
        loaded, frame, _ = last_frame
        r = self.scene.render
        self.size = (r.width, r.height)  # framebuffer pixels
        self.logical = (float(r.width), float(r.height))
        # The resolved camera (its up made concrete), with the scene's own near and far: the
        # controller refits them as the eye moves, as the window's does.
        from viewer.rendering.upright import world_up

        c = self.scene.camera
        up = world_up(c, [m.path for m in self.scene.meshes], loaded.bounds).up
        last_scene = self.renderer.last_scene
        assert last_scene is not None  # render() above set it
        fitted = last_scene.camera  # its up is the view's, not the world's
        up3 = cast(Vec3, tuple(up))  # world_up's up is a 3-vector
        camera = dataclasses.replace(fitted, up=up3, near=c.near, far=c.far)
        self.controller = Controller(camera, loaded.centre, loaded.radius, r.width / r.height)
        # viewer shot's framing, less the scalar bar's room: each frame that draws the bar
        # makes room again (figures.with_room), one without it is not shrunk
        home = dataclasses.replace(frame.view, shrink=None)
        self.controller.home = self.controller.view = home
        # The bar as viewer.render draws it (off unless asked; the window's is on), so the
        # first frame and the state agree and `C`'s first press shows or hides it.
        self.state = dataclasses.replace(st.State.of(self.scene), scalar_bar=r.scalar_bar)
        self.loaded = loaded  # the meshes a click picks on
        self.pressed: tuple[float, float] | None = None  # where button 1 went down
        self.drag: tuple[str, float, float] | None = None
        self.dirty = False
        self.frames_drawn = 1
        self.printed: list[str] = []  # what `H` printed (the widget shows it in its output)

    # ------------------------------------------------------------------ events

    def handle_event(self, event: dict) -> bool:
        kind = event.get("type") or event.get("event_type")
        before = (self.state, self.controller.view, self.size)
        if kind == "resize":
            ratio = float(event.get("ratio", event.get("pixel_ratio", 1.0)) or 1.0)
            w, h = float(event["width"]), float(event["height"])
            fw, fh = max(1, round(w * ratio)), max(1, round(h * ratio))
            if w > 0 and h > 0:
                self.logical, self.size = (w, h), (fw, fh)
                self.controller.resize(fw / fh)
        elif kind == "pointer_down":
            shift = "Shift" in tuple(event.get("modifiers", ()))
            which = {1: "Left", 2: "Right"}.get(event.get("button", 1))
            command = bindings.drag(which, shift) if which else None
            if command is not None:
                self.drag = (command, event["x"], event["y"])
                if which == "Left":
                    self.pressed = (event["x"], event["y"])
        elif kind == "pointer_move" and self.drag is not None:
            self._drag_to(event["x"], event["y"])
        elif kind == "pointer_up":
            # jupyter_rfb throttles moves (20 ms): the release's position ends the drag, so
            # the last stretch of a quick drag is not lost.
            if self.drag is not None and "x" in event and "y" in event:
                self._drag_to(event["x"], event["y"])
                p = self.pressed
                if p is not None and abs(event["x"] - p[0]) + abs(event["y"] - p[1]) < 3:
                    self.pick(event["x"], event["y"])  # a click, as the window's
            self.drag, self.pressed = None, None
        elif kind == "wheel":
            dy = float(event.get("dy", 0.0))
            if dy:
                self.controller.zoom(-dy / WHEEL_PX_PER_STEP)  # wheel forward: deltaY < 0
        elif kind == "key_down":
            key = str(event.get("key", ""))
            mods = "Shift" if "Shift" in tuple(event.get("modifiers", ())) else ""
            self.command(bindings.lookup(NAMED.get(key, key), mods if len(key) > 1 else ""))
        now = (self.state, self.controller.view, self.size)
        # Each command and gesture makes a new state or view object: identity says "changed"
        # (a View holds arrays, which == cannot compare).
        changed = now[0] is not before[0] or now[1] is not before[1] or now[2] != before[2]
        self.dirty = self.dirty or changed
        return changed

    def _drag_to(self, x: float, y: float) -> None:
        assert self.drag is not None  # both callers check it first
        what, x0, y0 = self.drag
        self.drag = (what, x, y)
        if (x, y) == (x0, y0):
            return
        if what == "camera orbit":
            self.controller.orbit(x - x0, y - y0)
        else:
            self.controller.pan(x - x0, y - y0, self.logical[1])

    def pick(self, x: float, y: float) -> None:
        """A click without drag (picking on, `I`): the surface point under (x, y), the
        window's line (rendering/picking.py), kept in `printed` for the widget's output."""
        if not self.state.picking:
            return
        from viewer.rendering.picking import pick

        w, h = self.logical
        got = pick(self.loaded.geometries, self.controller.view, x, y, round(w), round(h))
        self.printed.append(got.line() if got else "pick: no surface under the cursor")

    def command(self, name: str | None) -> None:
        """A command of the bindings table, as the window runs it (surfaces/commands.py);
        no screenshot file and no quit here."""
        if name is not None:
            commands.run(self, name)

    @property
    def n_lights(self) -> int:
        return commands.n_lights(self.scene)

    def screenshot(self) -> None:
        """No file from a widget: `scene_now()` is the scene a screenshot would write."""

    def help(self) -> None:
        self.printed.append(bindings.help_text())

    def quit(self) -> None:
        """A widget is closed by its notebook, not by a key."""

    # ------------------------------------------------------------------ frames

    def scene_now(self) -> Scene:
        """The current state and view as a scene: `viewer.render` of it gives `frame()`."""
        return st.snapshot(self.state, self.scene, self.controller.view, self.size)

    def frame(self) -> np.ndarray:
        if not self.dirty:
            return self.last
        w, h = self.size
        self.controller.resize(w / h)
        view = self.controller.view
        f = st.frame(self.state, self.scene, view)
        self.last = self.renderer.render(
            st.render_scene(self.state, self.scene), frame=f, size=(w, h)
        )
        self.dirty = False
        self.frames_drawn += 1
        return self.last

    def release(self) -> None:
        if self._own:
            self.renderer.release()


_CLASS: list[type] = []


def widget_class() -> type:
    """The RemoteFrameBuffer subclass, made on first use (jupyter_rfb is an optional extra)."""
    if _CLASS:
        return _CLASS[0]
    try:
        from jupyter_rfb import RemoteFrameBuffer
    except ImportError:
        raise ViewerError(INSTALL) from None

    class Widget(RemoteFrameBuffer):
        """viewer's interactive view in a notebook; `.view` holds its state and controller."""

        def __init__(self, view: View, **kw: Any) -> None:
            w, h = view.size
            # The picture's 1 px border (jupyter_rfb's renderview.css, border-box) is inside
            # the CSS size: 2 px more, and the browser asks for frames of the scene's size.
            super().__init__(css_width=f"{w + 2}px", css_height=f"{h + 2}px", **kw)
            self.view = view

        def handle_event(self, event: dict) -> None:
            if self.view.handle_event(event):
                self.request_draw()
            if self.view.printed:  # `H`'s help, a click's pick
                self.print("\n".join(self.view.printed))
                self.view.printed.clear()
            if event.get("type") == "close":
                self.view.release()

        def get_frame(self) -> np.ndarray:
            return self.view.frame()

        def _repr_png_(self) -> bytes:
            """The last view as a PNG, beside the widget's own output: a saved notebook (and
            a viewer without the widget's JavaScript, nbviewer, GitHub) shows the picture."""
            return png_of(self.view.last)

    _CLASS.append(Widget)
    return Widget


def png_of(image: np.ndarray) -> bytes:
    """An (H, W, 3|4) uint8 frame as PNG bytes (the widget's fallback picture)."""
    import io

    from viewer.surfaces.offscreen import encode_png

    f = io.BytesIO()
    encode_png(f, np.ascontiguousarray(image), {"Software": "viewer"}, 6)
    return f.getvalue()


def make_widget(scene: Any = None, *, backend: str = "auto", **overrides: Any) -> Any:
    cls = widget_class()  # before a context is made: a missing extra fails fast
    return cls(View(scene, backend=backend, **overrides))
