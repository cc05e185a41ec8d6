"""Many independent items, each to an outcome: in this process, a local process pool
(`--workers N`) or a Dask cluster (`--dask ADDRESS|local`), with a progress bar on stderr and
one summary. `viewer shot` over many inputs and `viewer compare DIR_A DIR_B` both run here.

Why an engine and not our own scheduler: `concurrent.futures` and `dask.distributed` already
know how to start, feed and lose workers. What is ours is small: items travel in chunks (a
task of ~16 items costs the scheduler once, not 16 times); every item is caught on its own, so
one failure never stops the others; a worker process that dies (a driver crash, the OOM
killer) costs only the item it was drawing (its chunk's other items are retried, the culprit
alone); and the outcome of each item is plain data for `--json` (docs/batch.md has the schema).

The task functions are module-level functions named by `module:function` strings, so a Dask
worker on another machine imports them from its own installation of `viewer`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any, TextIO

from viewer.errors import ViewerError
from viewer.files import describe

if TYPE_CHECKING:
    from concurrent.futures import Future

STATUSES = ("ok", "differ", "error", "skipped")
SCHEMA = "viewer-batch/1"
MAX_CHUNK = 16  # items per task: the scheduler's cost is paid once per chunk
DIED = "the worker process died while on this item (a crash in the driver, or out of memory)"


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


@dataclass(frozen=True)
class Task:
    """What a worker runs: `func` ("module:function") on each item with the shared `options`;
    the function returns an Outcome (a failure it raises becomes one here)."""

    func: str
    options: Any
    items: tuple
    timeout: float | None = None  # seconds an item may take (--timeout), None: no limit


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


def _resolve(name: str) -> Callable[..., Outcome]:
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


@contextmanager
def _captured_warnings(into: list[str]) -> Iterator[None]:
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
def _time_limit(seconds: float | None) -> Iterator[None]:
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

    func = _resolve(task.func)
    outs = []
    for item in task.items:
        if stop is not None and stop():
            break
        t0 = time.perf_counter()
        caught: list[str] = []
        try:
            with _captured_warnings(caught), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy's RuntimeWarnings: handled or refused
                with _time_limit(task.timeout):
                    out = func(item, task.options)
        except ItemTimeout:
            why = describe(
                f"{_names(item)[0]}: stopped after {task.timeout:g} s, the per-item time "
                "limit (--timeout)"
            )
            out = Outcome(*_names(item), status="error", error=why)
        except Exception as e:  # noqa: BLE001 (an item's failure is its outcome, never the run's)
            out = Outcome(*_names(item), status="error", error=one_line(e))
        out.seconds = round(time.perf_counter() - t0, 6)
        out.warnings = caught + out.warnings
        outs.append(out)
    return outs


def _task(func: str, options: Any, items: Sequence, chunk: Sequence[int]) -> Task:
    return Task(func, options, tuple(items[i] for i in chunk), _RUN.get("timeout"))


def _names(item: Any) -> tuple[str, str]:
    return str(getattr(item, "label", item)), str(getattr(item, "output", ""))


# --------------------------------------------------------------------------- engines


def chunks(items: Sequence, workers: int) -> list[range]:
    """The items' positions in chunks: enough to keep every worker busy to the end (about 8
    each), at most MAX_CHUNK items apiece."""
    n = len(items)
    size = max(1, min(MAX_CHUNK, n // max(1, 8 * workers)))
    return [range(i, min(i + size, n)) for i in range(0, n, size)]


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
    bar = _bar(len(items), progress, what)
    if not isinstance(bar, _NoBar):
        _BAR.append(bar)
    done: dict[int, Outcome] = {}
    t_start = time.time()
    _RUN.clear()
    _RUN.update(timeout=timeout or None, interrupted=False)

    def arrived(outs: list[Outcome], chunk: Sequence[int]) -> None:
        for i, out in zip(chunk, outs, strict=False):  # a stopped chunk: its first ones
            done[i] = out
            if on_outcome is not None:
                on_outcome(out)
        bar.update(len(outs))

    def stopped() -> bool:
        return bool(_RUN.get("interrupted"))

    try:
        with _interrupts(lambda: _pressed(done, len(items))):
            if not items:  # nothing to do (--resume skipped everything): start no worker
                engine = "dask" if dask else "pool" if workers > 1 else "inline"
            elif dask:
                engine = "dask"
                _dask_run(func, items, options, workers, dask, arrived, stopped)
            elif workers > 1:
                engine = "pool"
                _pool_run(func, items, options, workers, arrived, stopped)
            else:
                engine = "inline"
                for chunk in chunks(items, 1):
                    if stopped():
                        break
                    arrived(run_task(_task(func, options, items, chunk), stopped), chunk)
    except _Abort:
        _abort_now([items[i] for i in range(len(items)) if i not in done], t_start, bar)
    finally:
        bar.close()
        _BAR.clear()
    left = Outcome("", "", status="skipped", error=LEFT)
    return [
        done.get(i) or replace(left, input=_names(items[i])[0], output=_names(items[i])[1])
        for i in range(len(items))
    ], engine


# --------------------------------------------------------------------------- Ctrl-C

LEFT = "not run: interrupted (Ctrl-C)"
DEFAULT_TIMEOUT = 600.0  # seconds an item may take (--timeout; 0: no limit)
_RUN: dict[str, Any] = {}  # the run in progress: its time limit, whether Ctrl-C stopped it


class _Abort(KeyboardInterrupt):
    """The second Ctrl-C: stop at once."""


def interrupted() -> bool:
    """Did Ctrl-C stop the last run (the summary then counts what is left as skipped)?"""
    return bool(_RUN.get("interrupted"))


def _pressed(done: dict[int, Outcome], total: int) -> str:
    c = counts(list(done.values()))
    return (
        f"viewer: interrupted: {c['ok'] + c['differ'] + c['skipped']} done, {c['error']} "
        f"failed, {total - len(done)} left; finishing the items in flight (Ctrl-C again "
        "stops at once)"
    )


@contextmanager
def _interrupts(line: Callable[[], str]) -> Iterator[None]:
    """For a run in the main thread: the first SIGINT stops starting items (one line with
    the counts, written straight to fd 2: a signal handler must not re-enter a buffered
    stream), the second raises _Abort. Elsewhere (a thread, a notebook's kernel) nothing."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(_signum: int, _frame: object) -> None:
        if not _RUN.get("interrupted"):
            _RUN["interrupted"] = True
            os.write(2, (describe(line()) + "\n").encode())
            return
        raise _Abort()

    old = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextmanager
def _children_ignore_sigint() -> Iterator[None]:
    """Worker processes started in this block inherit SIGINT ignored (Python keeps an
    ignored SIGINT at start-up): a terminal's Ctrl-C, sent to the whole process group, then
    reaches the parent alone, which decides (finish, or kill the workers)."""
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


def _abort_now(left: Sequence, since: float, bar: Any) -> None:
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
            _sweep(getattr(item, attr, None), since)
    try:  # the pool's named semaphores, unlinked as the skipped exit handlers would
        from multiprocessing import synchronize, util

        for f in list(getattr(util, "_finalizer_registry", {}).values()):
            # a private CPython name, not in typeshed (a missing one lands in the except)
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


def _sweep(output: str | None, since: float) -> None:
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
            try:
                if os.lstat(path).st_mtime >= since - 1:
                    os.unlink(path)
            except OSError:
                pass


def _pool_run(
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

    todo: list[Sequence[int]] = list(chunks(items, workers))
    for _round in (1, 2):
        broken: list[int] = []
        pool = _pool(min(workers, len(todo)))
        try:
            futures: dict = {}
            queue = list(todo)

            def refill(
                running: int,
                futures: dict = futures,
                queue: list = queue,
                pool: Any = pool,
                workers_now: int = min(workers, len(todo)),
            ) -> list:
                """Chunks go out as workers free up (one each), so that the first Ctrl-C
                finds in flight only the chunks being drawn."""
                new: list[Future] = []
                with _children_ignore_sigint():  # submit() starts the processes
                    while queue and running + len(new) < workers_now:
                        try:
                            f = pool.submit(run_task, _task(func, options, items, queue[0]))
                        except BrokenProcessPool:
                            break  # the queue goes to the next round
                        futures[f] = queue.pop(0)
                        new.append(f)
                return new

            for f in _completed(futures, stopped, refill, _Watchdog(pool, futures)):
                try:
                    arrived(f.result(), futures[f])
                except BrokenProcessPool:
                    broken.extend(futures[f])
            if not stopped():  # a broken pool leaves its queue undrawn: the next round
                broken.extend(i for c in queue for i in c)
        finally:
            _stop(pool)
        todo = [(i,) for i in broken]
        if not todo or stopped():
            return
    pool = None
    try:
        for chunk in todo:  # one at a time: a break now is this item's own
            if stopped():
                return
            pool = pool or _pool(1)
            dog = None
            try:
                with _children_ignore_sigint():
                    future = pool.submit(run_task, _task(func, options, items, chunk))
                dog = _Watchdog(pool, {future: chunk})
                outs = next(iter(_completed({future: chunk}, stopped, None, dog))).result()
            except BrokenProcessPool:
                item = items[chunk[0]]
                outs = [_overdue(item) if dog is not None and dog.fired else _died(item)]
                _stop(pool)
                pool = None
            arrived(outs, chunk)
    finally:
        if pool is not None:
            _stop(pool)


class _Watchdog:
    """The pool's backstop for --timeout: an item stuck where SIGALRM cannot reach it (a
    native call that never returns) holds its chunk past every item's limit; then the pool's
    processes are killed, its chunks run again one item a task, and the one that hangs alone
    is reported as stopped by the limit."""

    def __init__(self, pool: Any, futures: dict) -> None:
        self.pool, self.futures = pool, futures
        self.started: dict = {}
        self.fired = False

    def __call__(self, pending: set) -> None:
        limit = _RUN.get("timeout")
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


def _overdue(item: Any) -> Outcome:
    limit = _RUN.get("timeout") or 0
    why = f"{_names(item)[0]}: stopped after {limit:g} s, the per-item time limit (--timeout)"
    return Outcome(*_names(item), status="error", error=describe(why))


def _stop(pool: Any) -> None:
    """Shut a pool down without running what is still queued (after the last result nothing
    is queued anyway); on the second Ctrl-C (_Abort) the workers are killed instead."""
    import sys as _sys

    if isinstance(_sys.exc_info()[1], _Abort):
        return  # _abort_now kills them: waiting here is the hang it replaces
    pool.shutdown(wait=True, cancel_futures=True)


def _pool(workers: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


def _completed(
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


def _died(item: Any) -> Outcome:
    return Outcome(*_names(item), status="error", error=DIED)


def _dask_run(
    func: str,
    items: Sequence,
    options: Any,
    workers: int,
    address: str,
    arrived: Callable[..., None],
    stopped: Callable[[], bool] = lambda: False,
) -> None:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ViewerError("--dask needs dask.distributed: pip install 'viewer[dask]'") from None
    cluster = None
    if address == "local":
        with _children_ignore_sigint():  # its worker processes: Ctrl-C is the parent's
            cluster = _local_cluster(LocalCluster, workers)
        client = Client(cluster)
    else:
        try:
            client = Client(address, timeout=30)
        except (OSError, TimeoutError, ValueError) as e:
            raise ViewerError(
                f"--dask {describe(address)}: cannot reach the scheduler: {e}"
            ) from None
    try:
        n = max(1, len(client.scheduler_info().get("workers", {})) or workers)
        todo = chunks(items, n)
        futures = {
            client.submit(run_task, _task(func, options, items, c), pure=False): c for c in todo
        }
        pending = set(futures)
        cancelled = False
        while pending:
            ready = [f for f in pending if f.done()]
            if not ready:
                if stopped() and not cancelled:  # the queued ones go; the running finish
                    cancelled = True
                    busy = _processing(client)
                    queued = [f for f in pending if f.key not in busy]
                    client.cancel(queued)
                    pending -= set(queued)
                    continue
                time.sleep(0.05)
                continue
            for f in ready:
                pending.discard(f)
                chunk = futures[f]
                try:
                    outs = f.result()
                except Exception as e:  # noqa: BLE001 (KilledWorker and the like)
                    why = one_line(e)
                    outs = [Outcome(*_names(items[i]), status="error", error=why) for i in chunk]
                arrived(outs, chunk)
    finally:
        _quietly(client.close)
        if cluster is not None:
            _quietly(cluster.close)


def _processing(client: Any) -> set:
    """The keys the cluster's workers are running now (none known: every one queued)."""

    def executing(dask_worker: Any) -> list:
        return [ts.key for ts in dask_worker.state.executing]

    try:  # the workers' own view: the scheduler's "processing" counts their queues too
        return {k for keys in client.run(executing).values() for k in keys}
    except Exception:  # noqa: BLE001 (a worker that will not say: the scheduler's view)
        try:
            return {k for keys in client.processing().values() for k in keys}
        except Exception:  # noqa: BLE001
            return set()


def _quietly(close: Callable[[], Any]) -> None:
    """Close a Dask client or cluster with distributed's own loggers silent (a worker whose
    heartbeat races the close logs a CommClosedError traceback; an interrupted close more)."""
    names = ["distributed", "tornado", "asyncio"]
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL + 1)
    try:
        close()
    except Exception:  # noqa: BLE001 (closing: nothing more to report)
        pass
    finally:
        for n, lv in levels.items():
            logging.getLogger(n).setLevel(lv)


def _local_cluster(LocalCluster: Any, workers: int) -> Any:  # noqa: N803 (the class)
    return LocalCluster(
        n_workers=max(1, workers),
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        # CRITICAL: a worker whose heartbeat races the cluster's close logs an ERROR with
        # a traceback (distributed's CommClosedError); task failures come back through
        # their futures, not these logs.
        silence_logs=logging.CRITICAL,
    )


# --------------------------------------------------------------------------- progress


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(total: int, progress: bool | None, what: str) -> Any:
    """tqdm on stderr, with rate and ETA: on a terminal by default, or as `--progress` says.
    Without tqdm installed (the `batch` extra) there is no bar, and nothing else changes."""
    show = sys.stderr.isatty() if progress is None else progress
    if not show:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        if progress:
            print("viewer: warning: no progress bar: pip install tqdm", file=sys.stderr)
        return _NoBar()
    return tqdm(total=total, unit=what, file=sys.stderr, mininterval=0.25, dynamic_ncols=True)


_BAR: list[Any] = []  # the bar being drawn, if any: say() prints above it


def say(line: str, err: bool = True) -> None:
    """Print a line on stderr (or stdout) without tearing the progress bar."""
    stream = sys.stderr if err else sys.stdout
    if _BAR and (err or stream.isatty()):
        from tqdm import tqdm

        tqdm.write(line, file=stream)
    else:
        print(line, file=stream)


# --------------------------------------------------------------------------- flags, summary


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


def counts(outcomes: Sequence[Outcome]) -> dict[str, int]:
    c = dict.fromkeys(STATUSES, 0)
    for o in outcomes:
        c[o.status] += 1
    return c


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


def with_status(out: Outcome, status: str, error: str | None = None) -> Outcome:
    return replace(out, status=status, error=error)
