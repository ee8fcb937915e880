"""Logs with known content, written in tmp_path by the tests (the values are closed-form in i)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from ddr_replay import geometry
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.writer import LogWriter

T0 = 1_700_000_000_000_000_000  # an epoch time in 2023
DT = 50_000_000  # 20 Hz


def odom_truth(i: np.ndarray | int) -> dict:
    i = np.asarray(i)
    return {"x": 0.1 * i, "y": 1.0 + 0.0 * i, "yaw": 0.01 * i, "vx": 0.3 + 0.001 * i, "wz": 0.5 - 0.001 * i}


def write_create3_log(
    path: Path,
    storage: str = "sqlite3",
    *,
    n: int = 40,
    scenario: dict | None = None,
    stamp_offset_ns: int = 0,
    imu_stamp_offset_ns: int | None = None,
    zero_stamps: tuple[str, ...] = (),
    version: int = 9,
    extra: bool = True,
    imu_roll_rad: float = 0.0,
    imu_mount_rpy: tuple[float, float, float] | None = None,
) -> Path:
    """A Create3-shaped log: /odom 20 Hz, /imu 40 Hz, /cmd_vel, /tf, /tf_static, /wheel_vels, ...

    Header stamps are log time - 1 ms + ``stamp_offset_ns`` (``imu_stamp_offset_ns`` for /imu); the
    IMU's orientation is rolled by ``imu_roll_rad`` (a robot on a side slope). ``imu_mount_rpy``: the
    IMU mounted so on base_link (default yaw 90 degrees, its orientation then reported as is); given,
    the orientation is that of its frame on a body rolled by ``imu_roll_rad``.
    """
    imu_q = tuple(geometry.from_rpy(imu_roll_rad, 0, 0))
    mount = tuple(geometry.from_rpy(0, 0, np.pi / 2))
    if imu_mount_rpy is not None:
        mount = tuple(geometry.from_rpy(*imu_mount_rpy))
        imu_q = tuple(geometry.multiply(np.asarray(imu_q), np.asarray(mount)))  # world <- body <- imu
    imu_off = stamp_offset_ns if imu_stamp_offset_ns is None else imu_stamp_offset_ns
    with LogWriter(path, storage=storage, scenario=scenario, version=version) as w:
        f = MessageFactory(w.ts)
        cov = np.diag([0.01, 0.02, 1e6, 1e6, 1e6, 0.03]).reshape(-1)
        w.write(
            "/tf_static",
            T0,
            f.tf_message(
                [
                    f.transform_stamped(T0, "base_link", "imu_link", (0.05, 0.0, 0.1), mount),
                ]
            ),
        )
        for i in range(n):
            t = T0 + i * DT
            stamp = 0 if "/odom" in zero_stamps else t - 1_000_000 + stamp_offset_ns
            o = odom_truth(i)
            w.write(
                "/odom",
                t,
                f.odometry_2d(
                    stamp, o["x"], o["y"], o["yaw"], o["vx"], o["wz"], pose_covariance=cov, twist_covariance=cov * 2
                ),
            )
            for j in range(2):
                ti = t + j * DT // 2
                stamp_i = 0 if "/imu" in zero_stamps else ti - 1_000_000 + imu_off
                w.write(
                    "/imu",
                    ti + 10,
                    f.imu(
                        stamp_i,
                        orientation=imu_q,
                        angular_velocity=(0.0, 0.0, 0.5 + 0.01 * (2 * i + j)),
                        linear_acceleration=(0.1 * j, 0.0, 9.81),
                    ),
                )
            w.write("/cmd_vel", t + 20, f.twist((0.3, 0.0, 0.0), (0.0, 0.0, 0.5 + i * 0.01)))
            w.write(
                "/tf",
                t + 30,
                f.tf_message(
                    [
                        f.transform_stamped(
                            stamp, "odom", "base_link", (o["x"], o["y"], 0.0), tuple(geometry.from_rpy(0, 0, o["yaw"]))
                        ),
                    ]
                ),
            )
            if extra and storage != "rosbag1":
                w.write("/wheel_vels", t + 40, f.wheel_vels(stamp, 8.0 + i, 9.0 + i))
                w.write("/wheel_ticks", t + 50, f.wheel_ticks(stamp, 10 * i, -10 * i))
                w.write("/mouse", t + 60, f.mouse(stamp, 0.001 * i, -0.002 * i, i, 100 + i % 50))
                w.write("/slip_status", t + 70, f.slip_status(stamp, i % 3 == 0))
    return path


def tree_digest(path: Path) -> dict[str, str]:
    """Content hash of every file under ``path`` (or of ``path``): to prove inputs are untouched."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return {str(p.relative_to(path.parent)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def copy_without(src: Path, out: Path, drop: set[str]) -> Path:
    """A copy of the log ``src`` (rosbag2, MCAP storage, its scenario kept) without the topics ``drop``:
    the raw messages, byte for byte."""
    from ddr_replay.logs import open_log

    with open_log(src) as log, LogWriter(out, storage="mcap", scenario=log.scenario) as w:
        messages = []
        for topic in log.topic_names:
            if topic in drop:
                continue
            decoder = log.decoder(topic)
            store = decoder.typestore
            msgdef, _ = store.generate_msgdef(decoder.msgtype, ros_version=2)
            conn = w._writer.add_connection(
                topic, decoder.msgtype, msgdef=msgdef, rihs01=store.hash_rihs01(decoder.msgtype)
            )
            raw = log.read_raw(topic)
            messages += [(int(t), conn, bytes(d)) for t, d in zip(raw.log_ns.tolist(), raw.data, strict=True)]
        for t, conn, data in sorted(messages, key=lambda m: m[0]):
            w._writer.write(conn, t, data)
    return out
