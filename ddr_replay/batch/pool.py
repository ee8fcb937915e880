"""Workers that outlive one batch of tasks: a search hands them batch after batch, and each worker
keeps what it prepared for earlier tasks (an open log) for the next ones. The same executors as
``run_tasks``: this process, local processes, or a Dask cluster."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from ddr_replay.batch.executors import SCHEDULER_ENV, _end_workers, _worker_init, check_scheduler
from ddr_replay.errors import UsageError
from ddr_replay.machine import usable_cores

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor


class TaskPool:
    """``with TaskPool(workers, scheduler) as pool: pool.map(fn, tasks)`` (results in task order).
    ``scheduler``: as ``run_tasks`` (None: ``$DDR_REPLAY_SCHEDULER``, else ``workers`` local
    processes, 1 runs in this process)."""

    def __init__(self, workers: int | None = None, scheduler=None) -> None:
        if scheduler is None:
            scheduler = os.environ.get(SCHEDULER_ENV) or None
        self.scheduler = scheduler
        self.workers = max(1, workers or usable_cores())
        self._pool: ProcessPoolExecutor | None = None
        self._client: Any = None  # a distributed.Client (Dask is optional)
        self._own_client = False
        self.description = "this process"

    def __enter__(self) -> TaskPool:
        if self.scheduler is not None and self.scheduler is not False:
            try:
                from distributed import Client
            except ImportError:
                raise UsageError("`scheduler` needs Dask: pip install 'ddr-replay[dask]'") from None
            if isinstance(self.scheduler, Client):
                self._client = self.scheduler
            else:
                check_scheduler(str(self.scheduler))
                try:
                    self._client = Client(str(self.scheduler), timeout=10)
                except (OSError, TimeoutError, ValueError, TypeError) as err:
                    raise UsageError(f"`scheduler` {self.scheduler}: cannot connect ({err})") from None
                self._own_client = True
            self.description = f"Dask at {self._client.scheduler.address}"
        elif self.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_worker_init)
            self.description = f"{self.workers} local processes"
        return self

    def map(self, fn: Callable, tasks: Sequence) -> list:
        if self._client is not None:
            return self._client.gather(self._client.map(fn, list(tasks), pure=False))
        if self._pool is not None:
            return list(self._pool.map(fn, tasks))
        return [fn(task) for task in tasks]

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._pool is not None:
            if exc_type is None:
                self._pool.shutdown(wait=True)
            else:  # Ctrl-C, SIGTERM, a failed task: the workers end now
                _end_workers(self._pool)
        if self._client is not None and self._own_client:
            self._client.close()
