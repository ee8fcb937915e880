"""sensor_msgs/LaserScan topics as ``ScanSamples``.

``Log.read`` gives a LaserScan topic as ``GenericSamples`` (its ``ranges`` an ``(n, k)`` array, or an
object column of per-scan arrays when the beam count changes); this turns that into the typed record.
Kept beside the reader rather than in ``extract.EXTRACTORS`` because the typed extractors there take
one fixed shape per topic, and a scan topic may change its beam count.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import TopicError

LASER_SCAN = "sensor_msgs/msg/LaserScan"
_SCALARS = ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time", "range_min", "range_max")


def scan_topics(types: Mapping[str, str]) -> list[str]:
    """The LaserScan topics of a log (name -> type), ``/scan`` first, then by name."""
    names = [t for t, m in types.items() if m == LASER_SCAN]
    return sorted(names, key=lambda t: (t != "/scan", not t.endswith("/scan"), t))


def _matrix(column: np.ndarray | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(values (n, k) float32 NaN-padded, count per row) of a fixed or ragged array column."""
    if column is None:
        return np.full((n, 0), np.nan, np.float32), np.zeros(n, np.int64)
    if column.dtype != object:
        values = np.asarray(column, np.float32).reshape(n, -1)
        return values, np.full(n, values.shape[1], np.int64)
    rows = [np.zeros(0, np.float32) if v is None else np.asarray(v, np.float32).reshape(-1) for v in column]
    counts = np.fromiter((r.size for r in rows), np.int64, n)
    out = np.full((n, int(counts.max()) if n else 0), np.nan, np.float32)
    for i, r in enumerate(rows):
        out[i, : r.size] = r
    return out, counts


def to_scan_samples(series: rec.GenericSamples) -> rec.ScanSamples:
    """The typed record of a LaserScan topic read as ``GenericSamples``."""
    if series.msgtype != LASER_SCAN:
        raise TopicError(f"topic {series.topic} is {series.msgtype}, not {LASER_SCAN}")
    n = len(series)
    f = series.fields
    missing = [k for k in (*_SCALARS, "ranges") if k not in f and n]
    if missing:
        raise TopicError(f"topic {series.topic}: LaserScan fields {', '.join(missing)} missing")
    scalars = {k: np.asarray(f[k], float).reshape(n) if n else np.zeros(0) for k in _SCALARS}
    ranges, beams = _matrix(f.get("ranges"), n)
    intensities, _counts = _matrix(f.get("intensities"), n)
    if intensities.shape != ranges.shape:  # no intensities (or fewer): NaN
        padded = np.full(ranges.shape, np.nan, np.float32)
        k = min(intensities.shape[1], ranges.shape[1])
        padded[:, :k] = intensities[:, :k]
        intensities = padded
    return rec.ScanSamples(
        topic=series.topic,
        msgtype=series.msgtype,
        time_source=series.time_source,
        t_ns=series.t_ns,
        header_ns=series.header_ns,
        log_ns=series.log_ns,
        frame_id=series.frame_id,
        angle_min=scalars["angle_min"],
        angle_max=scalars["angle_max"],
        angle_increment=scalars["angle_increment"],
        time_increment=scalars["time_increment"],
        scan_time=scalars["scan_time"],
        range_min=scalars["range_min"],
        range_max=scalars["range_max"],
        beams=beams,
        ranges=ranges,
        intensities=intensities,
    )


def read_scans(log, topic: str, *, time: str = "header") -> rec.ScanSamples:
    """The LaserScan ``topic`` of ``log`` as ``ScanSamples`` (ordered by ``time``)."""
    series = log.read(topic, time=time)
    if isinstance(series, rec.ScanSamples):
        return series
    return to_scan_samples(series)
