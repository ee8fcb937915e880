"""Timing whole processes, as a user runs commands: a fresh interpreter each time (the page cache warm),
the median of several runs. The benchmarks that compare whole processes share these."""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path


def ddr_replay() -> list[str]:
    """The installed ``ddr-replay`` command, else the CLI module run by this interpreter."""
    exe = shutil.which("ddr-replay")
    return [exe] if exe else [sys.executable, "-m", "cli.main"]


def timed(cmd: list[str], runs: int, *, cwd: Path | None = None) -> tuple[float, str]:
    """(median wall time of ``runs`` runs of ``cmd``, the last run's stdout); a failing run raises."""
    times, stdout = [], ""
    for _ in range(runs):
        start = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=cwd)
        times.append(time.perf_counter() - start)
        stdout = done.stdout
    return statistics.median(times), stdout


def median_s(cmd: list[str], runs: int, *, cwd: Path | None = None) -> float:
    return timed(cmd, runs, cwd=cwd)[0]
