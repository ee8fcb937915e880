"""``ddr-replay run`` on a 10-minute Create3 log as the user runs it: whole processes, cold (a fresh
interpreter each; page cache warm), median of --runs.

    python benchmarks/run_process.py [--minutes 10] [--runs 5] [--dir DIR]

Prints the median wall time of ``ddr-replay -q run LOG -o OUT --force`` and the real-time factor
(goal: at least 250x), next to a whole process that only reads every message of the same log (the
floor any tool pays) and their ratio.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from end_to_end import log_of
from processes import ddr_replay, load, timed_cpu

READ_ONLY = """
import sys
from ddr_replay.logs import open_log
with open_log(sys.argv[1]) as log:
    log.prefetch(log.topic_names)
    for topic in log.topic_names:
        log.read_raw(topic)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--dir", type=Path, help="keep the simulated log here (reused when present)")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
    root = args.dir or Path(tmp.name)
    root.mkdir(parents=True, exist_ok=True)
    log = log_of(root, args.minutes)
    ddr = ddr_replay()
    out = Path(tmp.name) / "out"
    before = load()
    t_run, c_run, _ = timed_cpu([*ddr, "-q", "run", str(log), "-o", str(out), "--force"], args.runs)
    t_read, c_read, _ = timed_cpu([sys.executable, "-c", READ_ONLY, str(log)], args.runs)
    seconds = 60 * args.minutes
    print(f"{args.minutes:g}-minute log, median of {args.runs} whole processes ({before}; after: {load()}):")
    print(
        f"  ddr-replay run (EKF, control, metrics, recording, figures, report): {t_run:.2f} s "
        f"(CPU {c_run:.2f} s), {seconds / t_run:.0f}x real time (goal >= 250x)"
    )
    print(
        f"  a process that only reads every message:                         {t_read:.2f} s "
        f"(CPU {c_read:.2f} s); run / read {t_run / t_read:.1f}x"
    )
    tmp.cleanup()


if __name__ == "__main__":
    main()
