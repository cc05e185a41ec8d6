"""`viewer compare`: its flags, and the choice between two images and two folders.

Two images are judged here with the rule of viewer/checking/compare.py; two folders go to
viewer/checking/folders.py, which judges each pair with that same rule. The command sits
above both, so neither the rule nor the folders module needs the other's caller.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from viewer.checking.compare import (
    LIMITS,
    Thresholds,
    _allowed,
    _check_threshold,
    compare,
    load_image,
    write_diff,
)
from viewer.errors import ViewerError


def add_arguments(p: argparse.ArgumentParser) -> None:
    t = Thresholds()
    p.usage = (
        "viewer compare EXPECTED.png ACTUAL.png [--diff DIFF.png] [--json] [flags]\n"
        "       viewer compare DIR_A DIR_B [--html REPORT.html] [--json] [--workers N] [flags]"
    )
    p.epilog = (
        "Two images: exit 0 the same picture, 1 a regression. Two folders: every PNG below "
        "DIR_A paired with the file of the same relative path below DIR_B (docs/batch.md)."
    )
    p.add_argument("expected", metavar="EXPECTED", help="a PNG, or a folder of them (DIR_A)")
    p.add_argument(
        "actual", metavar="ACTUAL", help="a PNG, or a folder paired by relative path (DIR_B)"
    )
    p.add_argument(
        "--diff",
        metavar="DIFF.png",
        help="write expected | actual | amplified difference | overlay",
    )
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.add_argument(
        "--html",
        metavar="REPORT.html",
        help="two folders: write a static report, every pair worst first (docs/batch.md)",
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="with --html: each differing pair's scenes (carried in its PNGs) as two live "
        "views side by side, their cameras together (docs/export.md)",
    )
    from viewer.jobs import add_flags

    add_flags(p, json_flag=False)
    for name, help_ in (
        ("shift", "shift tolerance in px"),
        ("edge_level", "neighbour jump (levels) that marks an edge"),
        ("edge_radius", "edge mask dilation in px"),
        ("interior_level", "interior tolerance in levels"),
        ("outlier_share", "allowed share of failing interior pixels"),
        ("area_level", "level of the signed coherent-area test"),
        ("area_pixels", "a same-signed interior area this large fails"),
        ("oneway_pixels", "this many edge pixels changed one way fail"),
        ("oneway_share", "... when at most this share of that changed the other way"),
        ("line_pixels", "axis-aligned lines (<= 2 px thick) this long are not counted"),
        ("blob_level", "a blob's difference level"),
        ("blob_pixels", "a blob this large fails"),
    ):
        default = getattr(t, name)
        p.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=_flag_type(name),
            default=default,
            help=f"{help_} (default {default}; {_allowed(name)})",
        )


def _flag_type(name: str) -> Callable[[str], float]:
    """argparse type of a threshold flag: a one-line usage error naming the allowed range."""
    kind = LIMITS[name][0]

    def parse(text: str) -> float:
        try:
            value = kind(text)
            _check_threshold(name, value)
        except (ValueError, ViewerError):
            raise argparse.ArgumentTypeError(f"must be {_allowed(name)}, got {text!r}") from None
        return value

    parse.__name__ = kind.__name__
    return parse


def run(args: argparse.Namespace) -> int:
    if Path(args.expected).is_dir() or Path(args.actual).is_dir():
        from viewer.checking import folders  # DIR_A DIR_B: pairs by relative path

        return folders.run(args)
    from viewer import jobs

    many = {**jobs.common_flags(args), "--html": args.html is not None}
    jobs.only_with_many(args, many, "two folders (viewer compare DIR_A DIR_B)")
    t = Thresholds(**{k: getattr(args, k) for k in asdict(Thresholds())})
    e, a = load_image(args.expected), load_image(args.actual)
    result = compare(e, a, t)
    if args.diff:
        write_diff(args.diff, e, a, result)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.summary())
    return 0 if result.passed else 1
