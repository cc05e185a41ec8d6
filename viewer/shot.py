"""`viewer shot`: scene or mesh -> PNG, headless. Flags override the scene.

This is the command: its flags, and the choice between one shot (viewer/oneshot.py) and a
batch (viewer/batch.py), which runs the same one shot for each of its items.
"""

from __future__ import annotations

import argparse

from viewer.errors import ViewerError
from viewer.oneshot import shoot
from viewer.scene.figureflags import add_figure_flags
from viewer.scene.overlayflags import add_overlay_flags
from viewer.scene.sceneflags import add_scene_flags


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "input",
        nargs="*",
        help="scene .toml or mesh file (default: built-in scene); several, a folder, a glob "
        "or a [[shot]] manifest render many (docs/batch.md)",
    )
    p.add_argument(
        "-o", "--output", required=True, help="PNG to write (many inputs: the output folder)"
    )
    p.add_argument(
        "--shading",
        choices=["flat", "gouraud", "phong", "all"],
        help="shading method; all = the three side by side, labelled",
    )
    add_scene_flags(p, "image size in pixels")
    add_figure_flags(p)
    add_overlay_flags(p)
    p.add_argument(
        "--backend",
        choices=["auto", "egl", "osmesa"],
        default="auto",
        help="OpenGL context: auto = EGL, else OSMesa",
    )
    p.add_argument(
        "--reference",
        metavar="REF.png",
        help="compare with REF.png (exit 0 same, 1 different); a missing REF is written",
    )
    p.add_argument("--diff", metavar="DIFF.png", help="with --reference: write a diff picture")
    p.add_argument(
        "--explain",
        action="store_true",
        help="print the plan: program variants, buffers, what was left out, timings",
    )
    p.add_argument(
        "--debug-nonfinite",
        action="store_true",
        help="paint non-finite pixels magenta (for tests and debugging)",
    )
    p.add_argument(
        "--depth",
        metavar="D.png|D.npy",
        help="also write the depth: 16-bit PNG linear between the fitted near and far (both "
        "in its text chunks), or float32 .npy distances",
    )
    p.add_argument(
        "--normal", metavar="N.png", help="also write the view-space shading normals, (n + 1) / 2"
    )
    p.add_argument("--mask", metavar="M.png", help="also write the coverage mask, 0 or 255")
    p.add_argument(
        "--turntable",
        type=int,
        metavar="N",
        help="N frames of the eye turning about the up axis, written as -o spin.gif or .mp4",
    )
    p.add_argument(
        "--fps", type=float, metavar="F", help="--turntable: frames per second (default 12)"
    )
    from viewer.jobs import add_flags

    add_flags(p)
    p.add_argument(
        "--resume",
        action="store_true",
        help="many inputs: skip items whose output is newer than their input",
    )


def run(args: argparse.Namespace) -> int:
    from viewer import batch
    from viewer.scene.figureflags import wants_figure

    if wants_figure(args):  # --grid, --views or [[panel]]: several inputs make one figure
        from viewer.figure import shoot_figure

        batch.refuse_batch_flags(args)
        return shoot_figure(args)
    if args.panel_labels:
        raise ViewerError("--panel-labels: only with a figure (--grid, --views or [[panel]])")
    if batch.is_batch(args.input, args.output):  # several inputs, a folder, a glob or a manifest
        for flag in ("depth", "normal", "mask", "turntable"):  # one path each: one input
            if getattr(args, flag, None) is not None:
                raise ViewerError(
                    f"--{flag}: one input only (each pass or animation names one file)"
                )
        return batch.run(args)
    args.input = args.input[0] if args.input else None
    batch.refuse_batch_flags(args)
    return shoot(args)
