"""The EKF replay's configuration: robot_localization's parameters, as plain typed values.

Loaders (``robot_localization``, ``native``, ``presets``) build an ``EkfConfig``; the estimation
stage only reads it. Matrices are numpy arrays in state order (``ddr_replay.estimation.state``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, TypedDict, get_args

import numpy as np

from ddr_replay.records import STATE_NAMES

SensorKind = Literal["odom", "pose", "twist", "imu"]
SENSOR_KINDS: tuple[SensorKind, ...] = get_args(SensorKind)
# robot_localization's built-in Q diagonal (filter_base.cpp), used when process_noise_covariance is absent.
DEFAULT_PROCESS_NOISE = (0.05, 0.05, 0.06, 0.03, 0.03, 0.06, 0.025, 0.025, 0.04, 0.01, 0.01, 0.02, 0.01, 0.01, 0.015)
CovarianceMode = Literal["message", "fixed", "scale"]
COVARIANCE_MODES: tuple[CovarianceMode, ...] = get_args(CovarianceMode)
MAX_FREQUENCY = 10_000.0  # Hz of the filter's timer (the emulated timer ticks at it over the whole log)


def check_covariance(matrix: np.ndarray, key: str, path=None) -> np.ndarray:
    """A process noise / initial covariance matrix: finite, with a diagonal of variances (>= 0)."""
    from ddr_replay.errors import ConfigError

    if not np.isfinite(matrix).all():
        raise ConfigError(f"{key}: every value must be a finite number", path=path)
    if (np.diag(matrix) < 0).any():
        bad = int(np.flatnonzero(np.diag(matrix) < 0)[0])
        raise ConfigError(
            f"{key}: the variance of {STATE_NAMES[bad]} is {np.diag(matrix)[bad]:g}; variances must be >= 0", path=path
        )
    return matrix


@dataclass(frozen=True)
class CovarianceOverride:
    """How a sensor's measurement covariance is taken: the message's, a fixed diagonal, or scaled."""

    mode: CovarianceMode = "message"
    diagonal: tuple[float, ...] = ()  # "fixed": 6 variances (pose or twist block) or 3 (IMU parts)
    scale: float = 1.0  # "scale": factor on the message's covariance


@dataclass(frozen=True)
class SensorConfig:
    """One robot_localization input (``odom0``, ``imu1``, ...)."""

    kind: SensorKind | Literal["auto"]  # "auto": taken from the topic's type (estimation.replay.with_kind)
    index: int
    topic: str  # a topic name, or "role:<role>" resolved against the log's roles
    update_vector: tuple[bool, ...]  # 15 entries in state order (the ``_config`` list)
    differential: bool = False
    relative: bool = False
    pose_use_child_frame: bool = False
    pose_rejection_threshold: float = math.inf  # sigmas; odom pose, pose, IMU orientation
    twist_rejection_threshold: float = math.inf  # odom twist, twist, IMU angular velocity
    linear_acceleration_rejection_threshold: float = math.inf  # IMU
    remove_gravitational_acceleration: bool = False
    covariance: CovarianceOverride = field(default_factory=CovarianceOverride)
    label: str = ""  # a friendlier name for reports (native configs); default ``kindN``

    @property
    def name(self) -> str:
        return f"{self.kind}{self.index}"

    @property
    def display(self) -> str:
        return self.label or self.name


@dataclass(frozen=True)
class ControlConfig:
    """use_control: cmd_vel turned into an acceleration in predict (docs/robot_localization.md section 3.8)."""

    enabled: bool = False
    topic: str = "role:cmd_vel"
    timeout: float = 0.0
    config: tuple[bool, ...] = (False,) * 6  # vx vy vz vroll vpitch vyaw
    acceleration_limits: tuple[float, ...] = (1.0,) * 6
    deceleration_limits: tuple[float, ...] = (1.0,) * 6
    acceleration_gains: tuple[float, ...] = (1.0,) * 6
    deceleration_gains: tuple[float, ...] = (1.0,) * 6


class EkfMatrices(TypedDict, total=False):
    """``EkfConfig``'s arrays, for a loader to pass only those its file sets (the rest keep their defaults)."""

    process_noise_covariance: np.ndarray
    initial_estimate_covariance: np.ndarray
    initial_state: np.ndarray


