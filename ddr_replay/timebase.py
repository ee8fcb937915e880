"""Which clock orders the samples, and moving topics onto one clock.

Header stamps come from the clock of whoever stamped the message: wall time, simulation time (Gazebo
logs stamp in sim time while rosbag2 logs wall time), or a robot's boot time. Log time is always the
recorder's wall clock. Fusing topics needs one clock: ``to_common_clock`` finds the clock most topics
stamp in and moves the others onto it through their log times (quirk 7).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import TypeVar

import numpy as np

from ddr_replay import records as rec

log = logging.getLogger("ddr_replay")

S = TypeVar("S", bound=rec.TimeSeries)

DOMAIN_TOLERANCE_NS = 1_000_000_000  # stamps further than this from log time are another clock


def domain_note(offset_ns: int) -> str | None:
    """A note for a header stamp ``offset_ns`` away from log time, or None when it is the same clock."""
    if abs(offset_ns) <= DOMAIN_TOLERANCE_NS:
        return None
    side = "behind" if offset_ns < 0 else "ahead of"
    return f"header stamps run {abs(offset_ns) / 1e9:.1f} s {side} log time (another clock: sim or boot time)"


def order_by(series: S, time: str, *, has_header: bool, where: Path | None = None) -> S:
    """``series`` sorted by header stamp (``time="header"``) or log time, with the fallbacks applied."""
    use_header = time == "header" and has_header and len(series) > 0
    if use_header and np.any(series.header_ns == 0):
        zero = int(np.count_nonzero(series.header_ns == 0))
        static = isinstance(series, rec.TransformSamples) and bool(series.is_static.all())
        if not static:  # static transforms hold at all times: their stamp does not matter
            log.warning(
                "%s: %s: %d of %d header stamps are zero; ordered by log time", where, series.topic, zero, len(series)
            )
        use_header = False
    if use_header and len(series) >= 3 and np.all(series.header_ns == series.header_ns[0]):
        # a stamp set once and never again (a driver's bug): no order and no time between messages
        static = isinstance(series, rec.TransformSamples) and bool(series.is_static.all())
        if not static and np.any(series.log_ns != series.log_ns[0]):
            log.warning(
                "%s: %s: its header stamps are all equal (%d ns); ordered by log time",
                where,
                series.topic,
                int(series.header_ns[0]),
            )
            use_header = False
    if use_header:
        t, source = series.header_ns, "header"
    else:
        t, source = series.log_ns, "log"
    moved = dataclasses.replace(series, t_ns=t.copy(), time_source=source)
    if t.size and np.any(t[1:] < t[:-1]):
        return moved.select(np.argsort(t, kind="stable"))
    return moved


def offset_ns(series: rec.TimeSeries) -> int | None:
    """Median of header stamp minus log time, for a header-ordered series."""
    if series.time_source != "header" or len(series) == 0:
        return None
    return median_ns(series.header_ns - series.log_ns)


def median_ns(values: np.ndarray | list[int]) -> int:
    """Lower median in integer arithmetic (float64 cannot hold epoch nanoseconds exactly)."""
    ordered = np.sort(np.asarray(values, dtype=np.int64))
    return int(ordered[(ordered.size - 1) // 2])


def to_common_clock(series: dict[str, rec.TimeSeries], *, where: Path | None = None) -> dict[str, rec.TimeSeries]:
    offsets = {name: off for name, s in series.items() if (off := offset_ns(s)) is not None}
    if not offsets:
        return series
    # The clock most topics stamp in; ties go to the one closest to log time.
    clusters: list[list[str]] = []
    for name in sorted(offsets, key=lambda n: offsets[n]):
        if clusters and abs(offsets[name] - offsets[clusters[-1][0]]) <= DOMAIN_TOLERANCE_NS:
            clusters[-1].append(name)
        else:
            clusters.append([name])
    main = max(clusters, key=lambda c: (len(c), -min(abs(offsets[n]) for n in c)))
    reference = median_ns([offsets[n] for n in main])
    reference_is_log = abs(reference) <= DOMAIN_TOLERANCE_NS
    out = {}
    for name, s in series.items():
        if name in main or (reference_is_log and s.time_source == "log"):
            out[name] = s
            continue
        if s.time_source == "header":
            log.warning(
                "%s: %s stamps in another clock than %s; moved onto theirs through log time",
                where,
                name,
                ", ".join(main),
            )
        t = s.log_ns + reference
        moved = dataclasses.replace(s, t_ns=t, time_source="log+offset")
        out[name] = moved.select(np.argsort(t, kind="stable")) if np.any(t[1:] < t[:-1]) else moved
    return out
