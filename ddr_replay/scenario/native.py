"""ddr-replay's own EKF configuration (TOML or YAML): robot_localization's parameters with friendlier
names, per-sensor covariance policies, and topics by role.

```toml
[ekf]
frequency = 30.0
two_d_mode = true
process_noise = 0.05                 # a number (the diagonal), 15 values, or 225
initial_covariance = 1e-9

[[ekf.sensor]]
name = "wheel"                       # label in reports and in --fault
role = "wheel_odom"                  # or topic = "/odom"
type = "odom"                        # odom | pose | twist | imu; default: from the role / the topic's type
fuse = ["vx", "vy", "vyaw"]
differential = false
rejection_threshold = 5.0            # every part; or pose_ / twist_ / linear_acceleration_rejection_threshold
covariance = { scale = 4.0 }         # "message" (default), { fixed = { vx = 0.01, vyaw = 0.02 } }, { scale = k }
```
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal, cast

import numpy as np

from ddr_replay.checks import flag, number, numbers, text, threshold
from ddr_replay.errors import ConfigError, did_you_mean
from ddr_replay.records import ROLES
from ddr_replay.scenario.ekf_config import (
    MAX_FREQUENCY,
    SENSOR_KINDS,
    STATE_NAMES,
    ControlConfig,
    CovarianceOverride,
    EkfConfig,
    EkfMatrices,
    SensorConfig,
    SensorKind,
    check_covariance,
)
from ddr_replay.yamlio import load_config_file

EKF_KEYS = {
    "frequency",
    "sensor_timeout",
    "two_d_mode",
    "map_frame",
    "odom_frame",
    "base_link_frame",
    "world_frame",
    "base_link_frame_output",
    "process_noise",
    "initial_covariance",
    "initial_state",
    "dynamic_process_noise",
    "predict_to_current_time",
    "gravity",
    "emulate_timer",
    "sensor",
    "control",
}
SENSOR_KEYS = {
    "name",
    "role",
    "topic",
    "type",
    "fuse",
    "update_vector",
    "differential",
    "relative",
    "pose_use_child_frame",
    "rejection_threshold",
    "pose_rejection_threshold",
    "twist_rejection_threshold",
    "linear_acceleration_rejection_threshold",
    "covariance",
    "remove_gravity",
}
CONTROL_KEYS = {
    "enabled",
    "topic",
    "role",
    "timeout",
    "axes",
    "acceleration_limits",
    "deceleration_limits",
    "acceleration_gains",
    "deceleration_gains",
}
ROLE_KINDS = {"wheel_odom": "odom", "lidar_odom": "auto", "visual_odom": "auto", "ground_truth": "auto", "imu": "imu"}


def _unknown(keys, valid: set[str], where: str, path: Path) -> None:
    if not isinstance(keys, dict | list | tuple | set):
        raise ConfigError(f"{where} {keys!r}: must be a table" if isinstance(valid, set) else where, path=path)
    for key in keys:
        if not isinstance(key, str) or key not in valid:
            raise ConfigError(f"{where}: unknown key {key!r}{did_you_mean(key, valid, listing='keys')}", path=path)


def _matrix(value, key: str, path: Path) -> np.ndarray:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return number(value, f"ekf.{key}", low=0, path=path) * np.eye(15)
    if isinstance(value, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        if len(value) == 15:
            return np.diag(np.asarray(numbers(value, f"ekf.{key}", low=0, path=path), float))
        if len(value) == 225:
            return check_covariance(
                np.asarray(numbers(value, f"ekf.{key}", path=path), float).reshape(15, 15), f"ekf.{key}", path
            )
    raise ConfigError(f"ekf.{key}: give a number (the diagonal), 15 values or 225", path=path)


def _fuse(entry: dict, where: str, path: Path) -> tuple[bool, ...]:
    if "update_vector" in entry:
        uv = entry["update_vector"]
        if not isinstance(uv, list) or len(uv) != 15 or not all(isinstance(v, bool) for v in uv):
            raise ConfigError(f"{where}.update_vector: 15 true/false values", path=path)
        return tuple(uv)
    names = entry.get("fuse")
    if not isinstance(names, list) or not names:
        raise ConfigError(f'{where}: say what to fuse, e.g. fuse = ["vx", "vyaw"]', path=path)
    for n in names:
        if n not in STATE_NAMES:
            raise ConfigError(
                f"{where}.fuse: unknown state {n!r}{did_you_mean(n, STATE_NAMES, listing='states')}", path=path
            )
    return tuple(name in names for name in STATE_NAMES)


def _covariance(value, where: str, path: Path) -> CovarianceOverride:
    if value is None or value == "message":
        return CovarianceOverride()
    if isinstance(value, dict) and set(value) == {"scale"}:
        return CovarianceOverride(
            mode="scale", scale=number(value["scale"], f"{where}.covariance.scale", low=0, low_open=True, path=path)
        )
    if isinstance(value, dict) and set(value) == {"fixed"}:
        fixed = value["fixed"]
        if isinstance(fixed, dict):
            _unknown(fixed, set(STATE_NAMES), f"{where}.covariance.fixed", path)
            diag = tuple(
                number(fixed.get(n, 0.0), f"{where}.covariance.fixed.{n}", low=0, path=path) for n in STATE_NAMES
            )
        elif isinstance(fixed, list) and len(fixed) == 15:
            diag = numbers(fixed, f"{where}.covariance.fixed", low=0, path=path)
        else:
            raise ConfigError(f"{where}.covariance.fixed: a table of state = variance, or 15 values", path=path)
        return CovarianceOverride(mode="fixed", diagonal=diag)
    raise ConfigError(f'{where}.covariance: "message", {{ fixed = ... }} or {{ scale = ... }}', path=path)


def _threshold(entry: dict, key: str, where: str = "ekf.sensor", path: Path | None = None) -> float:
    value = entry.get(key, entry.get("rejection_threshold"))
    return math.inf if value is None else threshold(value, f"{where}.{key}", path=path)


def _sensor(entry: dict, i: int, path: Path) -> SensorConfig:
    where = f"ekf.sensor[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(f"{where}: a table", path=path)
    _unknown(entry, SENSOR_KEYS, where, path)
    role, topic = entry.get("role"), entry.get("topic")
    if (role is None) == (topic is None):
        raise ConfigError(f"{where}: give either role or topic", path=path)
    if topic is not None and not (isinstance(topic, str) and topic.strip()):
        raise ConfigError(f"{where}.topic {topic!r}: must be a topic name (a string)", path=path)
    if role is not None and role not in ROLES:
        raise ConfigError(f"{where}.role: unknown role {role!r}{did_you_mean(role, ROLES)}", path=path)
    kind = entry.get("type") or (ROLE_KINDS.get(role, "auto") if role else "auto")
    if kind not in (*SENSOR_KINDS, "auto"):
        raise ConfigError(f"{where}.type: one of {', '.join(SENSOR_KINDS)}", path=path)
    return SensorConfig(
        kind=cast(SensorKind | Literal["auto"], kind),  # checked just above
        index=i,
        topic=f"role:{role}" if role else str(topic),
        update_vector=_fuse(entry, where, path),
        differential=flag(entry.get("differential", False), f"{where}.differential", path=path),
        relative=flag(entry.get("relative", False), f"{where}.relative", path=path),
        pose_use_child_frame=flag(entry.get("pose_use_child_frame", False), f"{where}.pose_use_child_frame", path=path),
        pose_rejection_threshold=_threshold(entry, "pose_rejection_threshold", where, path),
        twist_rejection_threshold=_threshold(entry, "twist_rejection_threshold", where, path),
        linear_acceleration_rejection_threshold=_threshold(
            entry, "linear_acceleration_rejection_threshold", where, path
        ),
        remove_gravitational_acceleration=flag(
            entry.get("remove_gravity", False), f"{where}.remove_gravity", path=path
        ),
        covariance=_covariance(entry.get("covariance"), where, path),
        label=text(entry.get("name", ""), f"{where}.name", path=path),
    )


def _control(value, path: Path) -> ControlConfig:
    if not value:
        return ControlConfig()
    _unknown(value, CONTROL_KEYS, "ekf.control", path)
    axes = value.get("axes", ["vx", "vyaw"])
    names = ("vx", "vy", "vz", "vroll", "vpitch", "vyaw")
    _unknown(axes, set(names), "ekf.control.axes", path)

    def six(key, default):
        v = value.get(key, default)
        return numbers(v, f"ekf.control.{key}", length=6, path=path) if key in value else default

    acc_lim = six("acceleration_limits", (1.0,) * 6)
    acc_gain = six("acceleration_gains", (1.0,) * 6)
    topic = value.get("topic")
    return ControlConfig(
        enabled=flag(value.get("enabled", True), "ekf.control.enabled", path=path),
        topic=text(topic, "ekf.control.topic", path=path) if topic else f"role:{value.get('role', 'cmd_vel')}",
        timeout=number(value.get("timeout", 0.2), "ekf.control.timeout", low=0, path=path),
        config=tuple(n in axes for n in names),
        acceleration_limits=acc_lim,
        deceleration_limits=six("deceleration_limits", acc_lim),
        acceleration_gains=acc_gain,
        deceleration_gains=six("deceleration_gains", acc_gain),
    )


def from_mapping(doc: dict, path: Path, *, source: str | None = None) -> EkfConfig:
    if not isinstance(doc, dict) or not isinstance(doc.get("ekf"), dict):
        raise ConfigError("a native configuration has an [ekf] table", path=path)
    _unknown(doc, {"ekf"}, "top level", path)
    ekf = doc["ekf"]
    _unknown(ekf, EKF_KEYS, "ekf", path)
    sensors = ekf.get("sensor") or []
    if not isinstance(sensors, list) or not sensors:
        raise ConfigError("ekf: configure at least one [[ekf.sensor]]", path=path)
    kwargs: EkfMatrices = {}
    if "process_noise" in ekf:
        kwargs["process_noise_covariance"] = _matrix(ekf["process_noise"], "process_noise", path)
    if "initial_covariance" in ekf:
        kwargs["initial_estimate_covariance"] = _matrix(ekf["initial_covariance"], "initial_covariance", path)
    if "initial_state" in ekf:
        x0 = ekf["initial_state"]
        if not isinstance(x0, list) or len(x0) != 15:
            raise ConfigError("ekf.initial_state: 15 values", path=path)
        kwargs["initial_state"] = np.asarray(numbers(x0, "ekf.initial_state", length=15, path=path), float)
    frequency = number(ekf.get("frequency", 30.0), "ekf.frequency", low=0, low_open=True, high=MAX_FREQUENCY, path=path)
    timeout = ekf.get("sensor_timeout")
    if timeout is not None:
        timeout = number(timeout, "ekf.sensor_timeout", low=0, low_open=True, path=path)
    for key in ("two_d_mode", "dynamic_process_noise", "predict_to_current_time", "emulate_timer"):
        flag(ekf.get(key, False), f"ekf.{key}", path=path)
    for key in ("map_frame", "odom_frame", "base_link_frame", "world_frame", "base_link_frame_output"):
        if ekf.get(key) is not None:
            text(ekf[key], f"ekf.{key}", path=path)
    return EkfConfig(
        sensors=tuple(_sensor(e, i, path) for i, e in enumerate(sensors)),
        frequency=frequency,
        sensor_timeout=timeout,
        two_d_mode=bool(ekf.get("two_d_mode", False)),
        map_frame=str(ekf.get("map_frame", "map")),
        odom_frame=str(ekf.get("odom_frame", "odom")),
        base_link_frame=str(ekf.get("base_link_frame", "base_link")),
        world_frame=ekf.get("world_frame"),
        base_link_frame_output=ekf.get("base_link_frame_output"),
        dynamic_process_noise_covariance=bool(ekf.get("dynamic_process_noise", False)),
        predict_to_current_time=bool(ekf.get("predict_to_current_time", False)),
        gravitational_acceleration=number(ekf.get("gravity", 9.80665), "ekf.gravity", path=path),
        emulate_timer=bool(ekf.get("emulate_timer", False)),
        control=_control(ekf.get("control"), path),
        source=source or str(path),
        **kwargs,
    )


def load_native(path: str | Path) -> EkfConfig:
    return from_mapping(load_config_file(path), Path(path))


def to_native(cfg: EkfConfig) -> dict:
    """The native mapping of ``cfg`` (``from_mapping`` reads it back to the same configuration), so a
    run's resolved EKF configuration can be saved and repeated exactly."""
    sensors = []
    for s in cfg.sensors:
        entry = {
            "name": s.label or s.name,
            "type": s.kind,
            "update_vector": list(s.update_vector),
            "differential": s.differential,
            "relative": s.relative,
            "pose_use_child_frame": s.pose_use_child_frame,
            "remove_gravity": s.remove_gravitational_acceleration,
        }
        if s.topic.startswith("role:"):
            entry["role"] = s.topic[5:]
        else:
            entry["topic"] = s.topic
        for key in ("pose_rejection_threshold", "twist_rejection_threshold", "linear_acceleration_rejection_threshold"):
            value = getattr(s, key)
            if math.isfinite(value):
                entry[key] = value
        if s.covariance.mode == "scale":
            entry["covariance"] = {"scale": s.covariance.scale}
        elif s.covariance.mode == "fixed":
            entry["covariance"] = {"fixed": list(s.covariance.diagonal)}
        sensors.append(entry)
    ekf = {
        "frequency": cfg.frequency,
        "two_d_mode": cfg.two_d_mode,
        "map_frame": cfg.map_frame,
        "odom_frame": cfg.odom_frame,
        "base_link_frame": cfg.base_link_frame,
        "process_noise": np.asarray(cfg.process_noise_covariance, float).reshape(-1).tolist(),
        "initial_covariance": np.asarray(cfg.initial_estimate_covariance, float).reshape(-1).tolist(),
        "initial_state": np.asarray(cfg.initial_state, float).tolist(),
        "dynamic_process_noise": cfg.dynamic_process_noise_covariance,
        "predict_to_current_time": cfg.predict_to_current_time,
        "gravity": cfg.gravitational_acceleration,
        "emulate_timer": cfg.emulate_timer,
        "sensor": sensors,
    }
    if cfg.sensor_timeout is not None:
        ekf["sensor_timeout"] = cfg.sensor_timeout
    if cfg.world_frame is not None:
        ekf["world_frame"] = cfg.world_frame
    if cfg.base_link_frame_output is not None:
        ekf["base_link_frame_output"] = cfg.base_link_frame_output
    c = cfg.control
    if c.enabled:
        names = ("vx", "vy", "vz", "vroll", "vpitch", "vyaw")
        control = {
            "enabled": True,
            "timeout": c.timeout,
            "axes": [n for n, on in zip(names, c.config, strict=True) if on],
            "acceleration_limits": list(c.acceleration_limits),
            "deceleration_limits": list(c.deceleration_limits),
            "acceleration_gains": list(c.acceleration_gains),
            "deceleration_gains": list(c.deceleration_gains),
        }
        control["role" if c.topic.startswith("role:") else "topic"] = c.topic.removeprefix("role:")
        ekf["control"] = control
    return {"ekf": ekf}


