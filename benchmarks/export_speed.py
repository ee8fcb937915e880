"""``ddr-replay export`` of /odom and /imu in one command, against rosbags deserializing the same
messages in one process: whole processes, cold (a fresh interpreter each; page cache warm).

    python benchmarks/export_speed.py [--count 100000] [--runs 5] [--dir DIR] [--format parquet|csv]

Generates (or reuses, with --dir) a rosbag2 MCAP log of N Odometry + N Imu messages, then prints the
median wall time of ``ddr-replay export LOG --topic /odom --topic /imu -o OUT`` and of
``python -c "<AnyReader over every message, deserialize each>"``, and the ratio (goal: export at
least 2x faster than the deserialization alone).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from processes import ddr_replay, load, timed_cpu
from read_speed import generate  # the same log as the reading benchmark

DESERIALIZE = """
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
n = 0
with AnyReader([Path(sys.argv[1])]) as reader:
    for conn, _t, data in reader.messages():
        reader.deserialize(data, conn.msgtype)
        n += 1
print(n)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=100_000, help="messages per topic")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--dir", type=Path, help="keep the generated log here (reused when present)")
    ap.add_argument("--format", default="parquet", choices=("parquet", "csv"))
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
    folder = args.dir or Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / f"odom_imu_{args.count}_mcap"
    if not log.exists():
        generate(log, "mcap", args.count)
    ddr = ddr_replay()
    out = Path(tmp.name) / "export"
    export = [
        *ddr,
        "-q",
        "export",
        str(log),
        "--topic",
        "/odom",
        "--topic",
        "/imu",
        "-o",
        str(out),
        "--format",
        args.format,
        "--force",
    ]
    before = load()
    t_export, c_export, _ = timed_cpu(export, args.runs)
    t_rosbags, c_rosbags, _ = timed_cpu([sys.executable, "-c", DESERIALIZE, str(log)], args.runs)
    print(f"{args.count} Odometry + {args.count} Imu (MCAP), median of {args.runs} whole processes")
    print(f"  ({before}; after: {load()})")
    print(f"  ddr-replay export /odom /imu -> {args.format}: {t_export:.2f} s (CPU {c_export:.2f} s)")
    print(f"  rosbags deserialize every message:      {t_rosbags:.2f} s (CPU {c_rosbags:.2f} s)")
    print(f"  ratio {t_rosbags / t_export:.2f}x (goal >= 2x)")
    tmp.cleanup()


if __name__ == "__main__":
    main()
