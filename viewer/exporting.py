"""`viewer export SCENE_OR_MESH -o view.html` and `viewer.export(...)`: the scene as one
self-contained HTML page that draws it in the browser (WebGL2) with the same programs
(viewer/surfaces/webpage.py; docs/export.md). No GL context is made here."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from viewer.scene.sceneflags import add_scene_flags


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", nargs="?", help="scene .toml or mesh file (default: built-in scene)")
    p.add_argument("-o", "--output", required=True, help="the HTML file to write")
    p.add_argument(
        "--shading", choices=["flat", "gouraud", "phong"], help="the method the page opens with"
    )
    add_scene_flags(p, "canvas size in pixels")


def run(args: argparse.Namespace) -> int:
    from viewer.surfaces.arguments import scene_from_args

    export(scene_from_args(args), args.output)
    return 0


def export(scene: Any = None, output: str | Path = "view.html", **overrides: Any) -> Path:
    """Scene, scene file, mesh file or mesh in memory (as `viewer.render` takes, with its
    keywords) -> `output`, one HTML file (scripts, meshes, textures inside; no network).
    Written whole or not at all; what the page cannot draw is a ViewerError naming it."""
    from viewer.surfaces.offscreen import atomic_file
    from viewer.surfaces.webpage import scene_page

    text = scene_page(scene, **overrides)[1]
    path = Path(output)
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
