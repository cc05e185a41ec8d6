"""A figure in the notebook widget: `viewer.widget([a, b], grid=(2, 1))`, `views=[...]` or a
figure file (docs/figures.md).

`FigureView` holds one notebook `View` per panel (one renderer for all) and lays their
frames out with `offscreen.grid_image`, as `viewer shot` lays out a figure, so the first
frame is `viewer.render` of the figure. Pointer events go to the panel under the pointer
(a drag stays with the panel it began in; coordinates made the panel's own), keys to every
panel; the figure keeps its size (a resize asks for nothing new). The widget class of
surfaces/notebook.py wraps it as it wraps one View.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from viewer.surfaces.notebook import View

if TYPE_CHECKING:
    from viewer.rendering.renderer import Renderer
    from viewer.scene.panels import Figure

POINTER = ("pointer_down", "pointer_move", "pointer_up", "wheel")


class FigureView:
    """Events in, figures out: `handle_event` (True when the picture changed) and
    `frame()`, the (H, W, 3|4) figure of the panels' current frames."""

    def __init__(
        self, figure: Figure, *, renderer: Renderer | None = None, backend: str = "auto"
    ) -> None:
        from viewer.rendering.renderer import Renderer
        from viewer.surfaces.figurewindow import layout

        self._own = renderer is None
        self.renderer = renderer or Renderer(backend=backend, freeze_after=0)
        self.figure = figure
        self.size, self.corners = layout(figure)
        self.panel_size = figure.panel_size()
        self.panels: list[View] = []
        try:
            for p in figure.panels:
                self.panels.append(View(p.scene, renderer=self.renderer))
        except BaseException:
            self.release()
            raise
        self.labels = [p.label for p in figure.panels] if figure.labels else None
        self.drag: int | None = None  # the panel a drag began in
        self.printed: list[str] = []
        self.last = self._compose()
        self.frames_drawn = 1

    def panel_at(self, x: float, y: float) -> int | None:
        """The panel under (x, y), figure pixels from the top left; None over a strip."""
        w, h = self.panel_size
        for i, (cx, cy) in enumerate(self.corners):
            if cx <= x < cx + w and cy <= y < cy + h:
                return i
        return None

    def _local(self, event: dict, i: int) -> dict:
        cx, cy = self.corners[i]
        out = dict(event)
        if "x" in event and "y" in event:
            out["x"], out["y"] = event["x"] - cx, event["y"] - cy
        return out

    def handle_event(self, event: dict) -> bool:
        kind = event.get("type") or event.get("event_type")
        changed = False
        if kind in POINTER:
            i = self.drag
            if i is None and "x" in event and "y" in event:
                i = self.panel_at(event["x"], event["y"])
            if i is not None and (kind in ("pointer_down", "wheel") or self.drag is not None):
                changed = self.panels[i].handle_event(self._local(event, i))
                self._take_printed(self.panels[i], f"panel {i}: ")
            if kind == "pointer_down" and i is not None:
                self.drag = i
            elif kind == "pointer_up":
                self.drag = None
        elif kind == "key_down":  # every panel; `H` prints its help once
            changed = any([p.handle_event(event) for p in self.panels])
            self._take_printed(self.panels[0], "")
            for p in self.panels[1:]:
                p.printed.clear()
        return changed

    def _take_printed(self, panel: View, prefix: str) -> None:
        self.printed += [prefix + line for line in panel.printed]
        panel.printed.clear()

    def _compose(self) -> np.ndarray:
        from viewer.surfaces.offscreen import grid_image

        images = [p.frame() for p in self.panels]
        return grid_image(images, self.figure.columns, self.figure.rows, self.labels)

    def frame(self) -> np.ndarray:
        if not any(p.dirty for p in self.panels):
            return self.last
        self.last = self._compose()
        self.frames_drawn += 1
        return self.last

    def figure_now(self) -> Figure:
        """The panels' current states and views as a figure: `viewer.render` of each panel's
        scene gives that panel of `frame()`."""
        from viewer.scene.panels import Panel

        panels = tuple(
            Panel(v.scene_now(), p.label)
            for v, p in zip(self.panels, self.figure.panels, strict=True)
        )
        return dataclasses.replace(self.figure, panels=panels)

    def release(self) -> None:
        if self._own:
            self.renderer.release()


def make_figure_widget(figure: Figure, *, backend: str = "auto") -> Any:
    """The notebook widget of a figure (jupyter_rfb's, as `notebook.make_widget`)."""
    from viewer.surfaces.notebook import widget_class

    cls = widget_class()  # before a context is made: a missing extra fails fast
    return cls(FigureView(figure, backend=backend))
