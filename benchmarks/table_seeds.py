"""Table I over several seeds: is the intelligent controller's lead over FBL bigger than the spread
between runs?

The sample set holds one run per scenario, and on the realistic sensor suite (a room, scans, scan
odometry and wheel/visual odometry that drift, the EKF in the loop) one run's Table I moves from seed
to seed by more than some of its rows' differences. This simulates the rugged-floor pair of the
sample set (`create3_fbl_rugged`, `create3_intelligent_rugged`: same room, lidar and duration) for
each seed, prints each seed's five rows and change, how many seeds the intelligent controller wins on
each row, and Table I over all seeds (mean and standard deviation, `ddr-replay table` with several
runs per side). Tracking errors against the fused estimate (what the controller steered by), as
`table` computes them by default; `--state ground_truth` judges against the true pose instead.

    python benchmarks/table_seeds.py [--seeds 12 13 ...] [--workers 2] [--dir DIR] [--state fused]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent))
from samples import sample_config  # noqa: E402

ROWS = ("E_x", "E_y", "E_theta", "E_v", "E_omega")


def sample_configs():
    return sample_config("create3_fbl_rugged"), sample_config("create3_intelligent_rugged")


def simulate_one(job: tuple[str, int, Path]) -> Path:
    from ddr_replay.simulation import simulate

    side, seed, folder = job
    fbl, intelligent = sample_configs()
    cfg = dataclasses.replace(fbl if side == "fbl" else intelligent, seed=seed)
    out = folder / f"{side}_{seed}"
    if not out.exists():
        simulate(cfg, out, storage="mcap")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(12, 20)))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dir", type=Path, help="keep the simulated logs here (reused when present)")
    ap.add_argument("--state", default="fused", help="the judged state (fused, ground_truth, ...)")
    args = ap.parse_args()
    from ddr_replay.metrics.table import render
    from ddr_replay.pipeline.measuring import metrics, table

    tmp = tempfile.TemporaryDirectory(prefix="ddr-table-seeds-")
    folder = args.dir or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    jobs = [(side, seed, folder) for seed in args.seeds for side in ("fbl", "intelligent")]
    print(f"simulating {len(jobs)} runs of 75 s ...", file=sys.stderr)
    with ProcessPoolExecutor(args.workers) as pool:
        logs = list(pool.map(simulate_one, jobs))
    fbl_logs, ic_logs = logs[0::2], logs[1::2]
    wins = dict.fromkeys(ROWS, 0)
    print(f"judged state: {args.state}")
    print("| seed | " + " | ".join(f"{r} FBL -> IC (change %)" for r in ROWS) + " |")
    print("|---" * (len(ROWS) + 1) + "|")
    for seed, f, c in zip(args.seeds, fbl_logs, ic_logs, strict=True):
        mf, mc = metrics(f, state=args.state), metrics(c, state=args.state)
        cells = []
        for r in ROWS:
            change = 100.0 * (mf[r] - mc[r]) / mf[r]
            wins[r] += mc[r] < mf[r]
            cells.append(f"{mf[r]:.4f} -> {mc[r]:.4f} ({change:+.1f})")
        print(f"| {seed} | " + " | ".join(cells) + " |")
    print()
    n = len(args.seeds)
    print("seeds the intelligent controller wins, per row: " + ", ".join(f"{r} {wins[r]}/{n}" for r in ROWS))
    out = table(fbl_logs, ic_logs, state=args.state)
    print()
    print(f"Table I over {len(args.seeds)} seeds (mean ± std):")
    print(render(out, "markdown"))


if __name__ == "__main__":
    main()
