"""Figures: several panels in one picture, each panel a whole scene (docs/figures.md).

A `Figure` is its panels (each a `Scene` of its own, drawn at the panel's size, with an
optional label) laid out COLSxROWS, row by row from the top left, and the figure's size.
Panel sizes come from integer division of the figure's size: `panel_size`. A figure comes
from a figure file's `[[panel]]` tables (`load_figure`), from several scenes
(`figure_of_scenes`) or from one scene seen from several named views (`figure_of_views`),
and goes back to TOML (`figure_to_toml`) that `load_figure` reads to the same figure.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from viewer.errors import SceneError
from viewer.scene import spec as sc
from viewer.scene.figureflags import LABEL_HEIGHT, has_panels

__all__ = ["LABEL_HEIGHT", "Figure", "Panel", "has_panels", "load_figure", "figure_to_toml"]
PANEL_KEYS = (
    "mesh",
    "camera",
    "material",
    "ambient",
    "light",
    "render",
    "label",
    "view",
    "shading",
)
GRID_KEYS = ("columns", "rows", "labels")
MERGED = ("camera", "material", "ambient", "render")  # a panel's keys over the file's


@dataclass(frozen=True)
class Panel:
    """One panel: a whole scene (its render size is the panel's) and the text under it."""

    scene: sc.Scene
    label: str = ""


@dataclass(frozen=True)
class Figure:
    """Panels laid out `columns` x `rows`, row by row from the top left, in a figure of
    `width` x `height` pixels (the panels' share of it: `panel_size`)."""

    panels: tuple[Panel, ...]
    columns: int
    rows: int
    width: int
    height: int
    labels: bool = False

    def panel_size(self) -> tuple[int, int]:
        return panel_size(self.width, self.height, self.columns, self.rows, self.labels)


def parse_grid(text: str, where: str = "--grid") -> tuple[int, int]:
    """ "COLSxROWS" -> (columns, rows), each an integer >= 1; else one line naming `where`."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if m is None:
        raise SceneError(f"{where}: expected COLSxROWS (e.g. 2x1), got {text!r}")
    cols, rows = int(m.group(1)), int(m.group(2))
    return check_grid(cols, rows, where)


def check_grid(cols: Any, rows: Any, where: str) -> tuple[int, int]:
    """(columns, rows), each an integer in 1..64; else one line naming `where`."""
    for name, v in (("columns", cols), ("rows", rows)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 64:
            raise SceneError(f"{where}: {name} must be an integer in 1..64, got {v!r}")
    return cols, rows


def panel_size(width: int, height: int, cols: int, rows: int, labels: bool) -> tuple[int, int]:
    """A panel's (width, height) in a `width` x `height` figure: width // cols, and
    height // rows less the label strip when there are labels. The remainder (at most
    cols - 1 columns at the right and rows - 1 rows at the bottom) is left out: the figure
    is cols * w wide and rows * (h + strip) high, so that every panel has the same size."""
    w = width // cols
    h = height // rows - (LABEL_HEIGHT if labels else 0)
    if w < 1 or h < 1:
        strip = f" and a {LABEL_HEIGHT}-pixel label strip" if labels else ""
        raise SceneError(
            f"--size: {width}x{height} is too small for a {cols}x{rows} grid{strip} "
            f"(a panel would be {w}x{h})"
        )
    return w, h


def check_fits(n: int, cols: int, rows: int, where: str = "--grid") -> None:
    """A grid with room for `n` panels; else one line."""
    if n > cols * rows:
        room = cols * rows
        held = f"{room} panel" + ("s" if room != 1 else "")
        raise SceneError(f"{where}: a {cols}x{rows} grid holds {held}, not {n}")


def sized(scene: sc.Scene, w: int, h: int) -> sc.Scene:
    """`scene` drawn at the panel's size."""
    return scene.replace(render=dataclasses.replace(scene.render, width=w, height=h))


def default_label(scene: sc.Scene) -> str:
    """A panel's label when it gives none: its view when named, else its first mesh's file."""
    if scene.camera.eye is None and scene.camera.view != "auto":
        return scene.camera.view
    return Path(scene.meshes[0].path).name if scene.meshes else ""


def figure_of_scenes(
    scenes: list[sc.Scene],
    grid: tuple[int, int] | None,
    size: tuple[int, int] | None = None,
    labels: bool = False,
    names: list[str] | None = None,
) -> Figure:
    """Several scenes, one panel each (default grid: one row); `size`: the figure's (else
    the first scene's render size)."""
    cols, rows = grid if grid is not None else (len(scenes), 1)
    check_fits(len(scenes), cols, rows)
    width, height = size or (scenes[0].render.width, scenes[0].render.height)
    w, h = panel_size(width, height, cols, rows, labels)
    texts = names or [default_label(s) for s in scenes]
    panels = tuple(Panel(sized(s, w, h), t) for s, t in zip(scenes, texts, strict=True))
    return Figure(panels, cols, rows, width, height, labels)


def views_flag(text: str) -> list[str]:
    """`--views front,top,iso` -> the view names, each one of the scene's."""
    views = [v.strip() for v in text.split(",")]
    for v in views:
        if v not in sc.VIEW_NAMES:
            raise SceneError(f"--views: expected names from {', '.join(sc.VIEW_NAMES)}, got {v!r}")
    return views


