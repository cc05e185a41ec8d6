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
    from viewer.scene.spec import Scene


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
    write_png(out, img, _text(figure_to_toml(drawn), args), compress_level=1)
    print(describe(out), file=stdout or sys.stdout)
    return 0


def _text(toml: str, args: argparse.Namespace) -> dict[str, str]:
    """A figure PNG's text chunks: its figure file, the command (and a batch item's
    `made-from`, what --resume compares); UTF-8, an undecodable name kept escaped."""
    text = {
        "viewer:scene": toml,
        "viewer:command": shlex.join(getattr(args, "argv", []) or []),
        "Software": "viewer",
    }
    if getattr(args, "made_from", None):
        text["viewer:made-from"] = args.made_from
    return {k: v.encode("utf-8", "backslashreplace").decode("utf-8") for k, v in text.items()}


# --------------------------------------------------------------------------- --shading all

TRIPTYCH = ("flat", "gouraud", "phong")
TRIPTYCH_LABELS = ("flat", "Gouraud", "Phong")
NOT_WITH_ALL = ("depth", "mask", "reference", "diff")


def triptych(scene: Scene) -> Figure:
    """`--shading all`: the 3x1 figure of the three methods, labelled, the scene's render
    size the whole figure's (as `--size` is for every figure)."""
    from viewer.scene.panels import figure_of_scenes

    scenes = [scene.replace(render=dataclasses.replace(scene.render, shading=m)) for m in TRIPTYCH]
    return figure_of_scenes(scenes, (3, 1), None, True, names=list(TRIPTYCH_LABELS))


def shoot_triptych(
    args: argparse.Namespace,
    scene: Scene,
    renderer: Renderer | None = None,
    stdout: TextIO | None = None,
    t_start: float | None = None,
    t_parse: float | None = None,
) -> int:
    """`viewer shot --shading all` (one input, or a batch item with the worker's `renderer`):
    the triptych figure written as every figure is; `--explain` gives the one scene's plan
    of the three methods."""
    import time

    from viewer.errors import warn
    from viewer.files import describe
    from viewer.rendering.renderer import Renderer
    from viewer.rendering.visible import nothing_visible
    from viewer.scene.overrides import naming
    from viewer.scene.panels import figure_to_toml
    from viewer.surfaces.offscreen import write_png

    for flag in NOT_WITH_ALL:
        if getattr(args, flag, None):
            raise ViewerError(f"--{flag}: give one shading method, not all (one picture's)")
    figure = triptych(scene)  # the size checked before a context is made
    r = Renderer(backend=args.backend) if renderer is None else renderer
    sync, r.sync_draw = r.sync_draw, bool(args.explain)  # --explain times the GPU's draw
    try:
        img, drawn = render_figure(figure, renderer=r)
        assert r.last_frame is not None  # render_figure just drew
        loaded, frame = r.last_frame[0], r.last_frame[1]
        spheres = [g.bounding_sphere() for g in loaded.geometries]  # one view for all three
        why = nothing_visible(frame.view, spheres, figure.panels[0].scene.render.height)
        if why is not None:
            warn(why)
        t0 = time.perf_counter()
        out = Path(args.output)
        write_png(out, img, _text(figure_to_toml(drawn), args), compress_level=1)
        r.timings["encode"] = time.perf_counter() - t0
        if args.explain:
            from viewer.rendering.explain import explain

            first = figure.panels[0].scene
            with naming(first):
                loaded = r.load(first)
            if t_parse is not None:
                r.timings["parse"] = t_parse
            if t_start is not None:
                r.timings["total"] = time.perf_counter() - t_start
            print(explain(r, loaded, first, list(TRIPTYCH)), file=stdout or sys.stdout)
    finally:
        r.sync_draw = sync  # a kept renderer (a batch) goes on as it was
        if renderer is None:
            r.release()
    print(describe(out), file=stdout or sys.stdout)
    return 0
