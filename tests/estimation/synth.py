"""Small logs with known motion for the EKF tests (closed-form expectations)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ddr_replay import geometry
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.writer import LogWriter
from ddr_replay.records import STATE_NAMES

T0 = 1_700_000_000_000_000_000
COV6 = np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4]).reshape(-1)


def write(path: Path, streams: dict[str, list[tuple[int, object, str]]], *, static_tf=()) -> Path:
    """streams: topic -> [(log_ns, message, msgtype)]; static_tf: (parent, child, xyz, rpy)."""
    events = sorted((t, topic, msg, mt) for topic, items in streams.items() for t, msg, mt in items)
    with LogWriter(path, storage="mcap") as w:
        f = MessageFactory(w.ts)
        if static_tf:
            w.write(
                "/tf_static",
                T0 - 1,
                f.tf_message(
                    [
                        f.transform_stamped(T0, parent, child, xyz, tuple(geometry.from_rpy(*rpy)))
                        for parent, child, xyz, rpy in static_tf
                    ]
                ),
            )
        for t, topic, msg, mt in events:
            w.write(topic, t, msg, mt)
    return path


def factory() -> MessageFactory:
    from ddr_replay.logs.typesys import writer_typestore

    return MessageFactory(writer_typestore())


def odom_stream(
    times_s,
    *,
    x=None,
    y=None,
    yaw=None,
    vx=None,
    vyaw=None,
    frame="odom",
    child="base_link",
    pose_cov=COV6,
    twist_cov=COV6,
    latency_ns=1_000_000,
):
    f = factory()
    n = len(times_s)
    z = np.zeros(n)
    x, y, yaw, vx, vyaw = (
        z if v is None else np.broadcast_to(np.asarray(v, float), (n,)) for v in (x, y, yaw, vx, vyaw)
    )
    out = []
    for i, t in enumerate(times_s):
        stamp = T0 + round(t * 1e9)
        out.append(
            (
                stamp + latency_ns,
                f.odometry_2d(
                    stamp,
                    x[i],
                    y[i],
                    yaw[i],
                    vx[i],
                    vyaw[i],
                    frame_id=frame,
                    child_frame_id=child,
                    pose_covariance=pose_cov,
                    twist_covariance=twist_cov,
                ),
                "nav_msgs/msg/Odometry",
            )
        )
    return out


def imu_stream(
    times_s,
    *,
    wz=None,
    accel=None,
    orientation=None,
    frame="imu_link",
    gyro_var=1e-6,
    accel_var=1e-4,
    orientation_var=1e-4,
    latency_ns=500_000,
):
    f = factory()
    n = len(times_s)
    wz = np.zeros(n) if wz is None else np.broadcast_to(np.asarray(wz, float), (n,))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1)) if accel is None else np.broadcast_to(np.asarray(accel, float), (n, 3))
    ori = (
        np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        if orientation is None
        else np.broadcast_to(np.asarray(orientation, float), (n, 4))
    )
    out = []
    for i, t in enumerate(times_s):
        stamp = T0 + round(t * 1e9)
        out.append(
            (
                stamp + latency_ns,
                f.imu(
                    stamp,
                    frame_id=frame,
                    orientation=tuple(ori[i]),
                    angular_velocity=(0.0, 0.0, wz[i]),
                    linear_acceleration=tuple(acc[i]),
                    orientation_covariance=np.eye(3).reshape(-1) * orientation_var,
                    angular_velocity_covariance=np.eye(3).reshape(-1) * gyro_var,
                    linear_acceleration_covariance=np.eye(3).reshape(-1) * accel_var,
                ),
                "sensor_msgs/msg/Imu",
            )
        )
    return out


def rl_yaml(path: Path, body: str) -> Path:
    """A robot_localization parameter file with the given ros__parameters body (indented 8)."""
    lines = "\n".join("        " + line for line in body.strip().splitlines())
    path.write_text(f"ekf_filter_node:\n    ros__parameters:\n{lines}\n")
    return path


def config(uv_names: list[str]) -> str:
    names = STATE_NAMES
    return "[" + ", ".join("true" if n in uv_names else "false" for n in names) + "]"
