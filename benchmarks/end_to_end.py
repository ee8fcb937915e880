"""End to end: a 10-minute Create3 log (lidar and visual odometry included) through `ddr-replay run`.

    python benchmarks/end_to_end.py [--minutes 10] [--dir DIR] [--repeat 3] [--memory-minutes 60]

Prints the wall time of each stage and of the whole run, the real-time factor, and each stage as a
ratio of the raw read of the same log (numbers that compare across machines). With
--memory-minutes it also runs a log of that length in a fresh process and prints its peak memory.
Goals: at least 300x real time end to end on the 2-core machine, under 500 MB for an hour.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def log_of(root: Path, minutes: float) -> Path:
    from ddr_replay.simulation import SimulationConfig, simulate

    path = root / f"sim_{minutes:g}min"
    if not path.exists():
        simulate(SimulationConfig(controller="intelligent", floor="rugged", duration_s=60 * minutes, seed=1), path)
    return path


def raw_read(path: Path) -> float:
    from ddr_replay.logs import open_log

    start = time.perf_counter()
    with open_log(path) as log:
        log.prefetch(log.topic_names)  # one pass over the file, every message's bytes in memory
        for topic in log.topic_names:
            log.read_raw(topic)
    return time.perf_counter() - start


def peak_rss_mb() -> float:
    """This process's peak resident memory. Linux: VmHWM, which starts afresh with the program;
    getrusage's ru_maxrss survives exec, so a child forked from a big parent would report the
    parent's size."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / (1024 * 1024 if sys.platform == "darwin" else 1024)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--dir", type=Path)
    ap.add_argument("--memory-minutes", type=float)
    ap.add_argument("--repeat", type=int, default=3, help="runs to take the best of")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:  # the memory probe: one run in this process, then report its peak RSS
        from ddr_replay import pipeline

        pipeline.run_one(args.child, args.child.parent / "mem_out")
        print(json.dumps({"peak_mb": peak_rss_mb()}))
        return
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
        args.dir = Path(tmp.name)
    from ddr_replay import pipeline

    path = log_of(args.dir, args.minutes)
    pipeline.run_one(path, args.dir / "warm")  # numba's cache, imports, the page cache
    raw = min(raw_read(path) for _ in range(args.repeat))
    best = None
    wholes = []
    for _ in range(args.repeat):  # the best of several: a shared machine is noisy
        start = time.perf_counter()
        summary = pipeline.run_one(path, args.dir / "run")
        whole = time.perf_counter() - start
        wholes.append(whole)
        if best is None or whole < best[0]:
            best = (whole, summary)
    whole, summary = best
    duration = summary["log"]["duration_s"]
    print(f"{duration:.0f} s log, {summary['log']['messages']} messages; raw read {raw:.3f} s")
    print(f"{'stage':12} {'seconds':>8} {'x raw read':>10}")
    for name, seconds in summary["stage_s"].items():
        print(f"{name:12} {seconds:8.3f} {seconds / raw:10.2f}")
    for name, seconds in summary["output_s"].items():
        print(f"  {name:10} {seconds:8.3f} {seconds / raw:10.2f}  (within outputs)")
    print(
        f"{'whole run':12} {whole:8.3f} {whole / raw:10.2f}  (best of {len(wholes)}; median "
        f"{sorted(wholes)[len(wholes) // 2]:.3f} s)"
    )
    rtf = duration / whole
    print(f"real-time factor {rtf:.0f}x (goal >= 300x: {'met' if rtf >= 300 else 'NOT met'})")
    if args.memory_minutes:
        hour = log_of(args.dir, args.memory_minutes)
        out = subprocess.run(
            [sys.executable, __file__, "--child", str(hour)], capture_output=True, text=True, check=True
        )
        peak = json.loads(out.stdout.strip().splitlines()[-1])["peak_mb"]
        print(
            f"peak memory, {args.memory_minutes:g}-minute log: {peak:.0f} MB (goal < 500 MB: "
            f"{'met' if peak < 500 else 'NOT met'})"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
