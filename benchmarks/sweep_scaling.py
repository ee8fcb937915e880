"""Sweep throughput: tasks per minute with 1 and 2 local worker processes on the sample logs.

    python benchmarks/sweep_scaling.py [--workers 1,2] [--logs 4]

The grid (3 learning rates x 2 visual-odometry covariance scales) over the first --logs sample logs;
each worker count runs the same tasks into a fresh folder. Prints tasks per minute and the scaling
against one worker (ideal: the worker count, on a machine with that many free cores).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

GRID = "grid:\n  controller.eta: [0.0, 0.4, 0.8]\n  ekf.sensor.vo.covariance_scale: [1.0, 10.0]\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--logs", type=int, default=4)
    args = ap.parse_args()
    from ddr_replay import pipeline

    samples = Path(__file__).resolve().parents[1] / "sample_logs"
    logs = sorted(p for p in samples.iterdir() if p.name not in ("README.md", "generate.py"))[: args.logs]
    counts = [int(w) for w in args.workers.split(",")]
    print(f"{len(logs)} sample logs x 6 points; {os.cpu_count()} cores")
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        grid = Path(tmp) / "grid.yaml"
        grid.write_text(GRID)
        pipeline.sweep(logs[:1], grid, Path(tmp) / "warm", workers=1)  # imports, numba's cache, the page cache
        for n in counts:
            start = time.perf_counter()
            summary = pipeline.sweep(logs, grid, Path(tmp) / f"w{n}", workers=n)
            elapsed = time.perf_counter() - start
            rates[n] = summary["tasks"] / elapsed * 60
            print(
                f"{n} worker(s): {summary['tasks']} tasks in {elapsed:.1f} s, {rates[n]:.0f} tasks/min, "
                f"scaling {rates[n] / rates[counts[0]]:.2f}x ({summary['failed']} failed)"
            )


if __name__ == "__main__":
    main()
