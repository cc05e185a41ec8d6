"""The few figure names a plain `viewer shot` needs: its flags, the label strip's height and
whether a .toml file is a figure file. Apart from scene/panels.py (the figures themselves),
whose import (its dataclasses, 1 ms) a shot without a figure then never pays."""

from __future__ import annotations

from pathlib import Path
from typing import Any

LABEL_HEIGHT = 28  # the label strip under each labelled panel, the --shading all triptych's


def wants_figure(args: Any) -> bool:
    """`viewer shot` draws one figure: --grid, --views, or a figure file ([[panel]])."""
    if getattr(args, "grid", None) or getattr(args, "views", None):
        return True
    inputs = list(args.input or [])
    return len(inputs) == 1 and has_panels(inputs[0])


def has_panels(path: str | Path) -> bool:
    """Whether a .toml file is a figure file (a [[panel]] or [grid] table)."""
    from viewer.scene.spec import read_toml

    p = Path(path)
    if p.suffix.lower() != ".toml" or not p.is_file():
        return False
    data = read_toml(p)
    return "panel" in data or "grid" in data


def add_figure_flags(p: Any) -> None:
    """`--grid`, `--views` and `--panel-labels` of `viewer shot`."""
    p.add_argument(
        "--grid",
        metavar="COLSxROWS",
        help="one figure of panels: several inputs (one panel each, not a batch), --views, "
        "or a figure file's [[panel]] tables; --size is the whole figure's",
    )
    p.add_argument(
        "--views",
        metavar="V1,V2,...",
        help="one panel per named view of the one input (front,top,iso,...); alone: one row",
    )
    p.add_argument(
        "--panel-labels",
        action="store_true",
        default=None,
        help="a figure: each panel's label (its view, file name or label key) in a strip below",
    )
