"""EKF replay speed: measurement updates per second of each engine, and the real-time factor.

Generates a Create3-shaped log (default 10 minutes: /odom 20 Hz, /imu 100 Hz, lidar odometry 10 Hz,
visual odometry 15 Hz) and replays it with the paper preset:

    python benchmarks/ekf_speed.py [--minutes 10] [--dir DIR]

Goal: at least 100k measurement updates per second for the default (fast) engine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def generate(path: Path, minutes: float) -> None:
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    rng = np.random.default_rng(1)
    t0 = 1_767_225_600_000_000_000
    duration = minutes * 60.0
    cov = np.diag([1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2]).reshape(-1)
    events = []
    for topic, rate in (("/odom", 20.0), ("/imu", 100.0), ("/odom_rf2o", 10.0), ("/visual_odom", 15.0)):
        events += [(int(k * 1e9 / rate), topic) for k in range(int(duration * rate))]
    events.sort()
    with LogWriter(path, storage="mcap") as w:
        f = MessageFactory(w.ts)
        for offset, topic in events:
            t = offset / 1e9
            stamp = t0 + offset
            x, y, yaw = 0.5 * np.cos(0.5 * t), 0.5 * np.sin(0.5 * t), 0.5 * t + np.pi / 2
            if topic == "/imu":
                w.write(
                    topic,
                    stamp + 1_000_000,
                    f.imu(
                        stamp,
                        frame_id="base_link",
                        angular_velocity=(0, 0, 0.5 + rng.normal(0, 0.01)),
                        angular_velocity_covariance=np.eye(3).reshape(-1) * 1e-4,
                    ),
                )
            else:
                noise = rng.normal(0, 0.01, 3)
                w.write(
                    topic,
                    stamp + 2_000_000,
                    f.odometry_2d(
                        stamp,
                        x + noise[0],
                        y + noise[1],
                        yaw + noise[2],
                        0.25,
                        0.5,
                        pose_covariance=cov,
                        twist_covariance=cov,
                    ),
                )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--dir", type=Path)
    ap.add_argument("--reference-updates", type=int, default=20_000, help="updates timed for the filterpy engine")
    args = ap.parse_args()
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
        args.dir = Path(tmp.name)
    path = args.dir / f"create3_{args.minutes:g}min"
    if not path.exists():
        generate(path, args.minutes)

    from ddr_replay.estimation import engine_fast, engine_filterpy
    from ddr_replay.estimation.engine_common import ProcessInputs
    from ddr_replay.logs import open_log
    from ddr_replay.pipeline.estimating import run_ekf
    from ddr_replay.scenario.presets import load_preset

    cfg = load_preset("paper")
    with open_log(path) as log:
        run_ekf(log, cfg)  # compile (or load numba's cache) and warm the page cache
        start = time.perf_counter()
        run = run_ekf(log, cfg)
        whole = time.perf_counter() - start
        duration = log.duration_s
    meas, sched = run.measurements, run.schedule
    inputs = ProcessInputs(
        cfg.initial_state,
        cfg.initial_estimate_covariance,
        cfg.process_noise_covariance,
        cfg.dynamic_process_noise_covariance,
        cfg.gravitational_acceleration,
    )
    start = time.perf_counter()
    engine_fast.run(meas, sched, inputs)
    fast_s = time.perf_counter() - start
    n_ref = min(args.reference_updates, len(sched))
    from ddr_replay.estimation.schedule import Schedule

    head = Schedule(sched.kind[:n_ref], sched.index[:n_ref], sched.t_ns[:n_ref], sched.output[:n_ref])
    start = time.perf_counter()
    engine_filterpy.run(meas, head, inputs)
    ref_s = time.perf_counter() - start
    fast_rate, ref_rate = len(sched) / fast_s, n_ref / ref_s
    print(f"log: {duration:.0f} s of Create3 data, {len(meas)} measurement updates (paper preset)")
    print(
        f"fast engine:     {fast_rate:>10,.0f} updates/s   goal >= 100,000: {'met' if fast_rate >= 1e5 else 'NOT met'}"
    )
    print(f"filterpy engine: {ref_rate:>10,.0f} updates/s   (fast / filterpy = {fast_rate / ref_rate:.1f}x)")
    print(f"whole replay (read, prepare, fuse): {whole:.2f} s, real-time factor {duration / whole:.0f}x")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
