"""Typed extraction: decoded columns of one topic -> a record of ``ddr_replay.records``.

One function per message type. ROS 1 and ROS 2 share them: the paths are the same, ROS 1's extra
``header.seq`` is ignored. A type without a function here becomes ``GenericSamples``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ddr_replay import records as rec
from ddr_replay.logs.columns import Group

Columns = dict[str, np.ndarray]


def stamp_ns(cols: Columns, prefix: str = "header.") -> np.ndarray:
    sec = cols[f"{prefix}stamp.sec"].astype(np.int64)
    nsec = cols[f"{prefix}stamp.nanosec"].astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _vec3(cols: Columns, p: str) -> np.ndarray:
    return np.stack([cols[f"{p}.x"], cols[f"{p}.y"], cols[f"{p}.z"]], axis=1).astype(float, copy=False)


def _quat(cols: Columns, p: str) -> np.ndarray:
    return np.stack([cols[f"{p}.x"], cols[f"{p}.y"], cols[f"{p}.z"], cols[f"{p}.w"]], axis=1).astype(float, copy=False)


def _cov(cols: Columns, p: str, k: int) -> np.ndarray:
    return np.asarray(cols[p], dtype=float).reshape(-1, k, k)


def _nan_cov(n: int) -> np.ndarray:
    """No covariance in the message: NaN, as a read-only view of one matrix (records are read-only;
    an hour of /cmd_vel would otherwise hold 20 MB of NaN)."""
    return np.broadcast_to(np.full((1, 6, 6), np.nan), (n, 6, 6))


def _odometry(c: Columns, n: int) -> dict:
    return {
        "child_frame_id": c["child_frame_id"],
        "position": _vec3(c, "pose.pose.position"),
        "orientation": _quat(c, "pose.pose.orientation"),
        "pose_covariance": _cov(c, "pose.covariance", 6),
        "linear_velocity": _vec3(c, "twist.twist.linear"),
        "angular_velocity": _vec3(c, "twist.twist.angular"),
        "twist_covariance": _cov(c, "twist.covariance", 6),
    }


def _imu(c: Columns, n: int) -> dict:
    return {
        "orientation": _quat(c, "orientation"),
        "orientation_covariance": _cov(c, "orientation_covariance", 3),
        "angular_velocity": _vec3(c, "angular_velocity"),
        "angular_velocity_covariance": _cov(c, "angular_velocity_covariance", 3),
        "linear_acceleration": _vec3(c, "linear_acceleration"),
        "linear_acceleration_covariance": _cov(c, "linear_acceleration_covariance", 3),
    }


def _twist(prefix: str, cov: str | None) -> Callable[[Columns, int], dict]:
    def extract(c: Columns, n: int) -> dict:
        return {
            "linear": _vec3(c, f"{prefix}linear"),
            "angular": _vec3(c, f"{prefix}angular"),
            "covariance": _cov(c, cov, 6) if cov else _nan_cov(n),
        }

    return extract


def _pose(prefix: str, cov: str | None) -> Callable[[Columns, int], dict]:
    def extract(c: Columns, n: int) -> dict:
        return {
            "position": _vec3(c, f"{prefix}position"),
            "orientation": _quat(c, f"{prefix}orientation"),
            "covariance": _cov(c, cov, 6) if cov else _nan_cov(n),
        }

    return extract


def _wheel_vels(c: Columns, n: int) -> dict:
    return {
        "velocity_left": c["velocity_left"].astype(float),
        "velocity_right": c["velocity_right"].astype(float),
    }


def _wheel_ticks(c: Columns, n: int) -> dict:
    return {"ticks_left": c["ticks_left"].astype(np.int64), "ticks_right": c["ticks_right"].astype(np.int64)}


def _mouse(c: Columns, n: int) -> dict:
    return {
        "integrated_x": c["integrated_x"].astype(float),
        "integrated_y": c["integrated_y"].astype(float),
        "sensor_frame": c["frame_id"].astype(np.int64),
        "last_squal": c["last_squal"].astype(np.int64),
    }


def _slip(c: Columns, n: int) -> dict:
    return {"is_slipping": c["is_slipping"].astype(bool)}


# type -> (record class, has a std_msgs/Header at "header", field extractor)
EXTRACTORS: dict[str, tuple[type[rec.TimeSeries], bool, Callable[[Columns, int], dict]]] = {
    "nav_msgs/msg/Odometry": (rec.OdometrySamples, True, _odometry),
    "sensor_msgs/msg/Imu": (rec.ImuSamples, True, _imu),
    "geometry_msgs/msg/Twist": (rec.TwistSamples, False, _twist("", None)),
    "geometry_msgs/msg/TwistStamped": (rec.TwistSamples, True, _twist("twist.", None)),
    "geometry_msgs/msg/TwistWithCovarianceStamped": (
        rec.TwistSamples,
        True,
        _twist("twist.twist.", "twist.covariance"),
    ),
    "geometry_msgs/msg/PoseStamped": (rec.PoseSamples, True, _pose("pose.", None)),
    "geometry_msgs/msg/PoseWithCovarianceStamped": (
        rec.PoseSamples,
        True,
        _pose("pose.pose.", "pose.covariance"),
    ),
    "irobot_create_msgs/msg/WheelVels": (rec.WheelVelsSamples, True, _wheel_vels),
    "irobot_create_msgs/msg/WheelTicks": (rec.WheelTicksSamples, True, _wheel_ticks),
    "irobot_create_msgs/msg/Mouse": (rec.MouseSamples, True, _mouse),
    "irobot_create_msgs/msg/SlipStatus": (rec.SlipStatusSamples, True, _slip),
}
TF_TYPE = "tf2_msgs/msg/TFMessage"
TYPED = frozenset(EXTRACTORS) | {TF_TYPE}


def header_fields(cols: Columns, n: int, has_header: bool) -> tuple[np.ndarray, np.ndarray]:
    """(header stamp ns, frame_id) of each row; zeros and '' for types without a header."""
    if has_header and "header.stamp.sec" in cols:
        return stamp_ns(cols), cols["header.frame_id"]
    return np.zeros(n, np.int64), np.full(n, "", dtype=object)


def transform_rows(groups: list[Group]) -> tuple[np.ndarray, Columns]:
    """TFMessage groups -> (message position of each transform, columns of one row per transform)."""
    rows: list[np.ndarray] = []
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("stamp", "parent", "child", "t", "q")}
    for g in groups:
        k = 0
        while f"transforms[{k}].child_frame_id" in g.columns:
            p = f"transforms[{k}]."
            cols = g.columns
            rows.append(g.rows)
            parts["stamp"].append(stamp_ns(cols, p + "header."))
            parts["parent"].append(cols[p + "header.frame_id"])
            parts["child"].append(cols[p + "child_frame_id"])
            parts["t"].append(_vec3(cols, p + "transform.translation"))
            parts["q"].append(_quat(cols, p + "transform.rotation"))
            k += 1
    if not rows:
        empty = {
            "stamp": np.zeros(0, np.int64),
            "parent": np.zeros(0, object),
            "child": np.zeros(0, object),
            "t": np.zeros((0, 3)),
            "q": np.zeros((0, 4)),
        }
        return np.zeros(0, np.int64), empty
    position = np.concatenate(rows)
    order = np.argsort(position, kind="stable")  # message order, transforms of a message in order
    return position[order], {k: np.concatenate(v)[order] for k, v in parts.items()}
