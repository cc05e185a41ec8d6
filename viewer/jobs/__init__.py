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

The package, one module a job: `outcomes` (what an item comes to), `tasks` (one chunk run in
a process), `engines` (`run_all`), `pool` and `cluster` (the process pool and Dask),
`interrupts` (Ctrl-C), `progress` (the bar), `flags` (the shared flags), `summary` (the exit
status and `--json`). Every public name is importable from `viewer.jobs`.
"""

from viewer.jobs.engines import run_all
from viewer.jobs.flags import (
    DEFAULT_TIMEOUT,
    add_flags,
    common_flags,
    only_with_many,
    timeout_of,
    workers_of,
)
from viewer.jobs.interrupts import interrupted
from viewer.jobs.outcomes import (
    DIED,
    LEFT,
    SCHEMA,
    STATUSES,
    Outcome,
    counts,
    one_line,
    with_status,
)
from viewer.jobs.progress import say
from viewer.jobs.summary import exit_status, print_summary, summary
from viewer.jobs.tasks import MAX_CHUNK, ItemTimeout, Task, chunks, run_task

__all__ = [
    "DEFAULT_TIMEOUT",
    "DIED",
    "LEFT",
    "MAX_CHUNK",
    "SCHEMA",
    "STATUSES",
    "ItemTimeout",
    "Outcome",
    "Task",
    "add_flags",
    "chunks",
    "common_flags",
    "counts",
    "exit_status",
    "interrupted",
    "one_line",
    "only_with_many",
    "print_summary",
    "run_all",
    "run_task",
    "say",
    "summary",
    "timeout_of",
    "with_status",
    "workers_of",
]
