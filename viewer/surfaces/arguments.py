"""The scene a command line names, built in one place for `viewer shot` and `viewer show`.

Both read the input (a scene file, a mesh, or the built-in scene) and lay their flags over
it with `apply_overrides` inside `as_flags`, so an error names the flag the user typed. The
window rebuilds the scene the same way on every reload; a flag a command does not have
(`viewer show` has no --eye) is simply absent from its namespace and left as the scene says.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from viewer.scene.spec import Scene


def scene_file(given: str | None) -> list[Path]:
    """The scene file a command line names ([] for a mesh or the built-in scene): the one
    file besides the meshes that a reload watches."""
    return [Path(given)] if given and Path(given).suffix.lower() == ".toml" else []


def scene_from_args(args: argparse.Namespace, base: Scene | None = None) -> Scene:
    """`base` (default: the scene `args.input` names, read now) with the command line's
    flags over it. `--shading all` (shot's three panels) leaves the scene's own method."""
    from viewer.scene import spec as sc
    from viewer.scene.overrides import apply_overrides, as_flags, mesh_overrides, view_overrides

    if base is None:
        base = sc.load(args.input)
    shading = args.shading
    from viewer.scene.colorflags import color_overrides

    with as_flags():  # an error names the flag: --crease-angle, not crease_angle
        scene = apply_overrides(
            base,
            shading=None if shading in (None, "all") else shading,
            size=args.size,
            samples=args.samples,
            eye=getattr(args, "eye", None),
            target=getattr(args, "target", None),
            fov=getattr(args, "fov", None),
            debug_nonfinite=True if getattr(args, "debug_nonfinite", False) else None,
            **view_overrides(args),
            **mesh_overrides(args),
        )
    from viewer.scene.overlayflags import figure_overrides

    return figure_overrides(color_overrides(scene, args), args)
