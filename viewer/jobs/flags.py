"""The flags every many-item command shares (--workers, --dask, --json, --timeout,
--progress; docs/batch.md), read back as counts and seconds, and refused on a one-item
command."""

from __future__ import annotations

import argparse
import os

from viewer.errors import ViewerError

DEFAULT_TIMEOUT = 600.0  # seconds an item may take (--timeout; 0: no limit)


def add_flags(p: argparse.ArgumentParser, json_flag: bool = True) -> None:
    """The flags every many-item command shares (documented in docs/batch.md); `json_flag`
    False where the command has its own --json."""
    p.add_argument(
        "--workers",
        type=_workers_flag,
        metavar="N",
        help="many items: N worker processes, each with one kept renderer (default 1; "
        "0 = one per CPU)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS|local",
        help="many items: run on a Dask cluster (a scheduler address, or local = a "
        "LocalCluster of --workers processes)",
    )
    if json_flag:
        p.add_argument(
            "--json",
            action="store_true",
            help="print the summary as JSON on stdout (many items: docs/batch.md has the schema)",
        )
    p.add_argument(
        "--timeout",
        type=_timeout_flag,
        metavar="S",
        help=f"many items: stop an item after S seconds and go on (default {DEFAULT_TIMEOUT:g}; "
        "0 = no limit)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="many items: a progress bar on stderr (default: when stderr is a terminal)",
    )


def _workers_flag(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if not 0 <= n <= 1024:
        raise argparse.ArgumentTypeError(f"must be an integer in 0..1024, got {text!r}")
    return n


def _timeout_flag(text: str) -> float:
    try:
        t = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (t >= 0 and t < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return t


def timeout_of(args: argparse.Namespace) -> float | None:
    """--timeout in seconds: unset is DEFAULT_TIMEOUT, 0 is no limit (None)."""
    t = getattr(args, "timeout", None)
    t = DEFAULT_TIMEOUT if t is None else t
    return t or None


def workers_of(args: argparse.Namespace, dask: bool = False) -> int:
    """--workers as a count: 0 is one per CPU; unset is 1 (2 with --dask local)."""
    n = getattr(args, "workers", None)
    if n is None:
        return 2 if dask else 1
    return n or (os.cpu_count() or 1)


def only_with_many(args: argparse.Namespace, flags: dict[str, bool], many: str) -> None:
    """A many-item flag given to a one-item command: one line saying what it needs."""
    given = [f for f, v in flags.items() if v]
    if given:
        raise ViewerError(f"{given[0]}: only with {many}")


def common_flags(args: argparse.Namespace) -> dict[str, bool]:
    """Which of add_flags' flags were given (--json aside: one item has its own)."""
    return {
        "--workers": getattr(args, "workers", None) is not None,
        "--dask": getattr(args, "dask", None) is not None,
        "--progress": getattr(args, "progress", None) is not None,
        "--timeout": getattr(args, "timeout", None) is not None,
    }
