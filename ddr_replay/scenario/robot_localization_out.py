"""An ``EkfConfig`` written as a robot_localization ROS 2 parameter file: only keys the node knows
(``ddr-replay ekf --config`` and robot_localization read it unmodified), every value that differs
from a starting configuration commented with the old value.

What robot_localization cannot express (a per-sensor covariance scale or fixed covariance: the node
takes the message's covariance) is left out; ``inexpressible`` lists it, for the user to change in
the drivers instead. Sensors are numbered per kind (``odom0, odom1, pose0, ...``) in configuration
order; a sensor that no log fed is left out (``topics`` holds those that were).
"""

from __future__ import annotations

import json
import math

import numpy as np

from ddr_replay.scenario.ekf_config import STATE_NAMES, EkfConfig, SensorConfig

NODE = "ekf_filter_node"


def number(v: float) -> str:
    """A float YAML 1.1 and ROS both read as a float: a dot in the mantissa (1.0e-09, not 1e-09)."""
    text = repr(float(v))
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa and mantissa not in ("inf", "-inf", "nan"):
        mantissa += ".0"
    return mantissa + (f"e{exponent}" if e else "")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return number(v)


def inexpressible(cfg: EkfConfig, topics: dict[str, str]) -> list[str]:
    """The sensor settings a robot_localization file cannot hold."""
    out = []
    for s in cfg.sensors:
        if s.name not in topics:
            continue
        if s.covariance.mode == "scale" and s.covariance.scale != 1.0:
            out.append(
                f"{s.display} ({topics[s.name]}): covariance scaled by {s.covariance.scale:.4g}: multiply the "
                "covariance the driver publishes by it"
            )
        elif s.covariance.mode == "fixed":
            out.append(
                f"{s.display} ({topics[s.name]}): a fixed covariance (diagonal {list(s.covariance.diagonal)}): "
                "make the driver publish it"
            )
    return out


def _ros_names(cfg: EkfConfig, topics: dict[str, str]) -> list[tuple[str, SensorConfig]]:
    count: dict[str, int] = {}
    out = []
    for s in cfg.sensors:
        if s.name in topics and s.kind in ("odom", "pose", "twist", "imu"):
            out.append((f"{s.kind}{count.get(s.kind, 0)}", s))
            count[s.kind] = count.get(s.kind, 0) + 1
    return out


def _thresholds(prefix: str, s: SensorConfig) -> list[tuple[str, float]]:
    if s.kind == "odom":
        pairs = [
            ("_pose_rejection_threshold", s.pose_rejection_threshold),
            ("_twist_rejection_threshold", s.twist_rejection_threshold),
        ]
    elif s.kind == "pose":
        pairs = [("_rejection_threshold", s.pose_rejection_threshold)]
    elif s.kind == "twist":
        pairs = [("_rejection_threshold", s.twist_rejection_threshold)]
    else:
        pairs = [
            ("_pose_rejection_threshold", s.pose_rejection_threshold),
            ("_twist_rejection_threshold", s.twist_rejection_threshold),
            ("_linear_acceleration_rejection_threshold", s.linear_acceleration_rejection_threshold),
        ]
    return [(prefix + k, v) for k, v in pairs]


def to_robot_localization(
    cfg: EkfConfig, topics: dict[str, str], before: EkfConfig | None = None, *, node: str = NODE, header: str = ""
) -> str:
    """The parameter file's text (``topics``: sensor name -> the topic it was fed from)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [f"{node}:", "  ros__parameters:"]
    old_sensors = {s.name: s for s in before.sensors} if before is not None else {}

    def put(key: str, value, old=None, has_old: bool = False) -> None:
        note = ""
        if has_old and _value(old) != _value(value):
            was = (
                "no gate (inf)"
                if isinstance(old, float) and math.isinf(old)
                else _value(old)
                if old is not None
                else "unset"
            )
            note = f"  # was {was}"
        lines.append(f"    {key}: {_value(value)}{note}")

    def old(attr: str):
        return (getattr(before, attr), True) if before is not None else (None, False)

    put("frequency", cfg.frequency, *old("frequency"))
    if cfg.sensor_timeout is not None:
        put("sensor_timeout", cfg.sensor_timeout, *old("sensor_timeout"))
    put("two_d_mode", cfg.two_d_mode, *old("two_d_mode"))
    for key in ("map_frame", "odom_frame", "base_link_frame"):
        put(key, getattr(cfg, key))
    put("world_frame", cfg.world)
    if cfg.base_link_frame_output is not None:
        put("base_link_frame_output", cfg.base_link_frame_output)
    put("dynamic_process_noise_covariance", cfg.dynamic_process_noise_covariance)
    put("predict_to_current_time", cfg.predict_to_current_time)
    if cfg.gravitational_acceleration != 9.80665:
        put("gravitational_acceleration", cfg.gravitational_acceleration)
    put("initial_state", [float(v) for v in cfg.initial_state])
    if cfg.control.enabled:
        c = cfg.control
        put("use_control", True)
        put("control_timeout", c.timeout)
        put("control_config", list(c.config))
        for key in ("acceleration_limits", "deceleration_limits", "acceleration_gains", "deceleration_gains"):
            put(key, [float(v) for v in getattr(c, key)])
    for key, attr in (
        ("process_noise_covariance", "process_noise_covariance"),
        ("initial_estimate_covariance", "initial_estimate_covariance"),
    ):
        matrix = np.asarray(getattr(cfg, attr), float)
        prev = np.asarray(getattr(before, attr), float) if before is not None else matrix
        lines.append(f"    {key}: [")
        for i, name in enumerate(STATE_NAMES):
            row = ", ".join(number(v) for v in matrix[i])
            end = "," if i < 14 else ""
            changed = [STATE_NAMES[j] for j in range(15) if matrix[i, j] != prev[i, j]]
            note = ""
            if changed == [name]:
                note = f"  # {name}: was {number(prev[i, i])}"
            elif changed:
                note = f"  # {name} row: was [{', '.join(number(v) for v in prev[i])}]"
            lines.append(f"      {row}{end}{note}")
        lines.append("    ]")
    for prefix, s in _ros_names(cfg, topics):
        o = old_sensors.get(s.name)
        lines.append(f"    # {s.display}")
        put(prefix, topics[s.name])
        put(f"{prefix}_config", list(s.update_vector), o.update_vector if o else None, o is not None)
        if s.kind != "twist":
            put(f"{prefix}_differential", s.differential, o.differential if o else None, o is not None)
            put(f"{prefix}_relative", s.relative, o.relative if o else None, o is not None)
        if s.kind in ("odom", "pose"):
            put(f"{prefix}_pose_use_child_frame", s.pose_use_child_frame)
        for key, value in _thresholds(prefix, s):
            prev_value = dict(_thresholds(prefix, o)).get(key) if o else None
            if math.isfinite(value):
                put(key, value, prev_value, o is not None)
        if s.kind == "imu":
            put(f"{prefix}_remove_gravitational_acceleration", s.remove_gravitational_acceleration)
    return "\n".join(lines) + "\n"
