"""The library's notebook and animation pieces: turntables, snapshots with their passes
(depth, normals, mask), and the Jupyter widget. Front door, beside api.py's `render`."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from viewer.rendering.renderer import Renderer
from viewer.scene.spec import Scene

if TYPE_CHECKING:
    from viewer.rendering.passes import Passes

__all__ = ["turntable", "snapshot", "Snapshot", "depth", "normals", "mask", "widget"]


def _turn_about(axis: np.ndarray, angle: float, v: np.ndarray) -> np.ndarray:
    """`v` turned by `angle` (radians, right-handed) about the unit `axis` (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)


def turntable(
    scene: Any = None,
    frames: int = 36,
    *,
    degrees: float = 360.0,
    renderer: Renderer | None = None,
    backend: str = "auto",
    **overrides: Any,
) -> Iterator[np.ndarray]:
    """Yield `frames` images of the eye turning about the scene's up axis through the target.

    Frame 0 is `render(scene, **overrides)`; frame k has the eye turned by k * degrees /
    frames (right-handed about up, so the model seems to turn the other way) and is
    `render(scene, eye=..., target=..., up=..., **overrides)` of that eye, near and far fitted
    again. 360 degrees never repeats frame 0: the animation loops. The scene's lights stay
    where it puts them; the default lights follow the eye. One context for all the frames
    (`renderer`, or one made and released here).
    """
    if isinstance(frames, bool) or int(frames) != frames or frames < 1:
        from viewer.errors import ViewerError

        raise ViewerError(f"turntable: frames must be an integer >= 1, got {frames!r}")
    own = renderer is None
    r = Renderer(backend=backend) if renderer is None else renderer
    try:
        from viewer.scene.overrides import as_scene, keyword_overrides

        # One Scene for every frame: the turned ones then only move its camera (render()
        # frames them without remaking the scene).
        scene = keyword_overrides(as_scene(scene), dict(overrides), "turntable")
        yield r.render(scene)
        from viewer.rendering.upright import world_up

        last_scene, last_frame = r.last_scene, r.last_frame
        assert last_scene is not None and last_frame is not None  # render() just set them
        cam = last_scene.camera  # its up is the view's (square to the view direction)
        loaded = last_frame[0]
        spec = loaded.scene.camera
        axis = world_up(spec, [m.path for m in loaded.scene.meshes], loaded.bounds).up
        eye, target = np.asarray(cam.eye, np.float64), np.asarray(cam.target, np.float64)
        up = np.asarray(axis, np.float64)
        up = up / np.linalg.norm(up)
        for k in range(1, int(frames)):
            angle = np.radians(degrees) * k / frames
            turned = target + _turn_about(up, angle, eye - target)
            yield r.render(scene, eye=tuple(turned), target=tuple(target), up=tuple(up))
    finally:
        if own:
            r.release()


class Snapshot:
    """One render with the scene it was drawn with; shows itself inline in notebooks.

    `.array`: (H, W, 3) uint8 (4 channels with background "none"); `.scene`: the resolved
    scene (`Renderer.last_scene`: fitted camera and lights explicit, re-renders the same
    pixels); `.passes`: depth, normals and mask of the same frame (None if not asked for).
    """

    def __init__(self, array: np.ndarray, scene: Scene, passes: Passes | None = None) -> None:
        self.array, self.scene, self.passes = array, scene, passes

    @property
    def depth(self) -> np.ndarray:
        return self._passes().depth

    @property
    def normal(self) -> np.ndarray:
        return self._passes().normal

    @property
    def mask(self) -> np.ndarray:
        return self._passes().mask

    def _passes(self) -> Passes:
        if self.passes is None:
            from viewer.errors import ViewerError

            raise ViewerError("snapshot: made with passes=False; no depth, normal or mask")
        return self.passes

    def _repr_png_(self) -> bytes:
        import io

        from viewer.surfaces.offscreen import encode_png

        f = io.BytesIO()
        encode_png(f, np.ascontiguousarray(self.array), {"Software": "viewer"}, 1)
        return f.getvalue()

    def save(
        self,
        path: str | Path | None = None,
        *,
        depth: str | Path | None = None,
        normal: str | Path | None = None,
        mask: str | Path | None = None,
    ) -> None:
        """Write the colour PNG (its scene in the text chunks, as `viewer shot` does) and
        the passes asked for, each to its own path, as `viewer shot --depth ...` writes them.
        Meshes given in memory are written beside the first path as PLY
        (`<stem>-mesh-<i>.ply`, as `viewer.save_scene` does), so the PNG's scene names them."""
        from viewer.api import with_mesh_files
        from viewer.scene.spec import to_toml
        from viewer.surfaces import maps
        from viewer.surfaces.offscreen import write_png

        wanted = {"depth": depth, "normal": normal, "mask": mask}
        for kind, p in wanted.items():
            if p is not None:
                maps.check_pass_path(kind, p)
        if path is not None and Path(path).suffix.lower() != ".png":
            from viewer.errors import ViewerError

            raise ViewerError(f"{path}: the output must be a .png file")
        passes = self._passes() if any(wanted.values()) else None
        first = next((Path(p) for p in (path, depth, normal, mask) if p is not None), None)
        if first is None:
            return
        scene = self.scene
        if any(m.data is not None for m in scene.meshes):
            scene = with_mesh_files(scene, first)
        text = {"viewer:scene": to_toml(scene), "Software": "viewer"}
        if path is not None:
            write_png(path, self.array, text, compress_level=1)
        for kind, p in wanted.items():
            if p is not None:
                assert passes is not None  # read above when any pass path is given
                maps.WRITERS[kind](p, passes, text)

    def __repr__(self) -> str:
        h, w = self.array.shape[:2]
        return f"<viewer.Snapshot {w}x{h} {self.scene.render.shading}>"


