"""The cores a process may use: its CPU affinity, which a container or taskset limits."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this platform")
def test_workers_default_to_the_cores_the_process_may_use():
    # pinned to one core, the default worker count of sweep/tune/run is 1, whatever the machine has
    code = (
        "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))});"
        "from ddr_replay.machine import usable_cores; from ddr_replay.batch.pool import TaskPool;"
        "print(usable_cores(), TaskPool().workers)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["1", "1"]
    from ddr_replay.machine import usable_cores

    assert usable_cores() == len(os.sched_getaffinity(0))
