"""How fast ``ddr-replay --help`` answers (goal: under 0.5 s; evo's CLI takes 0.5 s).

    python benchmarks/cli_startup.py [--runs 10]

Prints the median wall time of ``ddr-replay --help`` and of a bare ``python -c pass``, and their ratio.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time


def median_time(cmd: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args()
    exe = shutil.which("ddr-replay")
    cmd = [exe, "--help"] if exe else [sys.executable, "-m", "cli.main", "--help"]
    help_s = median_time(cmd, args.runs)
    bare_s = median_time([sys.executable, "-c", "pass"], args.runs)
    print(
        f"ddr-replay --help: {help_s * 1000:.0f} ms (median of {args.runs}); python -c pass: {bare_s * 1000:.0f} ms; "
        f"ratio {help_s / bare_s:.1f}x; goal < 500 ms: {'met' if help_s < 0.5 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
