"""One task: a chunk of items run in this process (inline, a pool worker or a Dask worker),
each caught on its own and held to the per-item time limit; and how the items are cut into
chunks. The task's function is named by a "module:function" string, so a Dask worker on
another machine imports it from its own installation of `viewer`."""

from __future__ import annotations

import importlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from viewer.files import describe
from viewer.jobs.interrupts import RUN
from viewer.jobs.outcomes import Outcome, names, one_line

MAX_CHUNK = 16  # items per task: the scheduler's cost is paid once per chunk


@dataclass(frozen=True)
class Task:
    """What a worker runs: `func` ("module:function") on each item with the shared `options`;
    the function returns an Outcome (a failure it raises becomes one here)."""

    func: str
    options: Any
    items: tuple
    timeout: float | None = None  # seconds an item may take (--timeout), None: no limit


def resolve(name: str) -> Callable[..., Outcome]:
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


@contextmanager
def captured_warnings(into: list[str]) -> Iterator[None]:
    """The `viewer` logger's records during one item, kept on its outcome (the parent prints
    them naming the item, above the progress bar) instead of written from the worker."""
    log = logging.getLogger("viewer")
    handler = logging.Handler()
    handler.emit = lambda record: into.append(describe(record.getMessage()))  # type: ignore[method-assign]
    saved = log.handlers[:]
    log.handlers[:] = [handler]
    try:
        yield
    finally:
        log.handlers[:] = saved


class ItemTimeout(BaseException):
    """An item ran past --timeout. A BaseException, so that no `except Exception` in the
    item's own code swallows it; `finally` blocks (temp files, the renderer's guard) run."""


@contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """SIGALRM after `seconds` raises ItemTimeout in the item (in this process's main
    thread: the inline run and a pool worker; a Dask worker's threads get no limit)."""
    import signal
    import threading

    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expired(_signum: int, _frame: object) -> None:
        raise ItemTimeout()

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_task(task: Task, stop: Callable[[], bool] | None = None) -> list[Outcome]:
    """Run one chunk in this process: each item caught on its own, each within the task's
    time limit. `stop` (the inline run's first Ctrl-C): no further item is started."""
    import warnings

    func = resolve(task.func)
    outs = []
    for item in task.items:
        if stop is not None and stop():
            break
        t0 = time.perf_counter()
        caught: list[str] = []
        try:
            with captured_warnings(caught), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy's RuntimeWarnings: handled or refused
                with time_limit(task.timeout):
                    out = func(item, task.options)
        except ItemTimeout:
            why = describe(
                f"{names(item)[0]}: stopped after {task.timeout:g} s, the per-item time "
                "limit (--timeout)"
            )
            out = Outcome(*names(item), status="error", error=why)
        except Exception as e:  # noqa: BLE001 (an item's failure is its outcome, never the run's)
            out = Outcome(*names(item), status="error", error=one_line(e))
        out.seconds = round(time.perf_counter() - t0, 6)
        out.warnings = caught + out.warnings
        outs.append(out)
    return outs


def task_of(func: str, options: Any, items: Sequence, chunk: Sequence[int]) -> Task:
    return Task(func, options, tuple(items[i] for i in chunk), RUN.get("timeout"))


def chunks(items: Sequence, workers: int) -> list[range]:
    """The items' positions in chunks: enough to keep every worker busy to the end (about 8
    each), at most MAX_CHUNK items apiece."""
    n = len(items)
    size = max(1, min(MAX_CHUNK, n // max(1, 8 * workers)))
    return [range(i, min(i + size, n)) for i in range(0, n, size)]
