"""`--background` and `--color`: what only a scene file (or the API's keywords) could say
before, for `viewer shot` and `viewer show`; each colour read as the scene file reads one
(scene/colors.py: R,G,B, #rrggbb, hsv(h, s, v) or a CSS name)."""

from __future__ import annotations

import argparse
import dataclasses
import re
from typing import Any

from viewer.errors import SceneError
from viewer.scene.colors import parse_color
from viewer.scene.spec import Scene

_TRIPLE = re.compile(r"^\s*([^,]+),([^,]+),([^,]+)\s*$")


def color_text(text: str, where: str) -> Any:
    """A colour as typed on the command line: `R,G,B` (three numbers, 0..1) as a list, any
    other text (`#rrggbb`, `hsv(h, s, v)`, a CSS name) as it is; a bad one is one line."""
    m = _TRIPLE.match(text)
    if m and not text.strip().lower().startswith("hsv("):
        try:
            return [float(g) for g in m.groups()]
        except ValueError:
            raise SceneError(f"{where}: expected R,G,B of three numbers, got {text!r}") from None
    return text


def add_color_flags(p: argparse.ArgumentParser) -> None:
    """`--background COLOUR|none` and `--color COLOUR`."""
    forms = "R,G,B in 0..1, #rrggbb, hsv(h,s,v) or a CSS name (steelblue)"
    p.add_argument(
        "--background",
        metavar="COLOUR|none",
        help=f"the scene's background: {forms}; none: a transparent PNG (RGBA, straight alpha)",
    )
    p.add_argument(
        "--color",
        metavar="COLOUR",
        help=f"every mesh's diffuse and ambient colour (Cd and Ca, as color= in Python): {forms}",
    )


def color_overrides(scene: Scene, args: argparse.Namespace) -> Scene:
    """The scene with `--background` and `--color` over it (absent flags: as it says)."""
    from viewer.scene import spec as sc
    from viewer.scene.overrides import apply_overrides

    bg = getattr(args, "background", None)
    if bg is not None:
        value = None if bg.strip().lower() == "none" else color_text(bg, "--background")
        if value is not None:
            parse_color(value, "--background")  # the flag's name in the one line
        scene = apply_overrides(scene, background=value)
    color = getattr(args, "color", None)
    if color is not None:
        rgb = list(parse_color(color_text(color, "--color"), "--color"))
        table = {"diffuse_color": rgb, "ambient_color": rgb}
        c = sc._Ctx("--color")
        meshes = tuple(
            dataclasses.replace(m, material=sc._material(c, table, "material", m.material))
            for m in scene.meshes
        )
        scene = dataclasses.replace(scene, meshes=meshes)
    return scene
