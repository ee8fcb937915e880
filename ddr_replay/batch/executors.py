"""Run independent tasks: in this process, in local processes, or on a Dask cluster.

Every executor calls ``fn(task)`` once per task and hands each result to ``done`` as it completes
(in completion order). ``fn`` must be a module-level function and its tasks picklable.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Sequence
from typing import Any

from ddr_replay.errors import UsageError
from ddr_replay.machine import usable_cores

SCHEDULER_ENV = "DDR_REPLAY_SCHEDULER"


def run_tasks(
    fn: Callable, tasks: Sequence, done: Callable[[Any], None], *, workers: int | None = None, scheduler=None
) -> str:
    """Returns a description of the executor used. ``scheduler``: a Dask scheduler address
    (``tcp://host:8786``), a ``distributed.Client``, None for ``$DDR_REPLAY_SCHEDULER`` or else
    local processes (``workers``, default the core count; 1 runs in this process), False for local
    processes in any case."""
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV) or None
    if scheduler is not None and scheduler is not False:
        return _dask(fn, tasks, done, scheduler)
    workers = max(1, min(workers or usable_cores(), len(tasks) or 1))
    if workers == 1:
        for task in tasks:
            done(fn(task))
        return "this process"
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init) as pool:
        try:
            for future in as_completed([pool.submit(fn, task) for task in tasks]):
                done(future.result())
        except BaseException:  # Ctrl-C, SIGTERM, a failed task: the workers end now, not after their tasks
            _end_workers(pool)
            raise
    return f"{workers} local processes"


def _worker_init() -> None:
    import signal

    def _exit(_signum, _frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the unwinding must not be cut short
        raise SystemExit(143)  # unwinds a task (its temporaries go); an idle worker exits quietly

    signal.signal(signal.SIGTERM, _exit)


def _end_workers(pool) -> None:
    """SIGTERM to each worker (they unwind as the parent does: temporaries removed), then SIGKILL."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:  # 2 s in all, under the CLI's SIGTERM redelivery (3 s)
        proc.join(max(0.0, 2.0 / len(procs)))
        if proc.is_alive():
            proc.kill()


_ADDRESS = re.compile(
    r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>[A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:.]+\])(?::(?P<port>\d{1,5}))?/?$"
)
SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")


def check_scheduler(address: str) -> None:
    """A UsageError unless ``address`` has the form of a Dask scheduler address, tcp://HOST:PORT."""
    m = _ADDRESS.match(address.strip())
    bad = (
        m is None
        or (m.group("scheme") or "tcp") not in SCHEMES
        or (m.group("port") is not None and not 1 <= int(m.group("port")) <= 65535)
    )
    if bad:
        raise UsageError(
            f"`scheduler` {address!r}: not a scheduler address; write tcp://HOST:PORT "
            f"(schemes: {', '.join(SCHEMES)}; ports 1-65535)"
        )


def _dask(fn: Callable, tasks: Sequence, done: Callable[[Any], None], scheduler) -> str:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UsageError("`scheduler` needs Dask: pip install 'ddr-replay[dask]'") from None
    if isinstance(scheduler, Client):
        client, own = scheduler, False
    else:
        check_scheduler(str(scheduler))
        try:
            client = Client(str(scheduler), timeout=10)
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            raise UsageError(f"`scheduler` {scheduler}: cannot connect ({err})") from None
        own = True
    try:
        futures = client.map(fn, list(tasks), pure=False)
        for future in as_completed(futures):
            done(future.result())
        return f"Dask at {client.scheduler.address}"
    finally:
        if own:
            client.close()
