"""Run independent tasks: in this process, in local processes, or on a Dask cluster.

Every executor calls ``fn(task)`` once per task and hands each result to ``done`` as it completes
(in completion order). ``fn`` must be a module-level function and its tasks picklable.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from ddr_replay.errors import UsageError

SCHEDULER_ENV = "DDR_REPLAY_SCHEDULER"


def run_tasks(fn: Callable, tasks: Sequence, done: Callable[[object], None], *, workers: int | None = None,
              scheduler=None) -> str:
    """Returns a description of the executor used. ``scheduler``: a Dask scheduler address
    (``tcp://host:8786``), a ``distributed.Client``, None for ``$DDR_REPLAY_SCHEDULER`` or else
    local processes (``workers``, default the core count; 1 runs in this process), False for local
    processes in any case."""
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV) or None
    if scheduler is not None and scheduler is not False:
        return _dask(fn, tasks, done, scheduler)
    workers = max(1, min(workers or os.cpu_count() or 1, len(tasks) or 1))
    if workers == 1:
        for task in tasks:
            done(fn(task))
        return "this process"
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers) as pool:
        for future in as_completed([pool.submit(fn, task) for task in tasks]):
            done(future.result())
    return f"{workers} local processes"


def _dask(fn: Callable, tasks: Sequence, done: Callable[[object], None], scheduler) -> str:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("--scheduler needs Dask: pip install 'ddr-replay[dask]'") from None
    client, own = (scheduler, False) if isinstance(scheduler, Client) else (None, True)
    if own:
        try:
            client = Client(str(scheduler), timeout=10)
        except (OSError, TimeoutError) as err:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({err})") from None
    try:
        futures = client.map(fn, list(tasks), pure=False)
        for future in as_completed(futures):
            done(future.result())
        return f"Dask at {client.scheduler.address}"
    finally:
        if own:
            client.close()