def with_ekf_changes(cfg: EkfConfig, changes: dict[str, object], *, where: str = "sweep") -> EkfConfig:
    """``cfg`` with parameters changed by name, through its native mapping (so every change is
    checked as a native file would be). Names:

    - any [ekf] key: ``frequency``, ``two_d_mode``, ``process_noise`` (a number sets the diagonal), ...
    - ``process_noise.STATE`` / ``initial_covariance.STATE``: one diagonal entry (``vx``, ``yaw``, ...)
    - ``sensor.NAME.KEY``: a key of the sensor named NAME (``fuse``, ``update_vector``, ``differential``,
      ``covariance``, a threshold, ...); ``sensor.NAME.covariance_scale`` scales its message covariance;
      ``sensor.NAME.enabled = false`` leaves the sensor out.
    """
    doc = to_native(cfg)
    ekf = doc["ekf"]
    path = Path(where)
    for name, value in changes.items():
        parts = name.split(".")
        if parts[0] in ("process_noise", "initial_covariance") and len(parts) == 2:
            if parts[1] not in STATE_NAMES:
                raise ConfigError(
                    f"ekf.{name}: unknown state {parts[1]!r}{did_you_mean(parts[1], STATE_NAMES)}", path=path
                )
            i = STATE_NAMES.index(parts[1])
            matrix = list(ekf[parts[0]])
            matrix[i * 15 + i] = number(value, f"ekf.{name}", low=0, path=path)
            ekf[parts[0]] = matrix
        elif parts[0] == "sensor" and len(parts) == 3:
            entries = [s for s in ekf["sensor"] if s["name"] == parts[1]]
            if not entries:
                names = [s["name"] for s in ekf["sensor"]]
                raise ConfigError(f"ekf.{name}: no sensor named {parts[1]!r} (sensors: {', '.join(names)})", path=path)
            entry, key = entries[0], parts[2]
            if key == "enabled":
                from ddr_replay.checks import flag

                if not flag(value, f"ekf.{name}", path=path):  # the text "false" was true
                    ekf["sensor"] = [s for s in ekf["sensor"] if s is not entry]
            elif key == "covariance_scale":
                entry["covariance"] = {"scale": number(value, f"ekf.{name}", low=0, low_open=True, path=path)}
            else:
                _unknown([key], SENSOR_KEYS - {"name"}, f"ekf.sensor.{parts[1]}", path)
                if key == "fuse":
                    entry.pop("update_vector", None)
                elif key == "update_vector":
                    entry.pop("fuse", None)
                entry[key] = value
        elif len(parts) == 1:
            _unknown([name], EKF_KEYS - {"sensor"}, "ekf", path)
            ekf[name] = value
        else:
            raise ConfigError(
                f"ekf.{name}: write KEY, process_noise.STATE, initial_covariance.STATE or sensor.NAME.KEY", path=path
            )
    return from_mapping(doc, path, source=f"{cfg.source} with {', '.join(f'{k}={v}' for k, v in changes.items())}")