def diagonal(values) -> np.ndarray:
    return np.diag(np.asarray(values, dtype=float))


@dataclass(frozen=True, eq=False)
class EkfConfig:
    sensors: tuple[SensorConfig, ...]
    frequency: float = 30.0
    sensor_timeout: float | None = None  # None: 1 / frequency
    two_d_mode: bool = False
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_link_frame: str = "base_link"
    world_frame: str | None = None  # None: odom_frame
    base_link_frame_output: str | None = None
    process_noise_covariance: np.ndarray = field(default_factory=lambda: diagonal(DEFAULT_PROCESS_NOISE))
    initial_estimate_covariance: np.ndarray = field(default_factory=lambda: 1e-9 * np.eye(15))
    initial_state: np.ndarray = field(default_factory=lambda: np.zeros(15))
    dynamic_process_noise_covariance: bool = False
    predict_to_current_time: bool = False
    gravitational_acceleration: float = 9.80665
    control: ControlConfig = field(default_factory=ControlConfig)
    emulate_timer: bool = False  # emulate the node's `frequency` timer and sensor_timeout on log time
    source: str = ""  # where the configuration came from (file, preset)
    notes: tuple[str, ...] = ()  # parameters read but without offline meaning, said once

    @property
    def world(self) -> str:
        return self.world_frame or self.odom_frame

    @property
    def timeout_s(self) -> float:
        return self.sensor_timeout if self.sensor_timeout is not None else 1.0 / self.frequency

    def to_json(self) -> dict:
        """Everything needed to repeat the run (written beside the outputs)."""

        def sensor(s: SensorConfig) -> dict:
            return {
                "name": s.name,
                "label": s.label,
                "topic": s.topic,
                "fuse": [n for n, on in zip(STATE_NAMES, s.update_vector, strict=True) if on],
                "differential": s.differential,
                "relative": s.relative,
                "pose_use_child_frame": s.pose_use_child_frame,
                "pose_rejection_threshold": _finite(s.pose_rejection_threshold),
                "twist_rejection_threshold": _finite(s.twist_rejection_threshold),
                "linear_acceleration_rejection_threshold": _finite(s.linear_acceleration_rejection_threshold),
                "remove_gravitational_acceleration": s.remove_gravitational_acceleration,
                "covariance": {
                    "mode": s.covariance.mode,
                    "diagonal": list(s.covariance.diagonal),
                    "scale": s.covariance.scale,
                },
            }

        return {
            "source": self.source,
            "frequency": self.frequency,
            "sensor_timeout": self.timeout_s,
            "two_d_mode": self.two_d_mode,
            "world_frame": self.world,
            "base_link_frame": self.base_link_frame,
            "process_noise_covariance": self.process_noise_covariance.tolist(),
            "initial_estimate_covariance": self.initial_estimate_covariance.tolist(),
            "initial_state": self.initial_state.tolist(),
            "dynamic_process_noise_covariance": self.dynamic_process_noise_covariance,
            "predict_to_current_time": self.predict_to_current_time,
            "gravitational_acceleration": self.gravitational_acceleration,
            "emulate_timer": self.emulate_timer,
            "control": {
                "enabled": self.control.enabled,
                "topic": self.control.topic,
                "timeout": self.control.timeout,
                "config": list(self.control.config),
            }
            if self.control.enabled
            else {"enabled": False},
            "sensors": [sensor(s) for s in self.sensors],
            "notes": list(self.notes),
        }


def _finite(value: float) -> float | None:
    return None if math.isinf(value) else value
