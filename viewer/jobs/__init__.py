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

from typing import TYPE_CHECKING

# Each public name's module. Imported on first use (PEP 562): a single `viewer shot` reads
# only the flags, and the engines, pool, Dask and task modules cost 2.8 ms of its start.
_WHERE = {
    "run_all": "engines",
    "DEFAULT_TIMEOUT": "flags",
    "add_flags": "flags",
    "common_flags": "flags",
    "only_with_many": "flags",
    "timeout_of": "flags",
    "workers_of": "flags",
    "interrupted": "interrupts",
    "DIED": "outcomes",
    "LEFT": "outcomes",
    "SCHEMA": "outcomes",
    "STATUSES": "outcomes",
    "Outcome": "outcomes",
    "counts": "outcomes",
    "one_line": "outcomes",
    "with_status": "outcomes",
    "say": "progress",
    "exit_status": "summary",
    "print_summary": "summary",
    "summary": "summary",
    "MAX_CHUNK": "tasks",
    "ItemTimeout": "tasks",
    "Task": "tasks",
    "chunks": "tasks",
    "run_task": "tasks",
}

if TYPE_CHECKING:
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


def __getattr__(name: str) -> object:
    """A public name, from its module on first use (then kept here)."""
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'viewer.jobs' has no attribute {name!r}")
    import importlib

    module = importlib.import_module(f"viewer.jobs.{where}")
    # Every name of that module at once: importing viewer.jobs.summary sets this package's
    # `summary` to the module, which the function of that name must replace.
    for other, at in _WHERE.items():
        if at == where:
            globals()[other] = getattr(module, other)
    return globals()[name]


def __dir__() -> list[str]:
    return sorted(__all__)
