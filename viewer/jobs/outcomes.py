"""What an item comes to: the `Outcome` `--json` prints (docs/batch.md, "The summary"), its
statuses, the one line a failure is told in, and the counts of a run's outcomes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from viewer.errors import ViewerError
from viewer.files import describe

STATUSES = ("ok", "differ", "error", "skipped")


SCHEMA = "viewer-batch/1"


DIED = "the worker process died while on this item (a crash in the driver, or out of memory)"


LEFT = "not run: interrupted (Ctrl-C)"


@dataclass
class Outcome:
    """One item's result, as `--json` prints it (docs/batch.md, "The summary")."""

    input: str
    output: str
    status: str = "ok"  # ok | differ | error | skipped
    seconds: float = 0.0
    error: str | None = None  # the one line: why it failed or differs
    warnings: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)  # command-specific numbers

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        extra = d.pop("extra")
        return {**d, **extra}


def one_line(e: BaseException) -> str:
    """An exception as the CLI's one line: a user error as itself, anything else as a bug."""
    if isinstance(e, ViewerError):
        return describe(str(e))
    if isinstance(e, MemoryError):
        return "out of memory; try a smaller size, fewer samples or a decimated mesh"
    if isinstance(e, OSError) and e.strerror:
        where = f"{describe(e.filename)}: " if e.filename is not None else ""
        return f"{where}{e.strerror}"
    what = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
    return describe(f"internal error ({what}); this is a bug: please report it")


def names(item: Any) -> tuple[str, str]:
    return str(getattr(item, "label", item)), str(getattr(item, "output", ""))


def died(item: Any) -> Outcome:
    return Outcome(*names(item), status="error", error=DIED)


def counts(outcomes: Sequence[Outcome]) -> dict[str, int]:
    c = dict.fromkeys(STATUSES, 0)
    for o in outcomes:
        c[o.status] += 1
    return c


def with_status(out: Outcome, status: str, error: str | None = None) -> Outcome:
    return replace(out, status=status, error=error)
