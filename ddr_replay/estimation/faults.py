"""What-if fault injection on a sensor's messages, before the EKF sees them.

A fault is written ``SENSOR:KIND[:ARGS]`` (``--fault``, repeatable):

=====================================  ==================================================================
``vo:drop:20-35[,50-60]``              remove the messages in these windows (seconds since the log's start)
``imu0:noise:0.02``                    Gaussian noise (this standard deviation) on every fused field
``wheel:noise:vx=0.05,vyaw=0.01``      ... or on the fields named (state names)
``imu:bias:vyaw=0.02[@10-40]``         a constant offset on the fields named, optionally in a window
``lidar:inflate:100[@20-35]``          covariances multiplied by this factor, optionally in a window
``vo:jump:30:0.5,-0.2,0.3``            from t = 30 s on, poses shifted by (dx, dy, dyaw) in their frame:
                                       a visual-odometry map re-initialisation
=====================================  ==================================================================

SENSOR is a configured input's name (``odom0``), its label, its topic, its role (``visual_odom``) or
an alias (``vo``, ``lidar``, ``wheel``, ``imu``, ``gt``). Noise is seeded (``seed``), so a what-if
replays identically. The log itself is never changed: faults apply to copies of the records.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeGuard

import numpy as np

from ddr_replay import geometry
from ddr_replay import records as rec
from ddr_replay.checks import MAX_MAGNITUDE
from ddr_replay.errors import UsageError
from ddr_replay.records import RoleMap

KINDS = ("drop", "noise", "bias", "inflate", "jump")
ALIASES = {
    "vo": "visual_odom",
    "lidar": "lidar_odom",
    "wheel": "wheel_odom",
    "odom": "wheel_odom",
    "imu": "imu",
    "gt": "ground_truth",
    "cmd": "cmd_vel",
}
FIELDS = rec.STATE_NAMES  # a fault may touch any state


@dataclass(frozen=True)
class Fault:
    sensor: str
    kind: str
    windows: tuple[tuple[float, float], ...] = ()  # seconds since the log start; empty: always
    values: tuple[tuple[str, float], ...] = ()  # field -> sigma / bias; ("*", sigma) for all fused fields
    factor: float = 1.0
    at_s: float = 0.0
    jump: tuple[float, float, float] = (0.0, 0.0, 0.0)
    text: str = ""


_WINDOW = re.compile(r"^\s*(-?[\d.]+)\s*-\s*(-?[\d.]+)\s*$")


def _windows(text: str, spec: str) -> tuple[tuple[float, float], ...]:
    out = []
    for part in text.split(","):
        m = _WINDOW.match(part)
        try:
            ok = m is not None and float(m.group(1)) < float(m.group(2))
        except ValueError:  # "1.2.3"
            ok = False
        if not ok or m is None:
            raise UsageError(f"`faults` {spec!r}: window {part!r} is not START-END in seconds")
        out.append((float(m.group(1)), float(m.group(2))))
    return tuple(out)


def _values(text: str, spec: str) -> tuple[tuple[str, float], ...]:
    try:
        if "=" not in text:
            return (("*", float(text)),)
        out = []
        for item in text.split(","):
            name, _, value = item.partition("=")
            name = name.strip()
            if name not in FIELDS:
                raise UsageError(f"`faults` {spec!r}: unknown field {name!r} (fields: {', '.join(FIELDS)})")
            out.append((name, float(value)))
        return tuple(out)
    except ValueError:
        raise UsageError(f"`faults` {spec!r}: {text!r} is not a number or FIELD=NUMBER list") from None


def parse_fault(spec: str) -> Fault:
    """The fault of ``spec``, every number checked: finite, a noise sigma >= 0, an inflation factor > 0."""
    fault = _parse_fault(spec)
    numbers = [v for _n, v in fault.values] + [fault.factor, fault.at_s, *fault.jump]
    numbers += [t for w in fault.windows for t in w]
    if not all(np.isfinite(numbers)) or any(abs(v) > MAX_MAGNITUDE for v in numbers):
        raise UsageError(f"`faults` {spec!r}: every number must be finite, at most {MAX_MAGNITUDE:g} in magnitude")
    if fault.kind == "noise" and any(v < 0 for _n, v in fault.values):
        raise UsageError(f"`faults` {spec!r}: a noise standard deviation must be >= 0")
    if fault.kind == "inflate" and not fault.factor > 0:
        raise UsageError(f"`faults` {spec!r}: the inflation factor must be > 0")
    return fault


def _parse_fault(spec: str) -> Fault:
    parts = spec.split(":")
    if len(parts) < 3 or parts[1] not in KINDS:
        raise UsageError(
            f"`faults` {spec!r}: write SENSOR:KIND:ARGS with KIND one of {', '.join(KINDS)} (e.g. vo:drop:20-35)"
        )
    sensor, kind, args = parts[0], parts[1], ":".join(parts[2:])
    body, _, window = args.partition("@")
    windows = _windows(window, spec) if window else ()
    try:
        if kind == "drop":
            return Fault(sensor, kind, windows=_windows(args, spec), text=spec)
        if kind in ("noise", "bias"):
            return Fault(sensor, kind, windows=windows, values=_values(body, spec), text=spec)
        if kind == "inflate":
            return Fault(sensor, kind, windows=windows, factor=float(body), text=spec)
        at, _, delta = args.partition(":")
        dx, dy, dyaw = (float(v) for v in delta.split(","))
        return Fault(sensor, kind, at_s=float(at), jump=(dx, dy, dyaw), text=spec)
    except ValueError:
        raise UsageError(f"`faults` {spec!r}: arguments do not parse (see `ddr-replay ekf --help`)") from None


def _topic_of(fault: Fault, sensors: dict[str, str], roles: RoleMap, labels: dict[str, str]) -> str:
    name = fault.sensor
    if name in sensors:
        return sensors[name]
    if name in labels:
        return sensors[labels[name]]
    if name in sensors.values():
        return name
    role = ALIASES.get(name, name)
    topic = roles.get(role)
    if topic is not None and topic in sensors.values():
        return topic
    known = ", ".join(sorted(set(sensors) | set(labels) | set(ALIASES)))
    raise UsageError(f"`faults` {fault.text!r}: no fused sensor {name!r} (use one of: {known})")


def check_sensors(
    faults: Sequence[Fault], sensors: dict[str, str], roles: RoleMap, labels: dict[str, str] | None = None
) -> None:
    """A UsageError for the first fault whose sensor ``apply`` would not find (the same resolution)."""
    for fault in faults:
        _topic_of(fault, sensors, roles, labels or {})


def _in_windows(t_s: np.ndarray, windows: tuple[tuple[float, float], ...]) -> np.ndarray:
    if not windows:
        return np.ones(t_s.shape, bool)
    hit = np.zeros(t_s.shape, bool)
    for a, b in windows:
        hit |= (t_s >= a) & (t_s <= b)
    return hit


def _field_arrays(series: rec.TimeSeries) -> dict[str, tuple[str, int]]:
    """state field -> (record attribute, column) for the fields a record carries."""
    out: dict[str, tuple[str, int]] = {}
    if isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        out.update({f: ("position", i) for i, f in enumerate(("x", "y", "z"))})
    if isinstance(series, rec.OdometrySamples):
        out.update({f: ("linear_velocity", i) for i, f in enumerate(("vx", "vy", "vz"))})
        out.update({f: ("angular_velocity", i) for i, f in enumerate(("vroll", "vpitch", "vyaw"))})
    if isinstance(series, rec.TwistSamples):
        out.update({f: ("linear", i) for i, f in enumerate(("vx", "vy", "vz"))})
        out.update({f: ("angular", i) for i, f in enumerate(("vroll", "vpitch", "vyaw"))})
    if isinstance(series, rec.ImuSamples):
        out.update({f: ("angular_velocity", i) for i, f in enumerate(("vroll", "vpitch", "vyaw"))})
        out.update({f: ("linear_acceleration", i) for i, f in enumerate(("ax", "ay", "az"))})
    return out


def _has_orientation(
    series: rec.TimeSeries,
) -> TypeGuard[rec.OdometrySamples | rec.PoseSamples | rec.ImuSamples]:
    return isinstance(series, rec.OdometrySamples | rec.PoseSamples | rec.ImuSamples)


def _perturb(
    series: rec.TimeSeries, fault: Fault, hit: np.ndarray, rng: np.random.Generator, fused: set[str]
) -> rec.TimeSeries:
    fields = _field_arrays(series)
    pairs = list(fault.values)
    if len(pairs) == 1 and pairs[0][0] == "*":  # every field the sensor fuses
        sigma = pairs[0][1]
        pairs = [
            (f, sigma) for f in FIELDS if f in fused and (f in fields or (f == "yaw" and _has_orientation(series)))
        ]
    changes: dict[str, Any] = {}  # Any: dataclasses.replace checks each keyword against its field
    yaw_delta = np.zeros(len(series))
    for name, value in pairs:
        amount = rng.normal(0.0, value, size=len(series)) if fault.kind == "noise" else np.full(len(series), value)
        amount = np.where(hit, amount, 0.0)
        if name in ("roll", "pitch", "yaw"):
            if not _has_orientation(series):
                raise UsageError(f"`faults` {fault.text!r}: {series.topic} has no orientation")
            if name != "yaw":
                raise UsageError(f"`faults` {fault.text!r}: orientation faults are on yaw only")
            yaw_delta += amount
            continue
        if name not in fields:
            raise UsageError(f"`faults` {fault.text!r}: {series.topic} ({series.msgtype}) has no field {name}")
        attr, col = fields[name]
        arr = changes.get(attr, getattr(series, attr).copy())
        arr[:, col] += amount
        changes[attr] = arr
    if yaw_delta.any() and _has_orientation(series):  # a yaw fault on a series without one raised above
        q = geometry.from_rpy(0.0, 0.0, yaw_delta)
        changes["orientation"] = geometry.multiply(q, series.orientation)
    return dataclasses.replace(series, **changes)


def _inflate(series: rec.TimeSeries, factor: float, hit: np.ndarray) -> rec.TimeSeries:
    changes: dict[str, Any] = {}  # Any: dataclasses.replace checks each keyword against its field
    for f in dataclasses.fields(series):
        if f.name.endswith("covariance"):
            cov = getattr(series, f.name).copy()
            if isinstance(series, rec.ImuSamples):
                # keep REP 145's -1 "not provided" markers as they are
                unset = np.abs(cov[:, 0, 0] + 1.0) < 1e-9
                scale = np.where(hit & ~unset, factor, 1.0)
            else:
                scale = np.where(hit, factor, 1.0)
            changes[f.name] = cov * scale[:, None, None]
    return dataclasses.replace(series, **changes)


def _jump(series: rec.TimeSeries, fault: Fault, t_s: np.ndarray) -> rec.TimeSeries:
    if not isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        raise UsageError(f"`faults` {fault.text!r}: {series.topic} carries no pose to jump")
    after = t_s >= fault.at_s
    dx, dy, dyaw = fault.jump
    c, s = np.cos(dyaw), np.sin(dyaw)
    pos = series.position.copy()
    x, y = pos[after, 0], pos[after, 1]
    pos[after, 0] = c * x - s * y + dx
    pos[after, 1] = s * x + c * y + dy
    ori = series.orientation.copy()
    ori[after] = geometry.multiply(geometry.from_rpy(0.0, 0.0, dyaw), ori[after])
    return dataclasses.replace(series, position=pos, orientation=ori)


def apply(
    faults: Sequence[Fault],
    series: dict[str, rec.TimeSeries],
    sensors: dict[str, str],
    roles: RoleMap,
    start_ns: int,
    *,
    labels: dict[str, str] | None = None,
    fused: dict[str, set[str]] | None = None,
    seed: int = 0,
) -> dict[str, rec.TimeSeries]:
    """``sensors``: sensor name -> topic; ``fused``: topic -> the state fields its sensor fuses."""
    # The records with the faults applied: new records, the inputs are not modified.
    if not faults:
        return series
    rng = np.random.default_rng(seed)
    out = dict(series)
    for fault in faults:
        topic = _topic_of(fault, sensors, roles, labels or {})
        s = out[topic]
        t_s = (s.log_ns - start_ns) / 1e9
        if fault.kind == "drop":
            s = s.select(~_in_windows(t_s, fault.windows))
        elif fault.kind in ("noise", "bias"):
            s = _perturb(s, fault, _in_windows(t_s, fault.windows), rng, (fused or {}).get(topic, set(FIELDS)))
        elif fault.kind == "inflate":
            s = _inflate(s, fault.factor, _in_windows(t_s, fault.windows))
        else:
            s = _jump(s, fault, t_s)
        out[topic] = s
    return out
