"""Figures of several panels (scene/panels.py) drawn into one picture: `viewer shot --grid`,
`--views` and figure files, and `viewer.render([...], grid=...)` / `views=[...]`.

Each panel is a whole scene drawn at the panel's size with the one renderer, so a panel
cropped from the figure is the very image `viewer.render(panel.scene)` gives; the pieces
are laid out by `surfaces.offscreen.grid_image`, the `--shading all` triptych's layout.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from viewer.errors import SceneError, ViewerError

if TYPE_CHECKING:
    from viewer.rendering.renderer import Renderer
    from viewer.scene.panels import Figure


def render_figure(
    figure: Figure, renderer: Renderer | None = None, backend: str = "auto", say_empty: bool = False
) -> tuple[np.ndarray, Figure]:
    """(pixels, the figure drawn: each panel's scene with its fitted camera and lights
    explicit, so it re-renders to the same pixels). One context for every panel.
    `say_empty`: a warning line for each panel in which nothing can show (as `viewer shot`
    gives for one scene)."""
    from viewer.rendering.renderer import Renderer
    from viewer.scene.overrides import naming
    from viewer.scene.panels import Panel
    from viewer.surfaces.offscreen import grid_image

    own = renderer is None
    r = Renderer(backend=backend) if renderer is None else renderer
    images, drawn = [], []
    try:
        for panel in figure.panels:
            with naming(panel.scene):
                images.append(r.render(panel.scene))
            last, last_frame = r.last_scene, r.last_frame
            assert last is not None and last_frame is not None  # render() just set them
            drawn.append(Panel(last, panel.label))
            if say_empty:
                _say_if_empty(len(drawn) - 1, last_frame[0], last_frame[1], last)
    finally:
        if own:
            r.release()
    labels = [p.label for p in figure.panels] if figure.labels else None
    img = grid_image(images, figure.columns, figure.rows, labels)
    return img, dataclasses.replace(figure, panels=tuple(drawn))


def _say_if_empty(i: int, loaded: Any, frame: Any, scene: Any) -> None:
    from viewer.errors import warn
    from viewer.rendering.visible import nothing_visible

    spheres = [g.bounding_sphere() for g in loaded.geometries]
    why = nothing_visible(frame.view, spheres, scene.render.height)
    if why is not None:
        warn(f"panel {i}: {why}")


def api_figure(
    scene: Any, grid: Any, views: Any, labels: bool, overrides: dict[str, Any]
) -> Figure:
    """`viewer.render`'s figure: `views=[...]` of one scene, or a list of scenes with
    `grid=(cols, rows)`; the keywords over every panel, `size=` the whole figure's."""
    from viewer.scene.overrides import as_scene, keyword_overrides
    from viewer.scene.panels import check_grid, figure_of_scenes, figure_of_views

    shape = None
    if grid is not None:
        if not isinstance(grid, (tuple, list)) or len(grid) != 2:
            raise SceneError(f"render(): grid: expected (columns, rows), got {grid!r}")
        shape = check_grid(grid[0], grid[1], "render(): grid")
    if views is not None:
        if "view" in overrides or "eye" in overrides:
            raise SceneError("render(): views: not with view= or eye= (each panel's is named)")
        if isinstance(views, str) or not all(isinstance(v, str) for v in views):
            raise SceneError(f"render(): views: expected a list of view names, got {views!r}")
        from viewer.scene.panels import views_flag

        one = keyword_overrides(as_scene(scene), dict(overrides))
        return figure_of_views(one, views_flag(",".join(views)), shape, None, labels)
    if not isinstance(scene, (list, tuple)) or not scene:
        raise SceneError("render(): grid: expected a list of scenes (one per panel)")
    scenes = [keyword_overrides(as_scene(s), dict(overrides)) for s in scene]
    return figure_of_scenes(scenes, shape, None, labels)


# --------------------------------------------------------------------------- viewer shot


REFUSED = ("depth", "normal", "mask", "turntable", "reference", "diff", "explain", "fps")


def figure_from_args(args: argparse.Namespace) -> Figure:
    """The figure a `viewer shot` command line names, its flags over every panel."""
    from viewer.scene import spec as sc
    from viewer.scene.panels import (
        check_fits,
        figure_of_scenes,
        figure_of_views,
        has_panels,
        load_figure,
        panel_size,
        parse_grid,
        sized,
        views_flag,
    )
    from viewer.surfaces.arguments import scene_from_args

    for flag in REFUSED:
        if getattr(args, flag, None):
            raise ViewerError(
                f"--{flag.replace('_', '-')}: not with a figure (--grid, --views, "
                "[[panel]]): one picture of several scenes"
            )
    if args.shading == "all":
        raise ViewerError("--shading all: not with a figure (the triptych is its own 3x1 grid)")
    grid = parse_grid(args.grid) if args.grid else None
    inputs = list(args.input or [])
    labels = bool(args.panel_labels)
    if args.views:
        views = views_flag(args.views)
        if len(inputs) > 1:
            raise ViewerError("--views: one input (its panels are its views)")
        if getattr(args, "view", None) or getattr(args, "eye", None):
            flag = "--view" if getattr(args, "view", None) else "--eye"
            raise ViewerError(f"--views: not with {flag} (each panel's view is named)")
        if inputs and has_panels(inputs[0]):
            raise ViewerError(f"--views: not with a figure file ({inputs[0]} has its panels)")
        one = scene_from_args(args, sc.load(inputs[0] if inputs else None))
        return figure_of_views(one, views, grid, args.size, labels)
    if len(inputs) == 1 and has_panels(inputs[0]):
        fig = load_figure(inputs[0])
        cols, rows = grid or (fig.columns, fig.rows)
        check_fits(len(fig.panels), cols, rows)
        width, height = args.size or (fig.width, fig.height)
        labels = fig.labels if args.panel_labels is None else labels
        w, h = panel_size(width, height, cols, rows, labels)
        panels = tuple(
            dataclasses.replace(p, scene=sized(scene_from_args(args, p.scene), w, h))
            for p in fig.panels
        )
        return dataclasses.replace(
            fig, panels=panels, columns=cols, rows=rows, width=width, height=height, labels=labels
        )
    scenes = [scene_from_args(args, sc.load(x)) for x in inputs or [None]]
    for x in inputs:
        if has_panels(x):
            raise ViewerError(f"{x}: a figure file is a figure of its own, not one panel")
    return figure_of_scenes(scenes, grid, args.size, labels)


def shoot_figure(args: argparse.Namespace, stdout: TextIO | None = None) -> int:
    """`viewer shot` of a figure: one PNG, its figure file in the text chunk (every panel's
    scene resolved), so `viewer shot` of that file draws the same pixels."""
    from viewer.files import describe
    from viewer.scene.overrides import check_meshes
    from viewer.scene.panels import figure_to_toml
    from viewer.surfaces.offscreen import write_png

    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise ViewerError(f"{out}: the output must be a .png file")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise ViewerError(f"{out}: the output folder {folder} does not exist")
    figure = figure_from_args(args)
    for panel in figure.panels:
        check_meshes(panel.scene)  # before a context is made: a missing mesh fails fast
    img, drawn = render_figure(figure, backend=args.backend, say_empty=True)
    text = {
        "viewer:scene": figure_to_toml(drawn),
        "viewer:command": shlex.join(getattr(args, "argv", []) or []),
        "Software": "viewer",
    }
    text = {k: v.encode("utf-8", "backslashreplace").decode("utf-8") for k, v in text.items()}
    write_png(out, img, text, compress_level=1)
    print(describe(out), file=stdout or sys.stdout)
    return 0
