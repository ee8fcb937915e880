"""Frozen struct-of-arrays records that the stages hand to each other.

Every record holds ``n`` samples of one topic. Times are int64 nanoseconds. ``t_ns`` is the time that
orders the samples (the header stamp or the log time, see ``time_source``); both original times are kept.
Vectors are ``(n, 3)``, quaternions ``(n, 4)`` in ROS order ``(x, y, z, w)``, covariances full matrices
``(n, 6, 6)`` or ``(n, 3, 3)`` in the message's own row-major order. Strings are object arrays.
Records are never modified in place: ``select`` and ``dataclasses.replace`` make new ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Self, get_args

import numpy as np

from ddr_replay import geometry

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True, kw_only=True, eq=False)
class TimeSeries:
    """Fields every record shares."""

    topic: str
    msgtype: str
    time_source: str  # "header" or "log": which time ``t_ns`` holds
    t_ns: np.ndarray  # (n,) int64, orders the samples
    header_ns: np.ndarray  # (n,) int64, header stamp; 0 where the message has no header
    log_ns: np.ndarray  # (n,) int64, the time the recorder received the message
    frame_id: np.ndarray  # (n,) object, header.frame_id ('' where none)

    # Names of (n, k...) array fields and the column prefix they flatten to in ``columns()``.
    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {}

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def select(self, index: np.ndarray | slice) -> Self:
        """The samples at ``index`` (boolean mask, integer indices or a slice), as a new record."""
        n = len(self)
        changes = {
            f.name: getattr(self, f.name)[index]
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), np.ndarray)
            and getattr(self, f.name).ndim >= 1
            and getattr(self, f.name).shape[0] == n
        }
        return dataclasses.replace(self, **changes)

    @classmethod
    def concat(cls, parts: list[Self]) -> Self:
        """One record of several of the same type and topic, rows in the given order."""
        first = parts[0]
        if len(parts) == 1:
            return first
        # Any: dataclasses.replace checks keyword types per field, which a name held in a str can't show.
        changes: dict[str, Any] = {
            f.name: np.concatenate([getattr(p, f.name) for p in parts])
            for f in dataclasses.fields(first)
            if isinstance(getattr(first, f.name), np.ndarray)
        }
        return dataclasses.replace(first, **changes)

    def columns(self) -> dict[str, np.ndarray]:
        """Flat 1-D columns (for CSV, Parquet, DataFrames): one per scalar, vectors split by axis."""
        cols: dict[str, np.ndarray] = {
            "t_ns": self.t_ns,
            "header_stamp_ns": self.header_ns,
            "log_time_ns": self.log_ns,
            "frame_id": self.frame_id,
        }
        for f in dataclasses.fields(self):
            if f.name in cols or f.name in ("topic", "msgtype", "time_source", "t_ns", "header_ns", "log_ns"):
                continue
            value = getattr(self, f.name)
            if not isinstance(value, np.ndarray):
                continue
            names = self._flatten.get(f.name)
            flat = value.reshape(len(self), -1) if value.ndim > 1 else value[:, None]
            if isinstance(names, tuple):
                for i, name in enumerate(names):
                    cols[name] = flat[:, i]
            elif isinstance(names, str):
                for i in range(flat.shape[1]):
                    cols[f"{names}_{i}"] = flat[:, i]
            else:
                cols[f.name] = flat[:, 0] if flat.shape[1] == 1 else flat
        return cols

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.columns())


def stamps_s(t_ns: np.ndarray) -> np.ndarray:
    """Integer nanoseconds as float seconds the way ROS messages convert: ``sec + nanosec * 1e-9``."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    return (t_ns // 1_000_000_000).astype(float) + (t_ns % 1_000_000_000).astype(float) * 1e-9


_XYZ = ("x", "y", "z")
_QUAT = ("qx", "qy", "qz", "qw")


@dataclass(frozen=True, kw_only=True, eq=False)
class OdometrySamples(TimeSeries):
    """nav_msgs/Odometry: pose in ``frame_id``, twist in ``child_frame_id``."""

    child_frame_id: np.ndarray  # (n,) object
    position: np.ndarray  # (n, 3) m
    orientation: np.ndarray  # (n, 4)
    pose_covariance: np.ndarray  # (n, 6, 6) x y z roll pitch yaw
    linear_velocity: np.ndarray  # (n, 3) m/s
    angular_velocity: np.ndarray  # (n, 3) rad/s
    twist_covariance: np.ndarray  # (n, 6, 6)

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {
        "position": _XYZ,
        "orientation": _QUAT,
        "pose_covariance": "pose_cov",
        "linear_velocity": ("vx", "vy", "vz"),
        "angular_velocity": ("wx", "wy", "wz"),
        "twist_covariance": "twist_cov",
    }

    @property
    def yaw_rad(self) -> np.ndarray:
        return geometry.yaw(self.orientation)


