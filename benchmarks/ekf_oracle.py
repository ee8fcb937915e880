"""A plain numpy EKF, the baseline of ``benchmarks/ekf_speed.py``: robot_localization's 15-state model
(the transfer function, Jacobian and process noise of ``ddr_replay.estimation.model``) driven one
message part at a time in a Python loop, on messages read and deserialized by rosbags.

    python benchmarks/ekf_oracle.py BAG ODOM_TOPIC IMU_TOPIC

Configuration (robot_localization's test_ekf_localization_node_bag2.yaml, frequency timer off): the
odometry's vx, vy, vz and vyaw; the IMU's roll, pitch, yaw, angular velocity and linear acceleration,
gravity removed with the IMU's own orientation. Prints the number of updates and the final state as
JSON, for the benchmark to compare with ``ddr-replay ekf``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from ddr_replay.estimation.model import process_noise, transfer_and_jacobian

GRAVITY = 9.80665
ODOM = [6, 7, 8, 11]  # vx vy vz vyaw
ORIENTATION, ANGULAR, ACCEL = [3, 4, 5], [9, 10, 11], [12, 13, 14]
ANGLES = (3, 4, 5)
Q = np.diag([0.03, 0.03, 0.04, 0.03, 0.03, 0.06, 0.025, 0.025, 0.05, 0.002, 0.002, 0.004, 0.01, 0.01, 0.01])
P0 = np.eye(15) * 1e-9
MIN_VARIANCE = 1e-9


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def rpy(q) -> tuple[float, float, float]:
    x, y, z, w = q.x, q.y, q.z, q.w
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    sr, cr, sp, cp, sy, cy = (
        math.sin(roll),
        math.cos(roll),
        math.sin(pitch),
        math.cos(pitch),
        math.sin(yaw),
        math.cos(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def measurements(path: Path, odom: str, imu: str) -> list[tuple[int, int, list[int], np.ndarray, np.ndarray]]:
    """(stamp ns, arrival order, state indices, z, R) of every message part, in stamp order."""
    rows = []
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic in (odom, imu)]
        for n, (conn, _t, data) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(data, conn.msgtype)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if conn.topic == odom:
                tw = msg.twist.twist
                cov = np.asarray(msg.twist.covariance, float).reshape(6, 6)
                z = np.array([tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z])
                rows.append((stamp, n, ODOM, z, cov[np.ix_([0, 1, 2, 5], [0, 1, 2, 5])]))
                continue
            r, p, y = rpy(msg.orientation)
            rows.append(
                (stamp, n, ORIENTATION, np.array([r, p, y]), np.asarray(msg.orientation_covariance).reshape(3, 3))
            )
            w = msg.angular_velocity
            rows.append(
                (
                    stamp,
                    n,
                    ANGULAR,
                    np.array([w.x, w.y, w.z]),
                    np.asarray(msg.angular_velocity_covariance).reshape(3, 3),
                )
            )
            a = msg.linear_acceleration
            acc = np.array([a.x, a.y, a.z]) - rotation(r, p, y).T @ np.array([0.0, 0.0, GRAVITY])
            rows.append((stamp, n, ACCEL, acc, np.asarray(msg.linear_acceleration_covariance).reshape(3, 3)))
    rows.sort(key=lambda row: (row[0], row[1]))  # stamp order; a message's parts in the node's order
    return rows


def run(rows) -> tuple[np.ndarray, int]:
    x, P = np.zeros(15), P0.copy()
    initialized, last = False, 0
    eye = np.eye(15)
    for stamp, _n, idx, z, R in rows:
        R = R.copy()
        np.fill_diagonal(R, np.maximum(np.abs(np.diag(R)), MIN_VARIANCE))
        if not initialized:
            x[idx] = z
            P[np.ix_(idx, idx)] = R
            initialized, last = True, stamp
            continue
        dt = (stamp - last) * 1e-9
        if dt > 0:
            F, J = transfer_and_jacobian(x, dt)
            x = F @ x
            P = J @ P @ J.T + dt * process_noise(Q, x, False)
            for i in ANGLES:
                x[i] = wrap(x[i])
        H = eye[idx]
        y = z - x[idx]
        for k, i in enumerate(idx):
            if i in ANGLES:
                y[k] = wrap(y[k])
        PHt = P @ H.T
        K = PHt @ np.linalg.inv(H @ PHt + R)
        x = x + K @ y
        IKH = eye - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T  # Joseph form, as the node
        for i in ANGLES:
            x[i] = wrap(x[i])
        if dt >= 0:
            last = stamp
    return x, len(rows)


def main() -> None:
    path, odom, imu = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    x, n = run(measurements(path, odom, imu))
    print(json.dumps({"updates": n, "final": x.tolist()}))


if __name__ == "__main__":
    main()
