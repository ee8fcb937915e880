"""ekf: the EKF replay, its files and the log with /odometry/filtered; the state streams other commands judge."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.estimation.replay import Engine
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.outputs import atomic_path, check_log_target, output_dir, replace_with, write_parquet
from ddr_replay.pipeline.common import log_roles, parse_static_tf
from ddr_replay.pipeline.csv_text import write_csv
from ddr_replay.records import TimeSource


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
    scan_odom: bool = True,
) -> dict:
    """Re-run the EKF on a log; write the fused trajectory and statistics; return the summary. ``scan_odom``:
    derive the lidar odometry from a LaserScan topic when the log has none (``pipeline.scanning``)."""
    import contextlib

    from ddr_replay import jsonio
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
        raise UsageError("`write_log` needs `out_dir` DIR for the new log")
    writing = (
        output_dir(out, inputs=[log_path], force=force, command="ekf", markers=("summary.json",))
        if out is not None
        else contextlib.nullcontext()
    )
    with writing, open_log(log_path, options) as log:
        if write_log and out is not None:  # (out is given with write_log: checked above)
            check_log_target(_filtered_target(log, out), force)
        run, scan_info = fuse(
            log,
            cfg,
            log_roles(log, roles=roles),
            static_tfs=tfs,
            scan_odom=scan_odom,
            engine=engine,
            faults=fault_list,
            time_source=time,
        )
        summary: dict[str, Any] = {
            "log": str(log.path),
            "config": cfg.source,
            "engine": engine,
            "emulate_timer": cfg.emulate_timer,
            "final": run.final(log.quick_summary()[1]),
            "sensors": run.sensor_stats(),
            "measurements": run.n_measurements,
            "events": len(run.schedule),
            "published": run.n_published(),
            "elapsed_s": round(run.elapsed_s, 4),
            "faults": [f.text for f in fault_list],
            "notes": list(run.notes),
            "warnings": [run.flattened] if run.flattened else [],
        }
        if scan_info:
            summary["scan_odom"] = scan_info
        salvaged = options is not None and options.salvage
        if salvaged:  # read with --salvage: what it recovered, so that the outputs say the log was damaged
            summary["salvaged"] = log.salvage_notes
            summary["notes"] += [f"salvaged (read with --salvage): {note}" for note in log.salvage_notes]
        if out is not None:
            trace = run.trace()  # (only for the files: the summary needs none of it)
            columns = trace.columns()  # (no pandas: its import is 0.2-0.5 s; run writes fused.parquet so too)
            write_parquet(columns, out / "fused.parquet")
            with atomic_path(out / "fused.csv") as tmp:
                write_csv(columns, tmp)  # the text pandas' to_csv wrote
            with atomic_path(out / "config.json") as tmp:
                written = run.config.to_json()
                if salvaged:
                    written = {**written, "salvage": True}  # the read options a repeat needs
                tmp.write_text(jsonio.dumps(written, indent=2))
            summary["outputs"] = {
                "fused_parquet": str(out / "fused.parquet"),
                "fused_csv": str(out / "fused.csv"),
                "config": str(out / "config.json"),
            }
            if write_log:
                summary["outputs"]["log"] = _write_filtered_log(log, run, trace, out)
            with atomic_path(out / "summary.json") as tmp:
                tmp.write_text(jsonio.dumps(summary, indent=2))
            summary["outputs"]["summary"] = str(out / "summary.json")
    return summary


def _filtered_target(log: Log, out: Path) -> Path:
    return out / f"{log.path.name.removesuffix('.bag').removesuffix('.mcap')}_filtered"


def _write_filtered_log(log: Log, run, trace, out: Path) -> str:
    """The input's topics plus /odometry/filtered, as robot_localization publishes it."""
    import shutil
    import tempfile

    from ddr_replay import geometry
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.typesys import writer_typestore
    from ddr_replay.logs.writer import copy_with_topics

    target = _filtered_target(log, out)
    f = MessageFactory(writer_typestore())
    rows = np.flatnonzero(trace.published)
    messages = []
    for k, i in enumerate(rows):
        x = trace.state[i]
        stamp = int(trace.t_ns[i])
        q = geometry.from_rpy(x[3], x[4], x[5])
        msg = f.odometry(
            stamp,
            frame_id=trace.world_frame,
            child_frame_id=trace.child_frame,
            position=x[0:3],
            orientation=q,
            linear=x[6:9],
            angular=x[9:12],
            pose_covariance=trace.pose_covariance[k].reshape(-1),
            twist_covariance=trace.twist_covariance[k].reshape(-1),
        )
        messages.append((stamp - run.arrival_offset_ns, msg))
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=out))
    try:
        copy_with_topics(log, tmp / "log", {"/odometry/filtered": ("nav_msgs/msg/Odometry", messages)})
        replace_with(tmp / "log", target, tmp)  # an earlier run's log (check_log_target: a log only)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return str(target)