@dataclass(frozen=True, kw_only=True, eq=False)
class ImuSamples(TimeSeries):
    """sensor_msgs/Imu. A covariance whose first element is -1 means "not provided" (REP 145)."""

    orientation: np.ndarray  # (n, 4)
    orientation_covariance: np.ndarray  # (n, 3, 3)
    angular_velocity: np.ndarray  # (n, 3) rad/s
    angular_velocity_covariance: np.ndarray  # (n, 3, 3)
    linear_acceleration: np.ndarray  # (n, 3) m/s^2
    linear_acceleration_covariance: np.ndarray  # (n, 3, 3)

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {
        "orientation": _QUAT,
        "orientation_covariance": "orientation_cov",
        "angular_velocity": ("wx", "wy", "wz"),
        "angular_velocity_covariance": "angular_velocity_cov",
        "linear_acceleration": ("ax", "ay", "az"),
        "linear_acceleration_covariance": "linear_acceleration_cov",
    }

    @property
    def yaw_rad(self) -> np.ndarray:
        return geometry.yaw(self.orientation)


@dataclass(frozen=True, kw_only=True, eq=False)
class TwistSamples(TimeSeries):
    """geometry_msgs/Twist, TwistStamped, TwistWithCovarianceStamped (velocity commands among them).

    ``covariance`` is NaN for the types that carry none; ``header_ns`` is 0 for plain Twist.
    """

    linear: np.ndarray  # (n, 3) m/s
    angular: np.ndarray  # (n, 3) rad/s
    covariance: np.ndarray  # (n, 6, 6)

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {
        "linear": ("vx", "vy", "vz"),
        "angular": ("wx", "wy", "wz"),
        "covariance": "cov",
    }


@dataclass(frozen=True, kw_only=True, eq=False)
class PoseSamples(TimeSeries):
    """geometry_msgs/PoseStamped, PoseWithCovarianceStamped. ``covariance`` is NaN where absent."""

    position: np.ndarray  # (n, 3) m
    orientation: np.ndarray  # (n, 4)
    covariance: np.ndarray  # (n, 6, 6)

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {
        "position": _XYZ,
        "orientation": _QUAT,
        "covariance": "cov",
    }

    @property
    def yaw_rad(self) -> np.ndarray:
        return geometry.yaw(self.orientation)


@dataclass(frozen=True, kw_only=True, eq=False)
class TransformSamples(TimeSeries):
    """tf2_msgs/TFMessage flattened to one row per transform: ``frame_id`` is the parent frame."""

    child_frame_id: np.ndarray  # (n,) object
    translation: np.ndarray  # (n, 3) m, child origin in the parent frame
    rotation: np.ndarray  # (n, 4), child orientation in the parent frame
    is_static: np.ndarray  # (n,) bool, from /tf_static

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {
        "translation": _XYZ,
        "rotation": _QUAT,
    }


@dataclass(frozen=True, kw_only=True, eq=False)
class WheelVelsSamples(TimeSeries):
    """irobot_create_msgs/WheelVels."""

    velocity_left: np.ndarray  # (n,) rad/s
    velocity_right: np.ndarray  # (n,) rad/s


@dataclass(frozen=True, kw_only=True, eq=False)
class WheelTicksSamples(TimeSeries):
    """irobot_create_msgs/WheelTicks (508.8 ticks per wheel revolution on a Create3)."""

    ticks_left: np.ndarray  # (n,) int64
    ticks_right: np.ndarray  # (n,) int64


@dataclass(frozen=True, kw_only=True, eq=False)
class MouseSamples(TimeSeries):
    """irobot_create_msgs/Mouse. ``sensor_frame`` is the message's own ``frame_id`` counter (uint32)."""

    integrated_x: np.ndarray  # (n,) m
    integrated_y: np.ndarray  # (n,) m
    sensor_frame: np.ndarray  # (n,) int64
    last_squal: np.ndarray  # (n,) int64, surface quality


