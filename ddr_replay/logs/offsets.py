"""Per-topic time offsets (``--time-offset TOPIC=SECONDS``, ``simulate --delay TOPIC=SECONDS``).

An offset of ``s`` seconds says the topic's stamps are ``s`` late: reading moves every time of that
topic (header stamps, log times, so ``t_ns`` whichever orders it; TF topics too) by ``-s`` before
anything uses them. ``ddr-replay sync`` estimates them with this sign.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import numpy as np

from ddr_replay.checks import number
from ddr_replay.errors import ConfigError, UsageError
from ddr_replay.timebase import S

MAX_OFFSET_S = 10.0  # |offset| above this is not a sensor delay but a clock problem (see clock.py)


def parse_offsets(items: Iterable[str], option: str = "`time_offsets`") -> tuple[tuple[str, float], ...]:
    """``["/imu=0.03", ...]`` -> ``(("/imu", 0.03), ...)``; each topic once, finite, |s| <= 10."""
    out: dict[str, float] = {}
    for item in items:
        topic, sep, value = str(item).rpartition("=")
        topic = topic.strip()
        if not sep or not topic:
            raise UsageError(f"{option} {item!r}: write TOPIC=SECONDS, e.g. {option} /imu=0.03")
        if topic in out:
            raise UsageError(f"{option} {topic}: given twice")
        out[topic] = number(value.strip(), f"{option} {topic}", low=-MAX_OFFSET_S, high=MAX_OFFSET_S, error=UsageError)
    return tuple(out.items())


def offsets_of(value, where: str, path=None) -> tuple[tuple[str, float], ...]:
    """A run configuration's ``time_offsets = { "/imu" = 0.03 }`` table, checked."""
    if value is None:
        return ()
    if not isinstance(value, Mapping):
        raise ConfigError(f'{where} {value!r}: a table of topic = seconds, e.g. {{ "/imu" = 0.03 }}', path=path)
    return tuple(
        (str(k), number(v, f"{where}.{k}", low=-MAX_OFFSET_S, high=MAX_OFFSET_S, path=path)) for k, v in value.items()
    )


def topic_of(spec: str) -> str:
    """The topic an offset applies to: a TF chain ``/tf:PARENT.CHILD`` shifts its whole TF topic."""
    return spec.partition(":")[0] if ":" in spec else spec


def shifted(series: S, seconds: float) -> S:
    """``series`` with every time moved by ``-seconds`` (zero header stamps stay zero: no stamp)."""
    if not seconds or len(series) == 0:
        return series
    d = round(seconds * 1e9)
    header = np.where(series.header_ns != 0, series.header_ns - d, 0)
    return dataclasses.replace(series, header_ns=header, log_ns=series.log_ns - d, t_ns=series.t_ns - d)
