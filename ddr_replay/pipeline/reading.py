"""info and export: what a log holds, one topic as a table."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay.errors import TopicError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.outputs import atomic_path, output_file
from ddr_replay.pipeline.common import log_roles

EXPORT_FORMATS = ("csv", "parquet", "tum")


def info(
    path: str | Path,
    options: ReadOptions | None = None,
    *,
    profile: str | None = "create3",
    roles: dict[str, str] | None = None,
) -> dict:
    """What a log holds, as the JSON object ``ddr-replay info --json`` prints."""
    with open_log(path, options) as log:
        topics = log.topics()
        role_map = log_roles(log, profile=profile, roles=roles)
        result: dict = {
            "path": str(log.path),
            "format": log.format,
            "storage": log.storage,
            "files": [str(f) for f in log.files],
            "start_ns": log.start_ns,
            "end_ns": log.end_ns,
            "duration_s": round(log.duration_s, 9),
            "message_count": sum(t.count for t in topics.values()),
            "topics": [
                {
                    "name": t.name,
                    "type": t.msgtype,
                    "count": t.count,
                    "rate_hz": None if t.rate_hz is None else round(t.rate_hz, 3),
                    "decodable": t.decodable,
                    "problem": t.problem,
                    "definition": t.definition_source,
                }
                for t in topics.values()
            ],
            "roles": role_map.to_json(),
            "role_sources": dict(role_map.how),
            "problems": list(log.problems),
        }
        if log.salvage_notes:
            result["salvage"] = log.salvage_notes
        scenario = log.scenario
        if scenario is not None:
            result["scenario"] = scenario
        result["problems"] = list(log.problems)  # reading the scenario may add one
        return result


def info_many(paths: Sequence[str | Path], options: ReadOptions | None = None, **kwargs) -> list[dict]:
    return [info(p, options, **kwargs) for p in paths]


def export(
    path: str | Path,
    topic: str,
    out: str | Path,
    *,
    fmt: str | None = None,
    time: str = "header",
    force: bool = False,
    options: ReadOptions | None = None,
) -> dict:
    """Write one topic as a table (CSV, Parquet) or as a TUM trajectory; returns a summary."""
    out = Path(out)
    fmt = (fmt or _format_from_suffix(out)).lower()
    if fmt not in EXPORT_FORMATS:
        raise UsageError(f"--format {fmt!r}: choose one of {', '.join(EXPORT_FORMATS)}")
    log_path = Path(path)
    with output_file(out, inputs=[log_path], force=force, command="export"):
        return _export(log_path, topic, out, fmt, time, options)


def _export(log_path: Path, topic: str, out: Path, fmt: str, time: str, options: ReadOptions | None) -> dict:
    from ddr_replay.pipeline.evaluating import parse_tf_source

    tf = parse_tf_source(topic)
    if tf is not None:
        return _export_tf(log_path, tf, out, fmt, time, options)
    with open_log(log_path, options) as log:
        series = log.read(topic, time=time)
    if fmt == "tum":
        position = getattr(series, "position", None)
        orientation = getattr(series, "orientation", None)
        if position is None or orientation is None:
            raise TopicError(
                f"topic {topic} is {series.msgtype}; TUM needs poses (Odometry, PoseStamped, "
                "PoseWithCovarianceStamped)",
                path=log_path,
            )
        with atomic_path(out) as tmp:
            _write_tum(tmp, series.t_ns, position, orientation)
        return {"out": str(out), "format": fmt, "rows": len(series), "time_source": series.time_source}
    frame = series.to_dataframe()
    with atomic_path(out) as tmp:
        if fmt == "csv":
            frame.to_csv(tmp, index=False)
        else:
            frame.to_parquet(tmp, index=False)
    return {"out": str(out), "format": fmt, "rows": len(series), "columns": list(frame.columns),
            "time_source": series.time_source}


def _export_tf(log_path: Path, tf: tuple[str, str, str], out: Path, fmt: str, time: str,
               options: ReadOptions | None) -> dict:
    """A TF chain ``TOPIC:PARENT.CHILD`` as a trajectory: the child's pose in the parent frame at the
    stamps of the chain's densest dynamic transform."""
    from ddr_replay.pipeline.evaluating import tf_chain

    topic, parent, child = tf
    with open_log(log_path, options) as log:
        t_ns, trans, rot = tf_chain(log, topic, parent, child, time=time)
    with atomic_path(out) as tmp:
        if fmt == "tum":
            _write_tum(tmp, t_ns, trans, rot)
        else:
            import pandas as pd

            frame = pd.DataFrame({"t_ns": t_ns, "frame_id": parent, "child_frame_id": child,
                                  **{k: v for k, v in zip(("x", "y", "z"), trans.T, strict=True)},
                                  **{k: v for k, v in zip(("qx", "qy", "qz", "qw"), rot.T, strict=True)}})
            (frame.to_csv if fmt == "csv" else frame.to_parquet)(tmp, index=False)
    return {"out": str(out), "format": fmt, "rows": int(t_ns.size), "time_source": time,
            "columns": ["t_ns", "frame_id", "child_frame_id", "x", "y", "z", "qx", "qy", "qz", "qw"]}


def _format_from_suffix(out: Path) -> str:
    suffix = out.suffix.lower().lstrip(".")
    if suffix in EXPORT_FORMATS:
        return suffix
    if suffix in ("txt", "tum"):
        return "tum"
    return "csv"


def _write_tum(path: Path, t_ns: np.ndarray, position: np.ndarray, orientation: np.ndarray) -> None:
    """TUM RGB-D format: ``timestamp tx ty tz qx qy qz qw``, timestamp in seconds (evo reads it)."""
    from ddr_replay.logs.trajectory_files import write_tum

    write_tum(path, t_ns, position, orientation)