@dataclass(frozen=True, kw_only=True, eq=False)
class SlipStatusSamples(TimeSeries):
    """irobot_create_msgs/SlipStatus."""

    is_slipping: np.ndarray  # (n,) bool


@dataclass(frozen=True, kw_only=True, eq=False)
class ScanSamples(TimeSeries):
    """sensor_msgs/LaserScan. ``ranges`` is ``(n, k)`` with k the most beams of any scan: a scan with
    fewer beams is padded with NaN, ``beams`` holds each scan's own count. Beam j of scan i points at
    ``angle_min[i] + j * angle_increment[i]`` in ``frame_id``; ``t_ns`` is the first beam's time."""

    angle_min: np.ndarray  # (n,) rad
    angle_max: np.ndarray  # (n,) rad
    angle_increment: np.ndarray  # (n,) rad
    time_increment: np.ndarray  # (n,) s between beams
    scan_time: np.ndarray  # (n,) s between scans
    range_min: np.ndarray  # (n,) m
    range_max: np.ndarray  # (n,) m
    beams: np.ndarray  # (n,) int64
    ranges: np.ndarray  # (n, k) float32 m, as recorded (NaN, inf, out-of-range values kept)
    intensities: np.ndarray  # (n, k) float32, NaN where the scan has none

    _flatten: ClassVar[dict[str, tuple[str, ...] | str]] = {"ranges": "range", "intensities": "intensity"}


@dataclass(frozen=True, kw_only=True, eq=False)
class GenericSamples(TimeSeries):
    """Any other type: the message's numeric and string fields by path (``pose.position.x``)."""

    fields: dict[str, np.ndarray]

    def select(self, index: np.ndarray | slice) -> Self:
        base = super().select(index)
        return dataclasses.replace(base, fields={k: v[index] for k, v in self.fields.items()})

    def columns(self) -> dict[str, np.ndarray]:
        cols = {
            "t_ns": self.t_ns,
            "header_stamp_ns": self.header_ns,
            "log_time_ns": self.log_ns,
            "frame_id": self.frame_id,
        }
        for path, value in self.fields.items():
            if value.dtype == object and value.size and isinstance(value[0], np.ndarray | type(None)):
                # a ragged field (its length changes between messages): one list per row
                lists = np.empty(len(value), dtype=object)
                for i, v in enumerate(value):
                    lists[i] = None if v is None else v.tolist()
                cols[path] = lists
            elif value.ndim == 1:
                cols[path] = value
            else:
                flat = value.reshape(len(self), -1)
                for i in range(flat.shape[1]):
                    cols[f"{path}.{i}"] = flat[:, i]
        return cols


# robot_localization's 15 states, in its order: the one list of their names (estimation.state,
# scenario.ekf_config and the fault injection use it).
TimeSource = Literal["header", "log"]  # which time orders a read: the header stamps or the log times
TIME_SOURCES: tuple[TimeSource, ...] = get_args(TimeSource)

STATE_NAMES = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "vroll", "vpitch", "vyaw", "ax", "ay", "az")

# Sensor roles: which topic is the wheel odometry, the IMU, ... (``logs.roles`` detects them; the
# scenario schemas and the EKF's fault targets name them). Here, below every stage, so that
# ``scenario/`` and ``estimation/`` need not import ``logs/``.
ROLES = ("wheel_odom", "imu", "lidar_odom", "visual_odom", "cmd_vel", "ground_truth", "wheel_vels")


@dataclass(frozen=True)
class RoleMap:
    """role -> topic, and how each was decided ("profile create3", "guessed", "user")."""

    topics: Mapping[str, str]
    how: Mapping[str, str]

    def get(self, role: str) -> str | None:
        return self.topics.get(role)

    def to_json(self) -> dict[str, str]:
        return dict(self.topics)


