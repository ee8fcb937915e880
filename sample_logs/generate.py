"""Regenerate the bundled sample logs, bit for bit: ``python sample_logs/generate.py [--out DIR]``.

For now one log: a Create3 driving the paper's circle (r = 0.5 m, w = 0.5 rad/s) with exact
kinematics and seeded sensor noise, no controller in the loop. It gives the commands something real
to read; the closed-loop simulator (issue 5) will add the FBL / intelligent-controller runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ddr_replay import geometry
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.writer import LogWriter

T0 = 1_767_225_600_000_000_000  # 2026-01-01 00:00:00 UTC
WHEEL_BASE = 0.233  # m, Create3
WHEEL_RADIUS = 0.03575  # m


def circle_state(t: float, r: float = 0.5, w: float = 0.5) -> tuple[float, float, float, float, float]:
    """x, y, yaw, v, yaw rate of the circle x = r cos(wt), y = r sin(wt) (counter-clockwise)."""
    return r * np.cos(w * t), r * np.sin(w * t), w * t + np.pi / 2, r * abs(w), w


def write_kinematic_circle(path: Path, *, duration_s: float = 30.0, seed: int = 1) -> Path:
    rng = np.random.default_rng(seed)
    scenario = {
        "generator": "sample_logs/generate.py: exact circle kinematics, seeded sensor noise, no controller",
        "preset": "create3",
        "controller": "none",
        "seed": seed,
        "reference": {"kind": "circle", "cx": 0.0, "cy": 0.0, "r": 0.5, "omega": 0.5, "t0_ns": T0},
        "controller_start_ns": T0,
    }
    odom_cov = np.diag([1e-4, 1e-4, 1e6, 1e6, 1e6, 1e-3]).reshape(-1)
    with LogWriter(path, storage="mcap-file", scenario=scenario) as w:
        f = MessageFactory(w.ts)
        w.write("/tf_static", T0, f.tf_message([
            f.transform_stamped(T0, "base_link", "imu_link", (0.0, 0.0, 0.05), (0.0, 0.0, 0.0, 1.0)),
        ]))
        # Each topic at its Create3 rate; messages of all topics interleaved in time order.
        events = []
        for topic, rate in (("/odom", 20.0), ("/imu", 100.0), ("/wheel_vels", 62.5), ("/cmd_vel", 20.0)):
            k = np.arange(int(duration_s * rate))
            events += [(int(round(i * 1e9 / rate)), topic) for i in k]
        for offset, topic in sorted(events):
            t_ns = T0 + offset
            t = offset / 1e9
            x, y, yaw, v, wz = circle_state(t)
            if topic == "/odom":
                w.write("/odom", t_ns + 2_000_000, f.odometry_2d(
                    t_ns, x + rng.normal(0, 0.002), y + rng.normal(0, 0.002), yaw, v + rng.normal(0, 0.005), wz,
                    pose_covariance=odom_cov, twist_covariance=odom_cov))
                w.write("/tf", t_ns + 2_100_000, f.tf_message([
                    f.transform_stamped(t_ns, "odom", "base_link", (x, y, 0.0), tuple(geometry.from_rpy(0, 0, yaw)))]))
            elif topic == "/imu":
                w.write("/imu", t_ns + 1_000_000, f.imu(
                    t_ns, orientation=tuple(geometry.from_rpy(0, 0, yaw)),
                    angular_velocity=(0.0, 0.0, wz + 0.003 + rng.normal(0, 0.002)),
                    linear_acceleration=(rng.normal(0, 0.02), v * wz + rng.normal(0, 0.02), 9.80665),
                    orientation_covariance=np.eye(3).reshape(-1) * 1e-3,
                    angular_velocity_covariance=np.eye(3).reshape(-1) * 4e-6,
                    linear_acceleration_covariance=np.eye(3).reshape(-1) * 4e-4))
            elif topic == "/wheel_vels":
                left = (v - wz * WHEEL_BASE / 2) / WHEEL_RADIUS
                right = (v + wz * WHEEL_BASE / 2) / WHEEL_RADIUS
                w.write("/wheel_vels", t_ns + 500_000, f.wheel_vels(t_ns, left, right))
            else:
                w.write("/cmd_vel", t_ns + 100_000, f.twist((v, 0.0, 0.0), (0.0, 0.0, wz)))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent)
    args = ap.parse_args()
    target = args.out / "create3_circle_kinematic.mcap"
    if target.exists():
        target.unlink()
    write_kinematic_circle(target)
    print(f"wrote {target} ({target.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
