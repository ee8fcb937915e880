"""Helpers the command functions share."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.logs import detect_roles
from ddr_replay.logs.log import Log


def log_roles(log: Log, *, profile: str | None = "create3", roles: dict[str, str] | None = None):
    """Roles over the topics of ``log`` (from its index: no pass over the messages)."""
    types = log.topic_types()
    return detect_roles(types, profile=profile, overrides=roles)


def reading_key(options, roles: dict[str, str] | None) -> list:
    """How a log is read, as a resume key holds it: the reading options (defaults when None) and the
    role overrides, in a stable order (sweep's task ids and tune's trials both)."""
    from ddr_replay.logs import ReadOptions

    return [repr(options or ReadOptions()), sorted((roles or {}).items())]


def parse_static_tf(text: str) -> tuple[str, str, np.ndarray, np.ndarray]:
    """``"PARENT CHILD X Y Z ROLL PITCH YAW"`` (metres, radians), as tf2's static_transform_publisher."""
    from ddr_replay import geometry

    parts = text.split()
    if len(parts) != 8:
        raise UsageError(f'`static_tfs` {text!r}: write "PARENT CHILD X Y Z ROLL PITCH YAW" (metres, radians)')
    try:
        x, y, z, roll, pitch, yaw = (float(v) for v in parts[2:])
    except ValueError:
        raise UsageError(f"`static_tfs` {text!r}: X Y Z ROLL PITCH YAW must be numbers") from None
    if not all(np.isfinite(v) for v in (x, y, z, roll, pitch, yaw)):
        raise UsageError(f"`static_tfs` {text!r}: X Y Z ROLL PITCH YAW must be finite numbers")
    if parts[0] == parts[1]:
        raise UsageError(f"`static_tfs` {text!r}: PARENT and CHILD must be two frames")
    return parts[0], parts[1], np.array([x, y, z]), geometry.from_rpy(roll, pitch, yaw)


def parse_sets(items: Sequence[str]) -> dict:
    """``["k1=0.6", "conversion=integrate"]`` -> dict with numbers converted."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"`overrides` {item!r}: write KEY=VALUE, e.g. k1=0.6")
        value = value.strip()
        try:
            parsed: object = float(value)
        except ValueError:
            try:
                parsed = [float(v) for v in value.split(",")] if "," in value else value
            except ValueError:
                parsed = value  # text: the parameter's own check names it (a choice, or not a number)
        out[key.strip()] = parsed
    return out