@dataclass(frozen=True, kw_only=True, eq=False)
class EstimateTrace:
    """The EKF's state after every fused measurement: robot_localization's 15 states in its order.

    ``published`` marks the rows the live node would have published (one per period of its
    ``frequency``); ``pose_covariance`` / ``twist_covariance`` hold the 6 x 6 blocks of those rows.
    """

    t_ns: np.ndarray  # (n,) last measurement time (what /odometry/filtered is stamped with)
    state: np.ndarray  # (n, 15) x y z roll pitch yaw vx vy vz vroll vpitch vyaw ax ay az
    variance: np.ndarray  # (n, 15) diagonal of P
    sensor: np.ndarray  # (n,) index of the input fused at this row (-1: a timer prediction)
    part: np.ndarray  # (n,) 0 pose, 1 twist, 2 acceleration, -1 prediction
    published: np.ndarray  # (n,) bool
    pose_covariance: np.ndarray  # (k, 6, 6), k = published rows
    twist_covariance: np.ndarray  # (k, 6, 6)
    sensor_names: tuple[str, ...]
    world_frame: str
    child_frame: str

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        cols: dict[str, np.ndarray] = {"t_ns": self.t_ns}
        for i, name in enumerate(STATE_NAMES):
            cols[name] = self.state[:, i]
        for i, name in enumerate(STATE_NAMES):
            cols[f"var_{name}"] = self.variance[:, i]
        names = np.array([*self.sensor_names, "predict"], dtype=object)
        cols["sensor"] = names[self.sensor]  # -1 picks "predict"
        cols["part"] = np.array(["pose", "twist", "acceleration", "predict"], dtype=object)[self.part]
        cols["published"] = self.published
        return cols

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.columns())


@dataclass(frozen=True, kw_only=True, eq=False)
class StateSamples:
    """A planar robot state stream: what the controller sees (EKF output, odometry, ground truth)."""

    source: str
    t_ns: np.ndarray  # (n,)
    x: np.ndarray  # (n,) m, world frame
    y: np.ndarray
    theta: np.ndarray  # (n,) rad
    v: np.ndarray  # (n,) m/s forward, body frame
    omega: np.ndarray  # (n,) rad/s
    z: np.ndarray | None = None  # (n,) m, where the source has it (the 3-D view)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


@dataclass(frozen=True, kw_only=True, eq=False)
class ControlTrace:
    """Everything the controller computed, one row per tick (see ``ddr_replay.control.controller``)."""

    t_ns: np.ndarray  # (n,) tick times
    t_s: np.ndarray  # (n,) seconds since the controller start
    state: np.ndarray  # (n, 5) x, y, theta, v, omega seen
    reference: np.ndarray  # (n, 5) x_r, y_r, theta_r, v_d, omega_d
    errors: np.ndarray  # (n, 3) e_x, e_y, e_theta (Kanayama, robot frame)
    v_c: np.ndarray  # (n, 2)
    vr_dot: np.ndarray  # (n, 2)
    v_tilde: np.ndarray  # (n, 2)
    d_hat: np.ndarray  # (n, 2)
    tau: np.ndarray  # (n, 2) right, left
    accel: np.ndarray  # (n, 2)
    cmd_raw: np.ndarray  # (n, 2)
    cmd: np.ndarray  # (n, 2) v, omega
    phi_v: np.ndarray  # (n, k)
    phi_omega: np.ndarray
    w_v: np.ndarray  # (n, k) weights used at the tick
    w_omega: np.ndarray
    logged_cmd: np.ndarray  # (n, 2) the log's /cmd_vel at the tick (NaN where none)

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        cols: dict[str, np.ndarray] = {"t_ns": self.t_ns, "t_s": self.t_s}
        pairs = [
            ("state", ("x", "y", "theta", "v", "omega")),
            ("reference", ("x_r", "y_r", "theta_r", "v_d", "omega_d")),
            ("errors", ("e_x", "e_y", "e_theta")),
            ("v_c", ("v_c", "omega_c")),
            ("vr_dot", ("vr_dot_v", "vr_dot_omega")),
            ("v_tilde", ("v_tilde_v", "v_tilde_omega")),
            ("d_hat", ("d_hat_v", "d_hat_omega")),
            ("tau", ("tau_right", "tau_left")),
            ("accel", ("accel_v", "accel_omega")),
            ("cmd_raw", ("cmd_raw_v", "cmd_raw_omega")),
            ("cmd", ("cmd_v", "cmd_omega")),
            ("logged_cmd", ("logged_v", "logged_omega")),
        ]
        for attr, names in pairs:
            value = getattr(self, attr)
            for i, name in enumerate(names):
                cols[name] = value[:, i]
        for attr, prefix in (("phi_v", "phi_v"), ("phi_omega", "phi_omega"), ("w_v", "w_v"), ("w_omega", "w_omega")):
            value = getattr(self, attr)
            for i in range(value.shape[1]):
                cols[f"{prefix}_{i}"] = value[:, i]
        return cols

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.columns())
