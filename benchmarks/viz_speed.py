"""Writing the Rerun recording of a 10-minute Create3 run (goal: well under a second).

    python benchmarks/viz_speed.py [--minutes 10] [--dir DIR]

Simulates the run once (cached in --dir), builds the scene (EKF, re-simulation), then times
``write_recording`` alone, and the scene building for comparison.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--dir", type=Path)
    args = ap.parse_args()
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
        args.dir = Path(tmp.name)
    from ddr_replay import pipeline
    from ddr_replay.simulation import SimulationConfig, simulate
    from ddr_replay.viz.recording import write_recording

    log = args.dir / f"sim_{args.minutes:g}min"
    if not log.exists():
        simulate(SimulationConfig(controller="intelligent", floor="rugged", duration_s=60 * args.minutes, seed=1), log)
    start = time.perf_counter()
    scene = pipeline.scene(log)
    built = time.perf_counter() - start
    start = time.perf_counter()
    info = write_recording(scene, args.dir / "replay.rrd")
    wrote = time.perf_counter() - start
    size = (args.dir / "replay.rrd").stat().st_size / 1e6
    print(
        f"{args.minutes:g}-minute run: scene (read, EKF, re-simulation) {built:.2f} s; recording "
        f"({len(info['entities'])} entities, {size:.1f} MB) written in {wrote:.3f} s; goal < 1 s: "
        f"{'met' if wrote < 1.0 else 'NOT met'}"
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
