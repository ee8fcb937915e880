"""Batches of independent tasks: parameter grids, the executors that run them (local processes, or a
Dask cluster), and the record of finished tasks that makes a batch resumable."""

from ddr_replay.batch.executors import run_tasks
from ddr_replay.batch.grid import NAMESPACES, Grid, load_grid
from ddr_replay.batch.store import TaskStore, log_identity, task_id

__all__ = ["NAMESPACES", "Grid", "TaskStore", "load_grid", "log_identity", "run_tasks", "task_id"]
