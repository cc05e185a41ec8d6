"""The local engine (`--workers N`): a spawn-started process pool, fed a chunk as a worker
frees up. A worker that dies costs only the item it was drawing; a watchdog backs --timeout
up where SIGALRM cannot reach (a native call that never returns)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from viewer.files import describe
from viewer.jobs.interrupts import RUN, Abort, children_block_sigint
from viewer.jobs.outcomes import Outcome, died, names
from viewer.jobs.tasks import chunks, run_task, task_of

if TYPE_CHECKING:
    from concurrent.futures import Future


def pool_run(
    func: str,
    items: Sequence,
    options: Any,
    workers: int,
    arrived: Callable[..., None],
    stopped: Callable[[], bool] = lambda: False,
) -> None:
    """A spawn-started process pool (no GL state crosses a fork). A worker that dies breaks
    the pool for every item in flight or queued: those run again in a fresh pool one item a
    task, and what breaks again runs one item at a time, so the item that kills its worker
    is named and the others are drawn."""
    from concurrent.futures.process import BrokenProcessPool

    todo: Sequence[Sequence[int]] = chunks(items, workers)
    for _round in (1, 2):
        broken: list[int] = []
        pool = new_pool(min(workers, len(todo)))
        try:
            futures: dict[Future[list[Outcome]], Sequence[int]] = {}
            queue = list(todo)

            def refill(
                running: int,
                futures: dict[Future[list[Outcome]], Sequence[int]] = futures,
                queue: list[Sequence[int]] = queue,
                pool: Any = pool,
                workers_now: int = min(workers, len(todo)),
            ) -> list[Future[list[Outcome]]]:
                """Chunks go out as workers free up (one each), so that the first Ctrl-C
                finds in flight only the chunks being drawn."""
                new: list[Future[list[Outcome]]] = []
                with children_block_sigint():  # submit() starts the processes
                    while queue and running + len(new) < workers_now:
                        try:
                            f = pool.submit(run_task, task_of(func, options, items, queue[0]))
                        except BrokenProcessPool:
                            break  # the queue goes to the next round
                        futures[f] = queue.pop(0)
                        new.append(f)
                return new

            for f in completed(futures, stopped, refill, Watchdog(pool, futures)):
                try:
                    arrived(f.result(), futures[f])
                except BrokenProcessPool:
                    broken.extend(futures[f])
            if not stopped():  # a broken pool leaves its queue undrawn: the next round
                broken.extend(i for c in queue for i in c)
        finally:
            stop_pool(pool)
        todo = [(i,) for i in broken]
        if not todo or stopped():
            return
    pool = None
    try:
        for chunk in todo:  # one at a time: a break now is this item's own
            if stopped():
                return
            pool = pool or new_pool(1)
            dog = None
            try:
                with children_block_sigint():
                    future = pool.submit(run_task, task_of(func, options, items, chunk))
                dog = Watchdog(pool, {future: chunk})
                outs = next(iter(completed({future: chunk}, stopped, None, dog))).result()
            except BrokenProcessPool:
                item = items[chunk[0]]
                outs = [overdue(item) if dog is not None and dog.fired else died(item)]
                stop_pool(pool)
                pool = None
            arrived(outs, chunk)
    finally:
        if pool is not None:
            stop_pool(pool)


class Watchdog:
    """The pool's backstop for --timeout: an item stuck where SIGALRM cannot reach it (a
    native call that never returns) holds its chunk past every item's limit; then the pool's
    processes are killed, its chunks run again one item a task, and the one that hangs alone
    is reported as stopped by the limit."""

    def __init__(self, pool: Any, futures: dict) -> None:
        self.pool, self.futures = pool, futures
        self.started: dict = {}
        self.fired = False

    def __call__(self, pending: set) -> None:
        limit = RUN.get("timeout")
        if not limit or self.fired:
            return
        now = time.monotonic()
        for f in pending:
            t = self.started.setdefault(f, now)
            if now - t > limit * len(self.futures[f]) + min(10.0, limit):
                self.fired = True
                for p in list((getattr(self.pool, "_processes", None) or {}).values()):
                    try:
                        p.kill()
                    except OSError:
                        pass
                return


def overdue(item: Any) -> Outcome:
    limit = RUN.get("timeout") or 0
    why = f"{names(item)[0]}: stopped after {limit:g} s, the per-item time limit (--timeout)"
    return Outcome(*names(item), status="error", error=describe(why))


def stop_pool(pool: Any) -> None:
    """Shut a pool down without running what is still queued (after the last result nothing
    is queued anyway); on the second Ctrl-C (Abort) the workers are killed instead."""
    import sys as _sys

    if isinstance(_sys.exc_info()[1], Abort):
        return  # abort_now kills them: waiting here is the hang it replaces
    pool.shutdown(wait=True, cancel_futures=True)


def new_pool(workers: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


def completed(
    futures: dict,
    stopped: Callable[[], bool] = lambda: False,
    refill: Callable[[int], list] | None = None,
    watch: Callable[[set], None] | None = None,
) -> Iterator[Any]:
    """The futures as they complete, looking at `stopped` every 0.2 s: once it is true the
    queued ones are cancelled and only those already running are waited for. `refill(n)`
    (while not stopped) submits more when n are pending and returns the new futures."""
    from concurrent.futures import FIRST_COMPLETED, wait

    pending = set(futures)
    cancelled = False
    while True:
        if refill is not None and not stopped():
            pending |= set(refill(len(pending)))
        if not pending:
            return
        ready, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
        if watch is not None:
            watch(pending)
        for f in ready:
            if not f.cancelled():
                yield f
        if stopped() and not cancelled:
            cancelled = True
            for f in pending:
                f.cancel()  # False for a running one: it finishes
            pending = {f for f in pending if not f.cancelled()}
