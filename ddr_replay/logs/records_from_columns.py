"""Typed records (``ddr_replay.records``) from the columns of decoded messages.

A type with an extractor becomes its record (Odometry -> OdometrySamples, ...); /tf and /tf_static
become TransformSamples, one row per transform; any other type becomes GenericSamples, its columns
as they decode. Every record starts on log time; the reader orders it afterwards.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ddr_replay import records as rec
from ddr_replay.logs.columns import Group, merge_groups
from ddr_replay.logs.extract import EXTRACTORS, TF_TYPE, header_fields, transform_rows

# The shape of each record field with no rows (an empty topic still gives a well-formed record).
_EMPTY_SHAPES = {
    "position": (0, 3),
    "orientation": (0, 4),
    "linear_velocity": (0, 3),
    "angular_velocity": (0, 3),
    "linear": (0, 3),
    "angular": (0, 3),
    "linear_acceleration": (0, 3),
    "pose_covariance": (0, 6, 6),
    "twist_covariance": (0, 6, 6),
    "covariance": (0, 6, 6),
    "orientation_covariance": (0, 3, 3),
    "angular_velocity_covariance": (0, 3, 3),
    "linear_acceleration_covariance": (0, 3, 3),
}


def record_from_columns(
    topic: str, msgtype: str, log_ns: np.ndarray, groups: list[Group], n: int
) -> tuple[rec.TimeSeries, bool]:
    """The record of ``n`` messages of ``topic`` (their decoded ``groups`` and log times), and whether
    its type has a header stamp to order by."""
    if msgtype == TF_TYPE:
        return _transforms(topic, log_ns, groups), True
    entry = EXTRACTORS.get(msgtype)
    # Types without a record may change shape from message to message (point clouds): ragged columns.
    cols = (merge_groups(groups, n, ragged=entry is None) if n else None) or {}
    fields: dict[str, Any]
    if entry is None:
        cls: type[rec.TimeSeries] = rec.GenericSamples
        has_header = "header.stamp.sec" in cols
        fields = {"fields": {k: v for k, v in cols.items() if not k.startswith("header.")} if has_header else cols}
    else:
        cls, has_header, extract = entry
        fields = extract(cols, n) if n else _empty_fields(cls)
    header_ns, frame_id = header_fields(cols, n, has_header)
    series = cls(
        topic=topic,
        msgtype=msgtype,
        time_source="log",
        t_ns=log_ns,
        header_ns=header_ns,
        log_ns=log_ns,
        frame_id=frame_id,
        **fields,
    )
    return series, has_header


def _transforms(topic: str, log_ns: np.ndarray, groups: list[Group]) -> rec.TransformSamples:
    position, c = transform_rows(groups)
    row_log_ns = log_ns[position] if position.size else np.zeros(0, np.int64)
    return rec.TransformSamples(
        topic=topic,
        msgtype=TF_TYPE,
        time_source="log",
        t_ns=row_log_ns,
        header_ns=c["stamp"],
        log_ns=row_log_ns,
        frame_id=c["parent"],
        child_frame_id=c["child"],
        translation=c["t"],
        rotation=c["q"],
        is_static=np.full(position.size, topic.rstrip("/").endswith("tf_static")),
    )


def _empty_fields(cls: type[rec.TimeSeries]) -> dict[str, np.ndarray]:
    base = {f.name for f in dataclasses.fields(rec.TimeSeries)}
    return {
        f.name: np.zeros(_EMPTY_SHAPES.get(f.name, (0,)), dtype=object if f.name.endswith("frame_id") else float)
        for f in dataclasses.fields(cls)
        if f.name not in base
    }


def concat_transforms(parts: list[rec.TransformSamples]) -> rec.TransformSamples:
    """Several transform topics (/tf and /tf_static, namespaced ones) as one record ordered by time."""
    if len(parts) == 1:
        return parts[0]
    cat = {
        k: np.concatenate([getattr(p, k) for p in parts])
        for k in ("t_ns", "header_ns", "log_ns", "frame_id", "child_frame_id", "translation", "rotation", "is_static")
    }
    order = np.argsort(cat["t_ns"], kind="stable")
    sources = {p.time_source for p in parts}
    return rec.TransformSamples(
        topic=",".join(p.topic for p in parts),
        msgtype=TF_TYPE,
        time_source=sources.pop() if len(sources) == 1 else "mixed",
        **{k: v[order] for k, v in cat.items()},
    )
