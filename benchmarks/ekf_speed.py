"""EKF replay speed, as the user runs it and in process.

Whole processes (the goal): ``ddr-replay ekf`` on a ROS 1 bag shaped like robot_localization's
test1.bag (nav_msgs/Odometry at 10 Hz, sensor_msgs/Imu at 30 Hz, 395 s; written by this script),
configured by robot_localization's test_ekf_localization_node_bag2.yaml parameters, against a plain
numpy EKF of the same model on the same bag (``benchmarks/ekf_oracle.py``: rosbags' deserialize and a
Python loop). Median of --runs fresh interpreters each (page cache warm), the ratio, and how far the
two final states are apart. Goal: ddr-replay at least 4x faster.

In process: measurement updates per second of each engine on a Create3-shaped MCAP log (default 10
minutes: /odom 20 Hz, /imu 100 Hz, lidar odometry 10 Hz, visual odometry 15 Hz), paper preset. Goal:
at least 100k updates per second for the default (fast) engine.

    python benchmarks/ekf_speed.py [--runs 5] [--minutes 10] [--dir DIR] [--no-in-process]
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


BAG_S, ODOM_HZ, IMU_HZ = 395.0, 10.0, 30.0
RL_YAML = """ekf_node:
  ros__parameters:
    frequency: 50.0
    sensor_timeout: 0.1
    two_d_mode: false
    map_frame: map
    odom_frame: odom
    base_link_frame: base_link
    world_frame: odom
    odom0: /odom
    odom0_config: [false, false, false, false, false, false, true, true, true, false, false, true, false, false, false]
    imu0: /imu/data
    imu0_config: [false, false, false, true, true, true, false, false, false, true, true, true, true, true, true]
    imu0_remove_gravitational_acceleration: true
    process_noise_covariance: [%s]
    initial_estimate_covariance: [%s]
"""


def _diag(values: list[float]) -> str:
    return ", ".join(str(values[i] if i == j else 0.0) for i in range(15) for j in range(15))


def test1_like(path: Path) -> Path:
    """A ROS 1 bag like robot_localization's test1.bag, and its parameter file beside it."""
    from ekf_oracle import Q

    from ddr_replay import geometry
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    rng = np.random.default_rng(7)
    t0 = 1_500_000_000_000_000_000
    events = sorted(
        [(round(k * 1e9 / ODOM_HZ), "/odom") for k in range(int(BAG_S * ODOM_HZ))]
        + [(round(k * 1e9 / IMU_HZ) + 3_000_000, "/imu/data") for k in range(int(BAG_S * IMU_HZ))]
    )
    twist_cov = np.diag([1e-3, 1e-3, 1e-3, 1e6, 1e6, 1e-2]).reshape(-1)
    with LogWriter(path, storage="rosbag1") as w:
        f = MessageFactory(w.ts)
        for offset, topic in events:
            t = offset / 1e9
            yaw = 0.2 * t
            if topic == "/odom":
                msg = f.odometry(
                    t0 + offset,
                    linear=(0.5 + rng.normal(0, 0.02), rng.normal(0, 0.01), rng.normal(0, 0.01)),
                    angular=(0.0, 0.0, 0.2 + rng.normal(0, 0.01)),
                    twist_covariance=twist_cov,
                )
            else:
                msg = f.imu(
                    t0 + offset,
                    frame_id="base_link",
                    orientation=tuple(geometry.from_rpy(rng.normal(0, 0.01), rng.normal(0, 0.01), yaw)),
                    angular_velocity=(rng.normal(0, 0.01), rng.normal(0, 0.01), 0.2 + rng.normal(0, 0.01)),
                    linear_acceleration=(rng.normal(0, 0.05), 0.1 + rng.normal(0, 0.05), 9.80665 + rng.normal(0, 0.05)),
                    orientation_covariance=np.eye(3).reshape(-1) * 1e-3,
                    angular_velocity_covariance=np.eye(3).reshape(-1) * 1e-4,
                    linear_acceleration_covariance=np.eye(3).reshape(-1) * 1e-2,
                )
            w.write(topic, t0 + offset + 1_000_000, msg)
    yaml = path.with_suffix(".yaml")
    yaml.write_text(RL_YAML % (_diag(list(np.diag(Q))), _diag([1e-9] * 15)))
    return path


def whole_processes(folder: Path, runs: int) -> None:
    import json
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from processes import ddr_replay, load, timed_cpu

    bag = folder / "test1_like.bag"
    if not bag.exists():
        test1_like(bag)
    # no -o: the oracle writes nothing either (fused.csv and .parquet cost about 1 s of their own: float text)
    ekf_cmd = [*ddr_replay(), "-q", "ekf", str(bag), "--config", str(bag.with_suffix(".yaml")), "--json"]
    oracle_cmd = [sys.executable, str(Path(__file__).parent / "ekf_oracle.py"), str(bag), "/odom", "/imu/data"]
    before = load()
    t_ekf, c_ekf, ekf_out = timed_cpu(ekf_cmd, runs)
    t_oracle, c_oracle, oracle_out = timed_cpu(oracle_cmd, runs)
    ours, oracle = json.loads(ekf_out), json.loads(oracle_out)
    names = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "vroll", "vpitch", "vyaw")
    apart = max(abs(ours["final"][n] - v) for n, v in zip(names, oracle["final"], strict=False))
    updates = sum(s["measurements"] for s in ours["sensors"].values())
    print(f"ROS 1 bag like test1.bag ({BAG_S:g} s, Odometry {ODOM_HZ:g} Hz, Imu {IMU_HZ:g} Hz)")
    print(f"  ({before}; after: {load()})")
    print(f"  median of {runs} whole processes; {updates} updates (ddr-replay), {oracle['updates']} (oracle)")
    print(f"  ddr-replay ekf:         {t_ekf:.2f} s (CPU {c_ekf:.2f} s)")
    print(f"  numpy EKF (ekf_oracle): {t_oracle:.2f} s (CPU {c_oracle:.2f} s)")
    print(f"  ratio {t_oracle / t_ekf:.2f}x (goal >= 4x); final states at most {apart:.1e} apart")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--dir", type=Path)
    ap.add_argument("--reference-updates", type=int, default=20_000, help="updates timed for the filterpy engine")
    ap.add_argument("--runs", type=int, default=5, help="whole processes of each, for the median")
    ap.add_argument("--no-in-process", action="store_true", help="only the whole-process comparison")
    args = ap.parse_args()
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="ddr-bench-")
        args.dir = Path(tmp.name)
    args.dir.mkdir(parents=True, exist_ok=True)
    whole_processes(args.dir, args.runs)
    if args.no_in_process:
        if tmp is not None:
            tmp.cleanup()
        return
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