def snapshot(
    scene: Any = None,
    *,
    passes: bool = True,
    renderer: Renderer | None = None,
    backend: str = "auto",
    **overrides: Any,
) -> Snapshot:
    """`render` that keeps what it drew: `.array`, `.scene`, and (unless passes=False) the
    frame's depth, normals and mask (`.depth`, `.normal`, `.mask`; rendering/passes.py).
    In a notebook it shows itself as the image."""
    from viewer.rendering.passes import draw_passes

    own = renderer is None
    r = Renderer(backend=backend) if renderer is None else renderer
    try:
        img = r.render(scene, **overrides)
        last_frame = r.last_frame
        assert last_frame is not None  # render() just set it
        loaded, frame, _ = last_frame
        extra = draw_passes(r, loaded, frame) if passes else None
        last_scene = r.last_scene
        assert last_scene is not None  # render() just set it
        return Snapshot(img, last_scene, extra)
    finally:
        if own:
            r.release()


def depth(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W) float32 distance from the eye along the view axis; inf where nothing is."""
    return snapshot(scene, **kw).depth


def normals(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W, 3) float32 view-space shading normal (flat: cell, else node); 0 where nothing."""
    return snapshot(scene, **kw).normal


def mask(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W) bool: True where a cell covers the pixel."""
    return snapshot(scene, **kw).mask


def widget(
    scene: Any = None,
    *,
    backend: str = "auto",
    grid: tuple[int, int] | None = None,
    views: list[str] | None = None,
    labels: bool = False,
    static: bool = False,
    **overrides: Any,
) -> Any:
    """An interactive view in Jupyter (a jupyter_rfb remote-frame-buffer widget): the same
    Renderer, controller and key bindings as `viewer show`; frames drawn on demand. A
    figure (`grid=` with a list of scenes, `views=`, or a figure file) as `viewer.render`
    makes it: one widget of its panels, the pointer acting on the panel under it.
    `static=True`: the exported page instead (no kernel needed: a saved notebook keeps it),
    with the shot's PNG as its fallback (surfaces/staticview.py); one scene, not a figure."""
    from viewer.errors import SceneError
    from viewer.scene.figureflags import has_panels

    if static:
        if grid is not None or views is not None or labels:
            raise SceneError("widget(static=True): one scene (a figure's panels are not exported)")
        from viewer.surfaces.staticview import static_view

        return static_view(scene, backend=backend, **overrides)
    figure = None
    if grid is not None or views is not None:
        from viewer.figure import api_figure

        figure = api_figure(scene, grid, views, labels, overrides)
    elif isinstance(scene, (str, os.PathLike)) and has_panels(Path(scene)):
        if overrides or labels:
            raise SceneError(f"widget(): {scene}: a figure file takes no keywords")
        from viewer.scene.panels import load_figure

        figure = load_figure(Path(scene))
    elif labels:
        raise SceneError("widget(): labels: only with grid= or views= (a figure's panels)")
    if figure is not None:
        from viewer.surfaces.notebookfigure import make_figure_widget

        return make_figure_widget(figure, backend=backend)
    from viewer.surfaces.notebook import make_widget

    return make_widget(scene, backend=backend, **overrides)
