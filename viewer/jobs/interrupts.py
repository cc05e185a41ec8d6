"""Ctrl-C over a run: the first stops starting items and lets those in flight finish, the
second kills the workers, sweeps the temp files of the items in flight and exits 130
(docs/batch.md, "Interrupts"). `RUN` is the run in progress: its per-item time limit and
whether Ctrl-C stopped it."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from viewer.files import describe, stamp
from viewer.jobs.outcomes import Outcome, counts

RUN: dict[str, Any] = {}  # the run in progress: its time limit, whether Ctrl-C stopped it


class Abort(KeyboardInterrupt):
    """The second Ctrl-C: stop at once."""


def interrupted() -> bool:
    """Did Ctrl-C stop the last run (the summary then counts what is left as skipped)?"""
    return bool(RUN.get("interrupted"))


def pressed(done: dict[int, Outcome], total: int) -> str:
    c = counts(list(done.values()))
    return (
        f"viewer: interrupted: {c['ok'] + c['differ'] + c['skipped']} done, {c['error']} "
        f"failed, {total - len(done)} left; finishing the items in flight (Ctrl-C again "
        "stops at once)"
    )


@contextmanager
def interrupts(line: Callable[[], str]) -> Iterator[None]:
    """For a run in the main thread: the first SIGINT stops starting items (one line with
    the counts, written straight to fd 2: a signal handler must not re-enter a buffered
    stream), the second raises Abort. Elsewhere (a thread, a notebook's kernel) nothing."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(_signum: int, _frame: object) -> None:
        if not RUN.get("interrupted"):
            RUN["interrupted"] = True
            os.write(2, (describe(line()) + "\n").encode())
            return
        raise Abort()

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextmanager
def children_block_sigint() -> Iterator[None]:
    """Processes and threads started in this block inherit SIGINT blocked: a terminal's
    Ctrl-C, sent to the whole process group, then reaches the parent alone, which decides
    (finish, or kill the workers). Blocked in this thread, not ignored: a Ctrl-C pressed
    while a worker starts waits for the block's end instead of being thrown away (an
    ignored SIGINT is discarded, so the user's first Ctrl-C counted for nothing)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextmanager
def children_ignore_sigint() -> Iterator[None]:
    """For a local Dask cluster, started before the run: its nanny processes unblock
    signals, so they start with SIGINT ignored instead (Python keeps an ignored SIGINT at
    start-up); a Ctrl-C during the cluster's start-up is then not counted."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def abort_now(left: Sequence, since: float, bar: Any) -> None:
    """The second Ctrl-C: kill every worker process, remove the temp files of the items
    that were in flight (`.NAME.*` beside their outputs, made during this run), say so in
    one line, and exit 130 without the interpreter's exit handlers (concurrent.futures'
    and multiprocessing's joins wait for workers: the hang this replaces); in an interactive
    session (a notebook's kernel, the REPL) KeyboardInterrupt instead, so it goes on."""
    import multiprocessing

    children = multiprocessing.active_children()
    for p in children:
        try:
            p.kill()
        except OSError:
            pass
    for p in multiprocessing.active_children():
        p.join(timeout=2)
    for item in left:
        for attr in ("output", "reference", "diff"):
            sweep(getattr(item, attr, None), since)
    try:  # the pool's named semaphores, unlinked as the skipped exit handlers would
        from multiprocessing import synchronize, util

        for f in list(getattr(util, "_finalizer_registry", {}).values()):
            # SemLock._cleanup: multiprocessing's private, the callback its finalizers hold
            if getattr(f, "_callback", None) is synchronize.SemLock._cleanup:  # type: ignore[attr-defined]
                f()
    except Exception:  # noqa: BLE001 (exiting anyway; the resource tracker unlinks them)
        pass
    try:
        bar.close()
    except Exception:  # noqa: BLE001 (exiting anyway)
        pass
    n = len(left)
    print(
        f"viewer: stopped at once{': workers killed' if children else ''}, {n} "
        f"item{'' if n == 1 else 's'} not done",
        file=sys.stderr,
    )
    sys.stdout.flush()
    sys.stderr.flush()
    if "ipykernel" in sys.modules or hasattr(sys, "ps1"):
        raise KeyboardInterrupt  # an interactive session goes on (its workers are gone)
    os._exit(130)


def sweep(output: str | None, since: float) -> None:
    if not output:
        return
    folder, name = os.path.split(output)
    try:
        names = os.listdir(folder or ".")
    except OSError:
        return
    for n in names:
        if n.startswith(f".{name}."):
            path = os.path.join(folder, n)
            try:  # made during this run (a stamp unread: -1, left alone)
                if stamp(path).mtime_ns / 1e9 >= since - 1:
                    os.unlink(path)
            except OSError:
                pass