def fuse(
    log: Log,
    cfg,
    role_map,
    *,
    static_tfs: Sequence = (),
    scan_odom: bool = True,
    engine: str = "fast",
    faults: Sequence = (),
    time_source: str = "header",
):
    """The whole-log EKF replay of an opened log as every command runs it (ekf, metrics, control,
    view, ape's EKF source; run's windowed pass aside): lidar odometry derived from a LaserScan topic
    where the configuration fuses one and the log has none (``scan_odom``), the user's static
    transforms (``static_tfs``: parsed, or "PARENT CHILD X Y Z ROLL PITCH YAW"). Returns the run
    (its notes say what was derived) and the scan summary or None."""
    from ddr_replay.pipeline.estimating import run_ekf
    from ddr_replay.pipeline.scanning import lidar_from_scans

    tfs = [parse_static_tf(t) if isinstance(t, str) else t for t in static_tfs]
    roles, derived, scan_info = lidar_from_scans(
        log, cfg, role_map, enabled=scan_odom, static_tfs=tfs, time_source=time_source
    )
    run = run_ekf(
        log,
        cfg,
        engine=cast(Engine, engine),  # checked by run_ekf
        roles=roles,
        static_tfs=tfs,
        faults=faults,
        time_source=cast(TimeSource, time_source),  # checked by the log's read
        extra_series=derived,
    )
    if scan_info:
        run.notes.append(scan_info["note"])
    return run, scan_info


STATE_SOURCES = ("fused", "wheel_odom", "ground_truth")


def state_stream(
    log: Log,
    source: str,
    *,
    ekf_config=None,
    ekf_preset: str | None = None,
    roles=None,
    static_tfs: Sequence = (),
    scan_odom: bool = True,
):
    """The planar state the controller sees: the EKF's fused estimate (re-run here, as ``fuse``), a
    role's topic, or any Odometry / pose topic. Pose-only topics get velocities by finite differences."""
    from ddr_replay import records as rec
    from ddr_replay.scenario.loader import chosen_ekf_config

    if source == "fused":
        roles = roles if roles is not None else log_roles(log)
        cfg = chosen_ekf_config(ekf_config, ekf_preset)
        run, _scan = fuse(log, cfg, roles, static_tfs=static_tfs, scan_odom=scan_odom)
        return run.states(), run
    topic = roles.get(source) if source in STATE_SOURCES else source
    if topic is None:
        raise UsageError(f"`state` {source}: the log has no {source} topic (set it with `roles` {source}=TOPIC)")
    series = log.read(topic)
    if not isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        raise UsageError(f"`state` {source}: {topic} is {series.msgtype}; give an Odometry or pose topic")
    theta = series.yaw_rad  # (computed from the quaternions at each access: once here)
    # a pose without a rotation (an all-zero quaternion: yaw NaN) is no state to control from
    keep = np.isfinite(theta) & np.all(np.isfinite(series.position[:, :2]), axis=1)
    if not keep.any():
        raise UsageError(f"`state` {source}: {topic} has no finite poses (all-zero quaternions?)")
    if not keep.all():
        rows = np.flatnonzero(keep)
        series, theta = series.select(rows), theta[rows]
    if isinstance(series, rec.OdometrySamples):
        return rec.StateSamples(
            source=topic,
            t_ns=series.t_ns,
            x=series.position[:, 0],
            y=series.position[:, 1],
            theta=theta,
            v=series.linear_velocity[:, 0],
            omega=series.angular_velocity[:, 2],
        ), None
    t = (series.t_ns - series.t_ns[0]) / 1e9  # a pose topic: velocities by finite differences
    yaw = np.unwrap(theta)
    vx = np.gradient(series.position[:, 0], t)
    vy = np.gradient(series.position[:, 1], t)
    return rec.StateSamples(
        source=f"{topic} (velocities by differences)",
        t_ns=series.t_ns,
        x=series.position[:, 0],
        y=series.position[:, 1],
        theta=theta,
        v=np.cos(yaw) * vx + np.sin(yaw) * vy,
        omega=np.gradient(yaw, t),
    ), None
