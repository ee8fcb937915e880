"""Timing whole processes, as a user runs commands: a fresh interpreter each time (the page cache warm),
the median of several runs. The benchmarks that compare whole processes share these.

Bytecode as an installed package has it: pip compiles every module at install time, but a development
checkout run with PYTHONDONTWRITEBYTECODE=1 compiles each edited module again in every process. The
processes timed here share a bytecode cache of their own (PYTHONPYCACHEPREFIX in a temporary folder,
filled by one run that is not counted), peers and ddr-replay alike."""

from __future__ import annotations

import atexit
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CACHE = tempfile.TemporaryDirectory(prefix="ddr-bench-pycache-")
atexit.register(_CACHE.cleanup)


def ddr_replay() -> list[str]:
    """The installed ``ddr-replay`` command, else the CLI module run by this interpreter."""
    exe = shutil.which("ddr-replay")
    return [exe] if exe else [sys.executable, "-m", "cli.main"]


def load() -> str:
    """The machine's load averages (1, 5, 15 minutes), to print next to every timing."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = _CACHE.name
    return env


def _cpu_of_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed_cpu(cmd: list[str], runs: int, *, cwd: Path | None = None) -> tuple[float, float, str]:
    """(median wall time, median CPU time of the process and its children, the last run's stdout) of
    ``runs`` runs of ``cmd`` after one uncounted run; a failing run raises."""
    env = _env()
    subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=cwd, env=env)
    walls, cpus, stdout = [], [], ""
    for _ in range(runs):
        cpu0, start = _cpu_of_children(), time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=cwd, env=env)
        walls.append(time.perf_counter() - start)
        cpus.append(_cpu_of_children() - cpu0)
        stdout = done.stdout
    return statistics.median(walls), statistics.median(cpus), stdout


def timed(cmd: list[str], runs: int, *, cwd: Path | None = None) -> tuple[float, str]:
    """(median wall time of ``runs`` runs of ``cmd``, the last run's stdout); a failing run raises."""
    wall, _cpu, stdout = timed_cpu(cmd, runs, cwd=cwd)
    return wall, stdout


def median_s(cmd: list[str], runs: int, *, cwd: Path | None = None) -> float:
    return timed(cmd, runs, cwd=cwd)[0]
