"""The progress bar (tqdm on stderr, when installed) and `say`, which prints a line above it
without tearing it."""

from __future__ import annotations

import sys
from typing import Any


class NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def new_bar(total: int, progress: bool | None, what: str) -> Any:
    """tqdm on stderr, with rate and ETA: on a terminal by default, or as `--progress` says.
    Without tqdm installed (the `batch` extra) there is no bar, and nothing else changes."""
    show = sys.stderr.isatty() if progress is None else progress
    if not show:
        return NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        if progress:
            print("viewer: warning: no progress bar: pip install tqdm", file=sys.stderr)
        return NoBar()
    return tqdm(total=total, unit=what, file=sys.stderr, mininterval=0.25, dynamic_ncols=True)


BAR: list[Any] = []  # the bar being drawn, if any: say() prints above it


def say(line: str, err: bool = True) -> None:
    """Print a line on stderr (or stdout) without tearing the progress bar."""
    stream = sys.stderr if err else sys.stdout
    if BAR and (err or stream.isatty()):
        from tqdm import tqdm

        tqdm.write(line, file=stream)
    else:
        print(line, file=stream)
