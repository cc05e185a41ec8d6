"""`--axes`, `--bounds`, `--title TEXT` and `--scalar-bar`: the figures drawn over the scene
(rendering/figures.py, docs/figures.md) from the command line, for `viewer shot` and
`viewer show`; each the [render] key of the same name (`axes`, `bounds`, `title`,
`scalar_bar`), checked as the scene file's key is."""

from __future__ import annotations

import argparse
import dataclasses

from viewer.scene.spec import Scene


def add_overlay_flags(p: argparse.ArgumentParser, window: bool = False) -> None:
    """The figures' flags; `window`: the scalar bar's help says it is on there."""
    p.add_argument(
        "--axes", action="store_true", help="an X, Y, Z orientation triad in the bottom-left"
    )
    p.add_argument(
        "--bounds",
        action="store_true",
        help="the bounding box, with ticks at 1-2-5 values labelled in the scene's units",
    )
    p.add_argument("--title", metavar="TEXT", help="a title at the top centre")
    where = "on in the window where a field is shown" if window else "off unless asked"
    p.add_argument(
        "--scalar-bar",
        action="store_true",
        help=f"the shown field's scalar bar in the margin beside the object ({where})",
    )


def figure_overrides(scene: Scene, args: argparse.Namespace) -> Scene:
    """The scene with the figures' flags over it (absent flags: as the scene says)."""
    from viewer.scene import spec as sc

    table: dict[str, object] = {}
    for k in ("axes", "bounds", "scalar_bar"):
        if getattr(args, k, False):
            table[k] = True
    title = getattr(args, "title", None)
    if title is not None:
        table["title"] = title
    if not table:
        return scene
    got = sc._render(sc._Ctx("--title"), table)  # only the title can be refused
    r = dataclasses.replace(scene.render, **{k: getattr(got, k) for k in table})
    return dataclasses.replace(scene, render=r)
