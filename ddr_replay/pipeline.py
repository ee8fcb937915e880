"""One library function per command. The CLI parses, calls one of these, and renders the result;
a notebook or script calls them directly."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay.errors import TopicError, UsageError
from ddr_replay.logs import ReadOptions, detect_roles, open_log
from ddr_replay.logs.log import Log
from ddr_replay.outputs import atomic_path, check_output

EXPORT_FORMATS = ("csv", "parquet", "tum")


def log_roles(log: Log, *, profile: str | None = "create3", roles: dict[str, str] | None = None):
    """Roles over the decodable topics of ``log``."""
    types = {name: t.msgtype for name, t in log.topics().items() if t.decodable}
    return detect_roles(types, profile=profile, overrides=roles)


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
    check_output(out, inputs=[log_path], force=force)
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


def _format_from_suffix(out: Path) -> str:
    suffix = out.suffix.lower().lstrip(".")
    if suffix in EXPORT_FORMATS:
        return suffix
    if suffix in ("txt", "tum"):
        return "tum"
    return "csv"


def _write_tum(path: Path, t_ns: np.ndarray, position: np.ndarray, orientation: np.ndarray) -> None:
    """TUM RGB-D format: ``timestamp tx ty tz qx qy qz qw``, timestamp in seconds (evo reads it)."""
    sec = t_ns // 1_000_000_000
    nsec = t_ns % 1_000_000_000
    with path.open("w", encoding="ascii") as f:
        for s, ns, p, q in zip(sec.tolist(), nsec.tolist(), position.tolist(), orientation.tolist(), strict=True):
            f.write(f"{s}.{ns:09d} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n")


def parse_static_tf(text: str) -> tuple[str, str, np.ndarray, np.ndarray]:
    """``"PARENT CHILD X Y Z ROLL PITCH YAW"`` (metres, radians), as tf2's static_transform_publisher."""
    from ddr_replay import geometry

    parts = text.split()
    if len(parts) != 8:
        raise UsageError(f"--static-tf {text!r}: write \"PARENT CHILD X Y Z ROLL PITCH YAW\" (metres, radians)")
    try:
        x, y, z, roll, pitch, yaw = (float(v) for v in parts[2:])
    except ValueError:
        raise UsageError(f"--static-tf {text!r}: X Y Z ROLL PITCH YAW must be numbers") from None
    return parts[0], parts[1], np.array([x, y, z]), geometry.from_rpy(roll, pitch, yaw)


def ekf(
    path: str | Path,
    *,
    config: str | Path | None = None,
    preset: str | None = None,
    node: str | None = None,
    out_dir: str | Path | None = None,
    write_log: bool = False,
    engine: str = "fast",
    timer: bool | None = None,
    static_tfs: Sequence[str] = (),
    faults: Sequence[str] = (),
    roles: dict[str, str] | None = None,
    time: str = "header",
    force: bool = False,
    options: ReadOptions | None = None,
) -> dict:
    """Re-run the EKF on a log; write the fused trajectory and statistics; return the summary."""
    import dataclasses
    import json

    from ddr_replay.estimation import run_ekf
    from ddr_replay.estimation.faults import parse_fault
    from ddr_replay.scenario.loader import load_ekf_config

    cfg = load_ekf_config(config, preset=preset, node=node)
    if timer is not None:
        cfg = dataclasses.replace(cfg, emulate_timer=timer)
    tfs = [parse_static_tf(t) for t in static_tfs]
    fault_list = [parse_fault(f) for f in faults]
    log_path = Path(path)
    out = Path(out_dir) if out_dir is not None else None
    if write_log and out is None:
        raise UsageError("--write-log needs -o DIR for the new log")
    if out is not None:
        _check_out_dir(out, log_path, force)
    with open_log(log_path, options) as log:
        role_map = log_roles(log, roles=roles)
        run = run_ekf(log, cfg, engine=engine, roles=role_map, static_tfs=tfs, faults=fault_list, time_source=time)
        trace = run.trace()
        summary = {
            "log": str(log.path),
            "config": cfg.source,
            "engine": engine,
            "emulate_timer": cfg.emulate_timer,
            "final": run.final(),
            "sensors": run.sensor_stats(),
            "measurements": len(run.measurements),
            "events": len(run.schedule),
            "published": int(trace.published.sum()),
            "elapsed_s": round(run.elapsed_s, 4),
            "faults": [f.text for f in fault_list],
            "notes": run.notes,
        }
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            frame = trace.to_dataframe()
            with atomic_path(out / "fused.parquet") as tmp:
                frame.to_parquet(tmp, index=False)
            with atomic_path(out / "fused.csv") as tmp:
                frame.to_csv(tmp, index=False)
            with atomic_path(out / "config.json") as tmp:
                tmp.write_text(json.dumps(run.config.to_json(), indent=2))
            summary["outputs"] = {"fused_parquet": str(out / "fused.parquet"), "fused_csv": str(out / "fused.csv"),
                                  "config": str(out / "config.json")}
            if write_log:
                summary["outputs"]["log"] = _write_filtered_log(log, run, trace, out)
            with atomic_path(out / "summary.json") as tmp:
                tmp.write_text(json.dumps(summary, indent=2))
            summary["outputs"]["summary"] = str(out / "summary.json")
    return summary


def _check_out_dir(out: Path, log_path: Path, force: bool) -> None:
    from ddr_replay.errors import OutputError

    resolved = out.resolve()
    src = log_path.resolve()
    if resolved == src or (src.is_dir() and src in resolved.parents):
        raise OutputError("output folder would be inside the input log; choose another", path=out)
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", path=out)
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputError("output folder is not empty; pass --force to overwrite its files", path=out)


def _write_filtered_log(log: Log, run, trace, out: Path) -> str:
    """The input's topics plus /odometry/filtered, as robot_localization publishes it."""
    import shutil
    import tempfile

    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.typesys import writer_typestore
    from ddr_replay import geometry
    from ddr_replay.logs.writer import copy_with_topics

    target = out / f"{log.path.name.removesuffix('.bag').removesuffix('.mcap')}_filtered"
    if target.exists():
        shutil.rmtree(target)
    f = MessageFactory(writer_typestore())
    rows = np.flatnonzero(trace.published)
    messages = []
    for k, i in enumerate(rows):
        x = trace.state[i]
        stamp = int(trace.t_ns[i])
        q = geometry.from_rpy(x[3], x[4], x[5])
        msg = f.odometry(
            stamp, frame_id=trace.world_frame, child_frame_id=trace.child_frame,
            position=x[0:3], orientation=q, linear=x[6:9], angular=x[9:12],
            pose_covariance=trace.pose_covariance[k].reshape(-1), twist_covariance=trace.twist_covariance[k].reshape(-1),
        )
        messages.append((stamp - run.arrival_offset_ns, msg))
    tmp = Path(tempfile.mkdtemp(prefix=".filtered-", dir=out))
    try:
        copy_with_topics(log, tmp / "log", {"/odometry/filtered": ("nav_msgs/msg/Odometry", messages)})
        (tmp / "log").rename(target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return str(target)


def info_many(paths: Sequence[str | Path], options: ReadOptions | None = None, **kwargs) -> list[dict]:
    return [info(p, options, **kwargs) for p in paths]
