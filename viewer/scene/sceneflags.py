"""The flags that make a scene, shared by `viewer shot`, `viewer export` and `viewer show`
(one list, one help text each, so the three commands cannot drift)."""

from __future__ import annotations

import argparse

from viewer.scene.colorflags import add_color_flags
from viewer.scene.overrides import add_mesh_flags, add_view_flags, size_flag, vec3_flag


def add_scene_flags(p: argparse.ArgumentParser, size_help: str, camera: bool = True) -> None:
    """The flags that make a scene, shared by `viewer shot`, `viewer export` and (without
    `camera`: its mouse moves the camera) `viewer show`: size, samples, eye and target, the
    view flags, fov, the mesh flags and the colour flags."""
    p.add_argument("--size", type=size_flag, metavar="WxH", help=size_help)
    p.add_argument("--samples", type=int, metavar="N", help="MSAA samples (0 = off)")
    if camera:
        p.add_argument("--eye", type=vec3_flag, metavar="X,Y,Z", help="camera position (world)")
        p.add_argument("--target", type=vec3_flag, metavar="X,Y,Z", help="point looked at (world)")
    add_view_flags(p)
    if camera:
        p.add_argument("--fov", type=float, metavar="DEG", help="vertical field of view, degrees")
    add_mesh_flags(p)
    add_color_flags(p)
