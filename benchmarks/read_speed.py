"""Reading speed: rosbags' raw iteration, rosbags' deserialize_cdr, and ddr-replay's typed extraction.

Generates a log of N Odometry + N Imu messages (default 200k each) in both rosbag2 storages and prints
messages per second of each way of reading, and the ratios, from one run on this machine:

    python benchmarks/read_speed.py [--count 200000] [--dir DIR]

Goal: typed extraction at least 3x rosbags' deserialization.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def generate(path: Path, storage: str, count: int) -> None:
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    rng = np.random.default_rng(7)
    t0 = 1_700_000_000_000_000_000
    with LogWriter(path, storage=storage) as w:
        f = MessageFactory(w.ts)
        cov = np.diag([0.01, 0.01, 1e6, 1e6, 1e6, 0.02]).reshape(-1)
        for i in range(count):
            t = t0 + i * 10_000_000
            x, y, yaw = rng.normal(size=3)
            w.write(
                "/odom",
                t + 1_000,
                f.odometry_2d(t, x, y, yaw, 0.3, 0.5, pose_covariance=cov, twist_covariance=cov),
                "nav_msgs/msg/Odometry",
            )
            w.write(
                "/imu",
                t + 2_000,
                f.imu(
                    t,
                    angular_velocity=tuple(rng.normal(size=3)),
                    linear_acceleration=tuple(rng.normal(size=3)),
                    angular_velocity_covariance=np.eye(3).reshape(-1) * 1e-4,
                ),
                "sensor_msgs/msg/Imu",
            )


def rosbags_raw(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    n = 0
    with AnyReader([path]) as reader:
        for _c, _t, _d in reader.messages():
            n += 1
    return n


def rosbags_deserialize(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    n = 0
    with AnyReader([path]) as reader:
        for conn, _t, data in reader.messages():
            reader.deserialize(data, conn.msgtype)
            n += 1
    return n


def ddr_typed(path: Path) -> int:
    from ddr_replay.logs import open_log

    with open_log(path) as log:
        return len(log.read("/odom")) + len(log.read("/imu"))


def timed(fn, path: Path) -> tuple[float, int]:
    start = time.perf_counter()
    n = fn(path)
    return time.perf_counter() - start, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200_000, help="messages per topic")
    ap.add_argument("--dir", type=Path, help="keep the generated logs here (reused when present)")
    args = ap.parse_args()
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
        args.dir = Path(tmp.name)
    args.dir.mkdir(parents=True, exist_ok=True)
    print(f"{args.count} Odometry + {args.count} Imu messages per log")
    print(f"{'storage':8} {'rosbags raw':>14} {'rosbags deser':>14} {'ddr typed':>14}   typed/deser  typed/raw")
    for storage in ("sqlite3", "mcap"):
        path = args.dir / f"odom_imu_{args.count}_{storage}"
        if not path.exists():
            generate(path, storage, args.count)
        rates = {}
        for name, fn in (("raw", rosbags_raw), ("deser", rosbags_deserialize), ("typed", ddr_typed)):
            fn(path) if name == "typed" else None  # warm the page cache and imports once
            dt, n = timed(fn, path)
            rates[name] = n / dt
        print(
            f"{storage:8} {rates['raw']:>10,.0f}/s {rates['deser']:>10,.0f}/s {rates['typed']:>10,.0f}/s"
            f"   {rates['typed'] / rates['deser']:>10.2f}x {rates['typed'] / rates['raw']:>9.2f}x"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
