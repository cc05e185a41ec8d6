"""The end of a run: its exit status, the `--json` document (docs/batch.md, "The summary")
and the one line of counts and rate on stderr."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from typing import Any, TextIO

from viewer.jobs.interrupts import interrupted
from viewer.jobs.outcomes import SCHEMA, Outcome, counts


def exit_status(outcomes: Sequence[Outcome]) -> int:
    """0 when every item is ok (or skipped by --resume), 1 when any differs or failed, 130
    when Ctrl-C stopped the run."""
    if interrupted():
        return 130
    return 1 if any(o.status in ("differ", "error") for o in outcomes) else 0


def summary(
    command: str,
    outcomes: Sequence[Outcome],
    engine: str,
    workers: int,
    seconds: float,
    **extra: Any,
) -> dict[str, Any]:
    """The `--json` document (docs/batch.md, "The summary")."""
    return {
        "schema": SCHEMA,
        "command": command,
        "engine": engine,
        "workers": workers,
        "seconds": round(seconds, 3),
        "counts": counts(outcomes),
        **extra,
        "items": [o.to_dict() for o in outcomes],
    }


def print_summary(
    command: str,
    outcomes: Sequence[Outcome],
    seconds: float,
    as_json: dict[str, Any] | None,
    stdout: TextIO | None = None,
) -> None:
    """--json: the document on stdout; always: one line of counts and rate on stderr."""
    c = counts(outcomes)
    shown = ", ".join(f"{v} {k}" for k, v in c.items() if v or k == "ok")
    rate = len(outcomes) / seconds if seconds > 0 else 0.0
    n = len(outcomes)
    print(
        f"viewer {command}: {n} item{'' if n == 1 else 's'}: {shown} in {seconds:.1f} s "
        f"({rate:.1f}/s)",
        file=sys.stderr,
    )
    if as_json is not None:
        print(json.dumps(as_json, indent=1), file=stdout or sys.stdout)
