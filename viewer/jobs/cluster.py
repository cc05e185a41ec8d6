"""The Dask engine (`--dask ADDRESS|local`): the chunks as tasks on a scheduler or on a
LocalCluster of --workers processes; on the first Ctrl-C the queued ones are cancelled and
the running ones finish."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

from viewer.errors import ViewerError
from viewer.files import describe
from viewer.jobs.interrupts import children_ignore_sigint
from viewer.jobs.outcomes import Outcome, names, one_line
from viewer.jobs.tasks import chunks, run_task, task_of


def dask_run(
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
        with children_ignore_sigint():  # its worker processes: Ctrl-C is the parent's
            cluster = local_cluster(LocalCluster, workers)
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
            client.submit(run_task, task_of(func, options, items, c), pure=False): c for c in todo
        }
        pending = set(futures)
        cancelled = False
        while pending:
            ready = [f for f in pending if f.done()]
            if not ready:
                if stopped() and not cancelled:  # the queued ones go; the running finish
                    cancelled = True
                    busy = processing(client)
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
                    outs = [Outcome(*names(items[i]), status="error", error=why) for i in chunk]
                arrived(outs, chunk)
    finally:
        quietly(client.close)
        if cluster is not None:
            quietly(cluster.close)


def processing(client: Any) -> set:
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


def quietly(close: Callable[[], Any]) -> None:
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


def local_cluster(LocalCluster: Any, workers: int) -> Any:  # noqa: N803 (the class)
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
