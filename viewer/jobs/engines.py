"""`run_all`: every item to an outcome, in this process, a process pool or a Dask cluster,
with the progress bar and Ctrl-C handled around whichever runs."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

from viewer.jobs.cluster import dask_run
from viewer.jobs.interrupts import RUN, Abort, abort_now, interrupts, pressed
from viewer.jobs.outcomes import LEFT, Outcome, names
from viewer.jobs.pool import pool_run
from viewer.jobs.progress import BAR, NoBar, new_bar
from viewer.jobs.tasks import chunks, run_task, task_of


def run_all(
    func: str,
    items: Sequence,
    options: Any,
    workers: int = 1,
    dask: str | None = None,
    progress: bool | None = None,
    what: str = "item",
    on_outcome: Callable[[Outcome], None] | None = None,
    timeout: float | None = None,
) -> tuple[list[Outcome], str]:
    """Every item's outcome, in the items' order, and the engine's name.

    `workers` 1 without `dask` runs here (no process to start: the cost per item is that of
    a loop); more starts a pool of that many processes; `dask` is a scheduler address or
    "local" (a LocalCluster of `workers` processes). `on_outcome` sees each outcome as it
    arrives (in completion order): the caller prints, the bar counts. `timeout`: seconds
    an item may take. The first Ctrl-C starts no further item and lets those in flight
    finish (the rest come back `skipped`, `interrupted()` is then true); the second kills
    the workers and exits 130 at once (docs/batch.md "Interrupts").
    """
    bar = new_bar(len(items), progress, what)
    if not isinstance(bar, NoBar):
        BAR.append(bar)
    done: dict[int, Outcome] = {}
    t_start = time.time()
    RUN.clear()
    RUN.update(timeout=timeout or None, interrupted=False)

    def arrived(outs: list[Outcome], chunk: Sequence[int]) -> None:
        for i, out in zip(chunk, outs, strict=False):  # a stopped chunk: its first ones
            done[i] = out
            if on_outcome is not None:
                on_outcome(out)
        bar.update(len(outs))

    def stopped() -> bool:
        return bool(RUN.get("interrupted"))

    try:
        with interrupts(lambda: pressed(done, len(items))):
            if not items:  # nothing to do (--resume skipped everything): start no worker
                engine = "dask" if dask else "pool" if workers > 1 else "inline"
            elif dask:
                engine = "dask"
                dask_run(func, items, options, workers, dask, arrived, stopped)
            elif workers > 1:
                engine = "pool"
                pool_run(func, items, options, workers, arrived, stopped)
            else:
                engine = "inline"
                for chunk in chunks(items, 1):
                    if stopped():
                        break
                    arrived(run_task(task_of(func, options, items, chunk), stopped), chunk)
    except Abort:
        abort_now([items[i] for i in range(len(items)) if i not in done], t_start, bar)
    finally:
        bar.close()
        BAR.clear()
    left = Outcome("", "", status="skipped", error=LEFT)
    return [
        done.get(i) or replace(left, input=names(items[i])[0], output=names(items[i])[1])
        for i in range(len(items))
    ], engine
