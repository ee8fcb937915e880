"""robot_localization ROS 2 parameter files, read unmodified into an ``EkfConfig``.

``<node>: ros__parameters: {...}``; the node is the one named, or the only one holding filter
parameters (a test file also holds its tester's node). Inputs are enumerated ``odom0, odom1, ...``
and enumeration stops at the first missing index, as in the node. Covariance lists take 15 values
(diagonal) or 225 (mapped column-major, as Eigen does in the ros2 branch; the same for symmetric
input). Parameters without offline meaning are listed in ``notes``; an unknown key is an error that
names the closest valid one. YAML is loaded with a SafeLoader that reads ``1e-9`` as ROS does.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TypedDict, overload

import numpy as np

from ddr_replay.errors import ConfigError, did_you_mean
from ddr_replay.scenario.ekf_config import (
    MAX_FREQUENCY,
    ControlConfig,
    EkfConfig,
    EkfMatrices,
    SensorConfig,
    SensorKind,
    check_covariance,
)
from ddr_replay.yamlio import load_config_file

GLOBAL_KEYS = {
    "frequency",
    "sensor_timeout",
    "two_d_mode",
    "transform_time_offset",
    "transform_timeout",
    "print_diagnostics",
    "debug",
    "debug_out_file",
    "permit_corrected_publication",
    "publish_acceleration",
    "publish_tf",
    "map_frame",
    "odom_frame",
    "base_link_frame",
    "base_link_frame_output",
    "world_frame",
    "use_control",
    "stamped_control",
    "control_timeout",
    "control_config",
    "acceleration_limits",
    "deceleration_limits",
    "acceleration_gains",
    "deceleration_gains",
    "process_noise_covariance",
    "initial_estimate_covariance",
    "dynamic_process_noise_covariance",
    "smooth_lagged_data",
    "history_length",
    "predict_to_current_time",
    "reset_on_time_jump",
    "initial_state",
    "disabled_at_startup",
    "gravitational_acceleration",
    "tf_prefix",
    # node and launch-file parameters that robot_localization's own test files carry
    "use_sim_time",
    "clear_params",
    "filter_type",
    "qos_overrides",
}
SENSOR_SUFFIXES = {
    "odom": (
        "",
        "_config",
        "_differential",
        "_relative",
        "_pose_use_child_frame",
        "_pose_rejection_threshold",
        "_twist_rejection_threshold",
        "_queue_size",
        "_nodelay",
    ),
    "pose": (
        "",
        "_config",
        "_differential",
        "_relative",
        "_rejection_threshold",
        "_queue_size",
        "_nodelay",
        "_pose_use_child_frame",
    ),
    "twist": ("", "_config", "_rejection_threshold", "_queue_size", "_nodelay"),
    "imu": (
        "",
        "_config",
        "_differential",
        "_relative",
        "_pose_rejection_threshold",
        "_twist_rejection_threshold",
        "_linear_acceleration_rejection_threshold",
        "_remove_gravitational_acceleration",
        "_queue_size",
        "_nodelay",
        "_angular_velocity_rejection_threshold",
    ),
}
# Read, but meaningless offline: said once in notes, never silently dropped.
NO_OFFLINE_MEANING = {
    "transform_time_offset": "future-dating of the published TF",
    "transform_timeout": "waiting for TF (the log's transforms are all there)",
    "print_diagnostics": "diagnostics only",
    "debug": "debug output",
    "debug_out_file": "debug output",
    "permit_corrected_publication": "republication of corrected data",
    "publish_acceleration": "publication of accel/filtered",
    "publish_tf": "TF broadcasting",
    "stamped_control": "not read by robot_localization in ROS 2",
    "reset_on_time_jump": "no effect in ROS 2",
    "disabled_at_startup": "the enable service",
    "tf_prefix": "frame prefixes",
    "use_sim_time": "the node clock (the replay runs on the log's stamps)",
    "clear_params": "a launch-file option",
    "filter_type": "the tester's filter choice",
    "qos_overrides": "QoS",
    "smooth_lagged_data": "lagged-data smoothing (measurements are fused in stamp order)",
    "history_length": "lagged-data smoothing (measurements are fused in stamp order)",
    "_queue_size": "subscriber queue depth (an offline replay sees every message)",
    "_nodelay": "ROS 1 transport option",
}
# What the node declares them as: a value it would refuse is refused here too, though unused.
NO_OFFLINE_MEANING_TYPE = {
    "transform_time_offset": "seconds",
    "transform_timeout": "seconds",
    "history_length": "seconds",
    "_queue_size": "count",
    "debug_out_file": "string",
    "tf_prefix": "string",
    "filter_type": "string",
    "qos_overrides": "mapping",
}


def _check_unused_value(params: dict, key: str, kind: str, path: Path) -> None:
    value = params[key]
    if kind == "seconds":
        if _float(params, key, 0.0, path) < 0:
            raise _err(path, f"{key} must be >= 0 seconds, not {value!r}")
    elif kind == "count":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise _err(path, f"{key} must be an integer >= 1, not {value!r}")
    elif kind == "string":
        _str(params, key, "", path)
    elif kind == "mapping":
        if not isinstance(value, dict):
            raise _err(path, f"{key} must be a mapping, not {value!r}")
    else:
        _bool(params, key, False, path)


FILTER_HINTS = (
    "odom0",
    "imu0",
    "pose0",
    "twist0",
    "frequency",
    "two_d_mode",
    "process_noise_covariance",
    "world_frame",
)
_SENSOR_KEY = re.compile(r"^(odom|pose|twist|imu)(\d+)(.*)$")


def _err(path: Path, message: str) -> ConfigError:
    return ConfigError(message, path=path)


def _load(path: Path) -> dict:
    doc = load_config_file(path)
    if not isinstance(doc, dict):
        raise _err(path, "expected `<node>: ros__parameters: {...}` at the top level")
    return doc


def find_node(doc: dict, path: Path, node: str | None = None) -> tuple[str, dict]:
    nodes = {
        name: body["ros__parameters"]
        for name, body in doc.items()
        if isinstance(body, dict) and isinstance(body.get("ros__parameters"), dict)
    }
    if not nodes:
        raise _err(path, "no `<node>: ros__parameters:` section (is this a ROS 2 parameter file?)")
    if node is not None:
        for key in (node, node.lstrip("/"), "/" + node.lstrip("/")):
            if key in nodes:
                return key, nodes[key]
        raise _err(path, f"no node {node!r}{did_you_mean(node, nodes, listing='nodes')}")
    filters = [n for n, params in nodes.items() if any(k in params for k in FILTER_HINTS)]
    if len(filters) == 1:
        return filters[0], nodes[filters[0]]
    if not filters:
        raise _err(path, f"no node holds filter parameters (nodes: {', '.join(nodes)})")
    raise _err(path, f"several nodes hold filter parameters ({', '.join(filters)}); choose one with `node`")


def _bool(params: dict, key: str, default: bool, path: Path) -> bool:
    value = params.get(key, default)
    if not isinstance(value, bool):
        raise _err(path, f"{key} must be true or false, not {value!r}")
    return value


def _float(params: dict, key: str, default: float, path: Path) -> float:
    value = params.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _err(path, f"{key} must be a number, not {value!r}")
    if math.isnan(value) or (math.isinf(value) and not key.endswith("rejection_threshold")):
        raise _err(path, f"{key} must be a finite number, not {value!r}")
    if key.endswith("rejection_threshold") and value <= 0:
        raise _err(path, f"{key} must be > 0, not {value!r}")
    if key.endswith("timeout") and value < 0:
        raise _err(path, f"{key} must be >= 0, not {value!r}")
    return float(value)


@overload
def _str(params: dict, key: str, default: str, path: Path) -> str: ...
@overload
def _str(params: dict, key: str, default: None, path: Path) -> str | None: ...
def _str(params: dict, key: str, default: str | None, path: Path) -> str | None:
    value = params.get(key, default)
    if (value is not None or default is not None) and not isinstance(value, str):
        raise _err(path, f"{key} must be a string, not {value!r}")
    return value


def _bools(params: dict, key: str, n: int, path: Path, default=None) -> tuple[bool, ...]:
    value = params.get(key, default)
    if value is None:
        raise _err(path, f"{key} is required")
    if not isinstance(value, list) or len(value) != n or not all(isinstance(v, bool) for v in value):
        raise _err(path, f"{key} must be a list of {n} true/false values")
    return tuple(value)


def _floats(params: dict, key: str, n: int, path: Path, default=None) -> tuple[float, ...]:
    if key not in params:
        return default
    value = params[key]
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise _err(path, f"{key} must be a list of {n} numbers")
    if not all(math.isfinite(v) for v in value):
        raise _err(path, f"{key} must be a list of {n} finite numbers")
    return tuple(float(v) for v in value)


def covariance_matrix(value, key: str, path: Path) -> np.ndarray:
    """15 values: the diagonal; 225: the full matrix, read column-major like Eigen (ros2 branch)."""
    if not isinstance(value, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise _err(path, f"{key} must be a list of 15 or 225 numbers")
    if len(value) == 15:
        return check_covariance(np.diag(np.asarray(value, dtype=float)), key, path)
    if len(value) == 225:
        return check_covariance(np.asarray(value, dtype=float).reshape(15, 15).T, key, path)
    raise _err(path, f"{key} has {len(value)} values; give 15 (diagonal) or 225 (15 x 15)")


def _topic(value, key: str, path: Path) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _err(path, f"{key} must be a topic name")
    return value.strip()


def _check_keys(params: dict, path: Path) -> list[str]:
    """Raise on an unknown key (naming the closest valid one); return the notes to report."""
    valid = set(GLOBAL_KEYS)
    for key in params:
        if not isinstance(key, str):
            raise _err(path, f"parameter name {key!r}: must be a string")
    for key in params:
        m = _SENSOR_KEY.match(key)
        if m:
            valid.update(f"{m.group(1)}{m.group(2)}{s}" for s in SENSOR_SUFFIXES[m.group(1)])
    notes = []
    for key in params:
        if key not in valid:
            raise _err(path, f"unknown parameter {key!r}{did_you_mean(key, valid)}")
        m = _SENSOR_KEY.match(key)
        name = m.group(3) if m else key
        reason = NO_OFFLINE_MEANING.get(name)
        if reason:
            _check_unused_value(params, key, NO_OFFLINE_MEANING_TYPE.get(name, "bool"), path)
            notes.append(f"{key}: read, no offline meaning ({reason})")
    return notes


class _SensorCommon(TypedDict):
    """The fields every kind of input reads (``SensorConfig``'s first six)."""

    kind: SensorKind
    index: int
    topic: str
    update_vector: tuple[bool, ...]
    differential: bool
    relative: bool


def _sensors(params: dict, path: Path, notes: list[str]) -> list[SensorConfig]:
    sensors = []
    kinds: tuple[SensorKind, ...] = ("odom", "pose", "twist", "imu")
    for kind in kinds:
        i = 0
        while f"{kind}{i}" in params:
            p = f"{kind}{i}"
            uv = _bools(params, f"{p}_config", 15, path, default=[False] * 15)
            common: _SensorCommon = {
                "kind": kind,
                "index": i,
                "topic": _topic(params[p], p, path),
                "update_vector": uv,
                "differential": _bool(params, f"{p}_differential", False, path) if kind != "twist" else False,
                "relative": _bool(params, f"{p}_relative", False, path) if kind != "twist" else False,
            }
            if kind == "odom":
                sensor = SensorConfig(
                    **common,
                    pose_use_child_frame=_bool(params, f"{p}_pose_use_child_frame", False, path),
                    pose_rejection_threshold=_float(params, f"{p}_pose_rejection_threshold", math.inf, path),
                    twist_rejection_threshold=_float(params, f"{p}_twist_rejection_threshold", math.inf, path),
                )
            elif kind == "pose":
                sensor = SensorConfig(
                    **common,
                    pose_use_child_frame=_bool(params, f"{p}_pose_use_child_frame", False, path),
                    pose_rejection_threshold=_float(params, f"{p}_rejection_threshold", math.inf, path),
                )
            elif kind == "twist":
                sensor = SensorConfig(
                    **common, twist_rejection_threshold=_float(params, f"{p}_rejection_threshold", math.inf, path)
                )
            else:
                if f"{p}_angular_velocity_rejection_threshold" in params:
                    notes.append(
                        f"{p}_angular_velocity_rejection_threshold: not read by robot_localization "
                        f"(it reads {p}_twist_rejection_threshold); ignored here too"
                    )
                if any(uv[0:3]) or any(uv[6:9]):
                    notes.append(f"{p}_config: position and linear velocity of an IMU are ignored (as the node does)")
                common["update_vector"] = tuple(False if j in (0, 1, 2, 6, 7, 8) else v for j, v in enumerate(uv))
                sensor = SensorConfig(
                    **common,
                    pose_rejection_threshold=_float(params, f"{p}_pose_rejection_threshold", math.inf, path),
                    twist_rejection_threshold=_float(params, f"{p}_twist_rejection_threshold", math.inf, path),
                    linear_acceleration_rejection_threshold=_float(
                        params, f"{p}_linear_acceleration_rejection_threshold", math.inf, path
                    ),
                    remove_gravitational_acceleration=_bool(
                        params, f"{p}_remove_gravitational_acceleration", False, path
                    ),
                )
            if sensor.differential and sensor.relative:
                notes.append(f"{p}: both _differential and _relative are true; differential wins (as in the node)")
            sensors.append(sensor)
            i += 1
        skipped = sorted(
            int(m.group(2))
            for k in params
            if (m := _SENSOR_KEY.match(k)) and m.group(1) == kind and m.group(3) == "" and int(m.group(2)) > i
        )
        for j in skipped:
            notes.append(f"{kind}{j}: ignored, because {kind}{i} is missing (inputs are enumerated without gaps)")
    return sensors


def load_robot_localization(path: str | Path, node: str | None = None) -> EkfConfig:
    path = Path(path)
    name, params = find_node(_load(path), path, node)
    notes = _check_keys(params, path)
    sensors = _sensors(params, path, notes)
    if not sensors:
        raise _err(path, f"node {name} configures no input (odom0, pose0, twist0 or imu0)")
    frequency = _float(params, "frequency", 30.0, path)
    if not 0 < frequency <= MAX_FREQUENCY:
        raise _err(path, f"frequency {frequency!r}: must be in (0, {MAX_FREQUENCY:g}] Hz")
    control = ControlConfig()
    if _bool(params, "use_control", False, path):
        acc_lim = _floats(params, "acceleration_limits", 6, path, default=(1.0,) * 6)
        acc_gain = _floats(params, "acceleration_gains", 6, path, default=(1.0,) * 6)
        control = ControlConfig(
            enabled=True,
            timeout=_float(params, "control_timeout", 0.0, path),
            config=_bools(params, "control_config", 6, path),
            acceleration_limits=acc_lim,
            deceleration_limits=_floats(params, "deceleration_limits", 6, path, default=acc_lim),
            acceleration_gains=acc_gain,
            deceleration_gains=_floats(params, "deceleration_gains", 6, path, default=acc_gain),
        )
    q = params.get("process_noise_covariance")
    p0 = params.get("initial_estimate_covariance")
    x0 = _floats(params, "initial_state", 15, path, default=None)
    kwargs: EkfMatrices = {}
    if q is not None:
        kwargs["process_noise_covariance"] = covariance_matrix(q, "process_noise_covariance", path)
    if p0 is not None:
        kwargs["initial_estimate_covariance"] = covariance_matrix(p0, "initial_estimate_covariance", path)
    if x0 is not None:
        kwargs["initial_state"] = np.asarray(x0, dtype=float)
    timeout = params.get("sensor_timeout")
    return EkfConfig(
        sensors=tuple(sensors),
        frequency=frequency,
        sensor_timeout=None if timeout is None else _float(params, "sensor_timeout", 0.0, path),
        two_d_mode=_bool(params, "two_d_mode", False, path),
        map_frame=_str(params, "map_frame", "map", path),
        odom_frame=_str(params, "odom_frame", "odom", path),
        base_link_frame=_str(params, "base_link_frame", "base_link", path),
        world_frame=_str(params, "world_frame", None, path),
        base_link_frame_output=_str(params, "base_link_frame_output", None, path),
        dynamic_process_noise_covariance=_bool(params, "dynamic_process_noise_covariance", False, path),
        predict_to_current_time=_bool(params, "predict_to_current_time", False, path),
        gravitational_acceleration=_float(params, "gravitational_acceleration", 9.80665, path),
        control=control,
        source=f"{path} (node {name})",
        notes=tuple(dict.fromkeys(notes)),
        **kwargs,
    )