def figure_of_views(
    scene: sc.Scene,
    views: list[str],
    grid: tuple[int, int] | None = None,
    size: tuple[int, int] | None = None,
    labels: bool = False,
) -> Figure:
    """One scene from several named views (the eye framed for each), one panel each."""
    if scene.camera.eye is not None:
        raise SceneError("--views: the scene places its eye; each panel's view is named")
    scenes = [scene.replace(camera=dataclasses.replace(scene.camera, view=v)) for v in views]
    return figure_of_scenes(scenes, grid, size, labels, names=list(views))


# --------------------------------------------------------------------------- figure files


def load_figure(path: str | Path) -> Figure:
    """A figure file: the scene file's tables (the panels' defaults; [render] width and
    height the figure's size), a [grid] table (columns, rows, labels) and [[panel]] tables,
    each with the scene keys (its own mesh list, camera, ... merged over the file's) and
    `label`, `view`, `shading`. Errors name the file and the panel."""
    from viewer.files import installed

    p = Path(path)
    data = dict(sc.read_toml(p))
    name = str(p)
    c = sc._Ctx(name)
    raw_panels = data.pop("panel", None)
    grid = c.table(data.pop("grid", {}), "grid", GRID_KEYS)
    if raw_panels is None:
        raw_panels = [{}]  # a [grid] alone: the file's scene, once
    if isinstance(raw_panels, dict):
        raw_panels = [raw_panels]
    if not isinstance(raw_panels, list) or not raw_panels:
        raise c.err("panel", "expected [[panel]] tables")
    labels = c.boolean(grid.get("labels", False), "grid.labels")
    cols, rows = check_grid(
        grid.get("columns", len(raw_panels)), grid.get("rows", 1), f"{name}: grid"
    )
    check_fits(len(raw_panels), cols, rows, f"{name}: grid")
    render = c.table(data.get("render", {}), "render", sc.RENDER_KEYS)
    width = c.integer(render.get("width", sc.Render.width), "render.width", 1, sc.MAX_SIZE)
    height = c.integer(render.get("height", sc.Render.height), "render.height", 1, sc.MAX_SIZE)
    try:
        w, h = panel_size(width, height, cols, rows, labels)
    except SceneError as e:
        raise SceneError(f"{name}: render: {str(e).split(': ', 1)[1]}") from None
    default_mesh = installed("viewer.assets", "default.ply")
    panels = []
    for i, raw in enumerate(raw_panels):
        key = f"panel[{i}]"
        t = c.table(raw, key, PANEL_KEYS)
        merged = {k: v for k, v in data.items()}
        own_render = t.get("render", {})
        if isinstance(own_render, dict):
            for k in ("width", "height"):
                if k in own_render:
                    raise c.err(
                        f"{key}.render.{k}",
                        "the figure's [render] sets the size; a panel's is its share of it",
                    )
        for k, v in t.items():
            if k in MERGED and isinstance(v, dict) and isinstance(merged.get(k), dict):
                merged[k] = {**merged[k], **v}
            elif k not in ("label", "view", "shading"):
                merged[k] = v
        if "view" in t:
            cam = merged.get("camera", {})
            merged["camera"] = {**cam, "view": t["view"]} if isinstance(cam, dict) else cam
        if "shading" in t:
            rend = merged.get("render", {})
            merged["render"] = {**rend, "shading": t["shading"]} if isinstance(rend, dict) else rend
        label = t.get("label", None)
        if label is not None and not isinstance(label, str):
            raise c.err(f"{key}.label", f"expected a string, got {label!r}")
        # Errors read "FILE: panel[i]: camera.view: ..." (parse_scene's, named by the panel)
        scene = sc.parse_scene(merged, f"{name}: {key}", p.resolve().parent, default_mesh)
        scene = sized(scene.replace(source=p), w, h)
        panels.append(Panel(scene, default_label(scene) if label is None else label))
    return Figure(tuple(panels), cols, rows, width, height, labels)


_HEADER = re.compile(r"^\[(\[?)([a-z_.]+)(\]?)\]$")


def figure_to_toml(figure: Figure) -> str:
    """The figure as a figure file that `load_figure` reads back to an equal figure: the
    size in [render], the grid, and each panel's whole scene (its tables under [[panel]])."""
    out = ["[render]", f"width = {figure.width}", f"height = {figure.height}", ""]
    out += ["[grid]", f"columns = {figure.columns}", f"rows = {figure.rows}"]
    out += [f"labels = {'true' if figure.labels else 'false'}", ""]
    for panel in figure.panels:
        out += ["[[panel]]", f"label = {sc._fmt(panel.label)}"]
        section = ""
        for line in sc.to_toml(panel.scene).splitlines():
            m = _HEADER.match(line)
            if m is not None:  # [[mesh]] -> [[panel.mesh]], [camera] -> [panel.camera]
                section = m.group(2)
                line = f"[{m.group(1)}panel.{section}{m.group(3)}]"
            elif section == "render" and line.startswith(("width =", "height =")):
                continue  # the figure's size decides
            out.append(line)
        out.append("")
    return "\n".join(out)
