"""`viewer show`: one scene in the window (surfaces/window.py), or a figure of panels
(`--grid`, `--views`, a figure file: surfaces/figurewindow.py), the figure built as
`viewer shot` builds it (figure.py), so the window shows the figure the shot writes."""

from __future__ import annotations

import argparse

from viewer.errors import ViewerError


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The window's flags, and the figure's (`--grid`, `--views`, `--panel-labels`)."""
    from viewer.scene.figureflags import add_figure_flags
    from viewer.surfaces.window import add_arguments as window_arguments

    window_arguments(p)
    add_figure_flags(p)


def run(args: argparse.Namespace) -> int:
    from viewer.scene.figureflags import wants_figure

    inputs = list(args.input or [])
    if wants_figure(args):  # --grid, --views or [[panel]]: one window of every panel
        from viewer.figure import figure_from_args
        from viewer.surfaces.figurewindow import run as show_figure

        return show_figure(figure_from_args(args), args)
    if args.panel_labels:
        raise ViewerError("--panel-labels: only with a figure (--grid, --views or [[panel]])")
    if len(inputs) > 1:
        raise ViewerError(
            f"one input, not {len(inputs)} (several make one figure with --grid COLSxROWS)"
        )
    from viewer.surfaces import window

    args.input = inputs[0] if inputs else None
    return window.run(args)
