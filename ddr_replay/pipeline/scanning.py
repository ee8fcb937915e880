"""scan-odom: lidar odometry from a log's LaserScan topic; and the same, in memory, for ekf and run."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay.errors import TopicError, TransformError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.outputs import atomic_path, output_file, write_parquet
from ddr_replay.pipeline.common import parse_static_tf
from ddr_replay.pipeline.csv_text import write_csv

SCAN_ODOM_FORMATS = ("tum", "csv", "parquet")
SCAN_ODOM_TOPIC = "/odom_scan"
MAX_FAILED_FRACTION = 0.1  # ekf / run fuse derived lidar odometry only if at most this share of its scans failed
MAX_COVARIANCE_SCALE = (
    3.0  # ... and only if its poses scatter at most this much more (variance) than their covariance says
)


def laser_mount(
    log: Log, frame: str, base_frame: str, static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = ()
) -> tuple[np.ndarray, np.ndarray] | None:
    """(translation, quaternion) of base <- laser from the log's static TF (and ``--static-tf``), the
    dynamic /tf only if the static tree does not connect them; None when the scans are in the base frame."""
    from ddr_replay.logs import TransformBuffer

    frame, base_frame = frame.lstrip("/"), base_frame.lstrip("/")
    if not frame or frame == base_frame:
        return None

    def with_user(buffer: TransformBuffer) -> TransformBuffer:
        for parent, child, t, q in static_tfs:
            buffer.set_static(parent, child, t, q)
        return buffer

    static = with_user(TransformBuffer(log.transforms(time="log", static_only=True)))
    try:
        t, q = static.lookup(base_frame, frame)
    except TransformError:
        try:
            t, q = with_user(TransformBuffer(log.transforms(time="log"))).lookup(base_frame, frame)
        except TransformError as err:
            raise TransformError(
                f"the scans are in {frame}, and the log has no transform to {base_frame} ({err}); "
                f'give it with `static_tfs` "{base_frame} {frame} X Y Z ROLL PITCH YAW"'
            ) from None
    return np.asarray(t, float), np.asarray(q, float)


def pick_scan_topic(log: Log, scan: str | None) -> str:
    from ddr_replay.logs.scans import LASER_SCAN, scan_topics

    types = log.topic_types()
    if scan is not None:
        if scan not in types:
            raise TopicError(
                f"`scan` {scan}: the log has no such topic (LaserScan topics: "
                f"{', '.join(scan_topics(types)) or 'none'})",
                path=log.path,
            )
        if types[scan] != LASER_SCAN:
            raise TopicError(f"`scan` {scan}: it is {types[scan]}, not {LASER_SCAN}", path=log.path)
        return scan
    found = scan_topics(types)
    if not found:
        raise TopicError("the log has no sensor_msgs/msg/LaserScan topic", path=log.path)
    return found[0]


def derive(
    log: Log,
    scan: str | None = None,
    *,
    topic: str = SCAN_ODOM_TOPIC,
    base_frame: str = "base_link",
    world_frame: str = "odom",
    static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = (),
    time_source: str = "header",
    config=None,
):
    """(ScanOdometryResult, scan topic) of the log's LaserScan topic (``scan``, or the first found)."""
    from ddr_replay.logs.scans import read_scans
    from ddr_replay.scan_odometry import scan_odometry

    name = pick_scan_topic(log, scan)
    scans = read_scans(log, name, time=time_source)
    frames = [f for f in dict.fromkeys(scans.frame_id.tolist()) if f]
    mount = laser_mount(log, frames[0], base_frame, static_tfs) if frames else None
    result = scan_odometry(
        scans, mount=mount, config=config, topic=topic, world_frame=world_frame, base_frame=base_frame
    )
    return result, name


def scan_odom(
    path: str | Path,
    out: str | Path,
    *,
    scan: str | None = None,
    fmt: str | None = None,
    write_log: str | Path | None = None,
    topic: str = SCAN_ODOM_TOPIC,
    base_frame: str = "base_link",
    world_frame: str = "odom",
    static_tfs: Sequence[str] = (),
    time: str = "header",
    map_scans: int = 0,
    force: bool = False,
    options: ReadOptions | None = None,
) -> dict:
    """Lidar odometry of a log's scans to a trajectory file (TUM, CSV, Parquet), and optionally a copy
    of the log with it as ``topic``; returns the summary."""
    import contextlib

    start = _now()
    out = Path(out)
    fmt = (fmt or {".csv": "csv", ".parquet": "parquet"}.get(out.suffix.lower(), "tum")).lower()
    if fmt not in SCAN_ODOM_FORMATS:
        raise UsageError(f"`fmt` {fmt!r}: choose one of {', '.join(SCAN_ODOM_FORMATS)}")
    if not topic.startswith("/") or topic.strip() != topic or len(topic) < 2:
        raise UsageError(f"`topic` {topic!r}: a topic name starts with / (e.g. /odom_scan)")
    from ddr_replay.checks import option
    from ddr_replay.scan_odometry.odometry import MAX_MAP_SCANS

    map_scans = int(option(map_scans, "`map_scans`", low=0, high=MAX_MAP_SCANS, integer=True))
    tfs = [parse_static_tf(t) for t in static_tfs]
    log_path = Path(path)
    with contextlib.ExitStack() as stack:
        stack.enter_context(output_file(out, inputs=[log_path], force=force, command="scan-odom"))
        if write_log is not None:
            stack.enter_context(
                output_file(Path(write_log), inputs=[log_path], force=force, command="scan-odom", log_folder=True)
            )
        log = stack.enter_context(open_log(log_path, options))
        if write_log is not None and topic in log.topic_names:
            raise UsageError(f"`topic` {topic}: the log has that topic already; choose another name")
        from ddr_replay.scan_odometry import ScanOdometryConfig

        result, name = derive(
            log,
            scan,
            topic=topic,
            base_frame=base_frame,
            world_frame=world_frame,
            static_tfs=tfs,
            time_source=time,
            config=ScanOdometryConfig(map_scans=map_scans),
        )
        odo = result.odometry
        if fmt == "parquet":
            write_parquet(odo.columns(), out)  # (no pandas: its import is 0.2-0.5 s of a process)
        else:
            with atomic_path(out) as tmp:
                if fmt == "tum":
                    from ddr_replay.logs.trajectory_files import write_tum

                    write_tum(tmp, odo.t_ns, odo.position, odo.orientation)
                else:
                    write_csv(odo.columns(), tmp)  # the text pandas' to_csv wrote
        summary = {
            "log": str(log.path),
            "topic": name,
            **result.summary(),
            "registration_s": round(result.elapsed_s, 4),
            "outputs": {"trajectory": str(out), "format": fmt},
            "warnings": [],
        }
        why = untrusted(result)
        if why is not None:
            summary["warnings"].append(f"{why}: ekf and run would not fuse it; its poses and path length may be wrong")
        if write_log is not None:
            summary["outputs"]["log"] = _write_log(log, odo, Path(write_log), topic)
    summary["elapsed_s"] = round(_now() - start, 4)
    return summary


def _write_log(log: Log, odo, target: Path, topic: str) -> str:
    """The input's topics plus ``topic`` (nav_msgs/Odometry), received when their scans were."""
    import shutil
    import tempfile

    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.typesys import writer_typestore
    from ddr_replay.logs.writer import copy_with_topics
    from ddr_replay.outputs import replace_with

    f = MessageFactory(writer_typestore())
    messages = []
    for i in range(len(odo)):
        msg = f.odometry(
            int(odo.header_ns[i] or odo.t_ns[i]),
            frame_id=str(odo.frame_id[i]),
            child_frame_id=str(odo.child_frame_id[i]),
            position=odo.position[i],
            orientation=odo.orientation[i],
            linear=odo.linear_velocity[i],
            angular=odo.angular_velocity[i],
            pose_covariance=odo.pose_covariance[i].reshape(-1),
            twist_covariance=odo.twist_covariance[i].reshape(-1),
        )
        messages.append((int(odo.log_ns[i]), msg))
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        copy_with_topics(log, tmp / "log", {topic: ("nav_msgs/msg/Odometry", messages)})
        replace_with(tmp / "log", target, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return str(target)


def _now() -> float:
    return time.perf_counter()


def untrusted(result) -> str | None:
    """Why lidar odometry registered from scans is not to be trusted (ekf and run do not fuse it, and
    scan-odom warns), or None."""
    if len(result.odometry) < 2 or result.failed > MAX_FAILED_FRACTION * max(result.scans, 1):
        return f"{result.failed} of {result.scans} scans failed to register (more than {MAX_FAILED_FRACTION:.0%})"
    if result.covariance_scale > MAX_COVARIANCE_SCALE:
        # Scaled up, the covariance is honest for the poses, not for their differences (the twist the EKF
        # fuses): the scatter of a weakly constrained direction is correlated from scan to scan.
        return (
            f"its poses scatter {result.covariance_scale:.1f}x the variance their registration covariance "
            f"allows (more than {MAX_COVARIANCE_SCALE:g}x: a weakly constrained scene or unmodelled scan skew)"
        )
    return None


def lidar_from_scans(
    log: Log,
    cfg,
    role_map,
    *,
    enabled: bool = True,
    static_tfs: Sequence[tuple[str, str, np.ndarray, np.ndarray]] = (),
    time_source: str = "header",
):
    """For ekf and run: when the EKF configuration fuses the lidar_odom role, the log has no topic for
    it and has a LaserScan topic, the lidar odometry is derived from the scans. Returns (roles with
    lidar_odom pointing at the derived topic, {topic: OdometrySamples} for ``run_ekf(extra_series=)``,
    a summary or None). A failure (no laser mounting in the TF tree) becomes a note, not an error."""
    from ddr_replay.errors import DdrReplayError
    from ddr_replay.logs.roles import RoleMap
    from ddr_replay.logs.scans import scan_topics

    if not enabled or role_map.get("lidar_odom") is not None:
        return role_map, {}, None
    if not any(getattr(s, "topic", "") == "role:lidar_odom" for s in cfg.sensors):
        return role_map, {}, None
    scans = scan_topics(log.topic_types())
    if not scans:
        return role_map, {}, None
    topic = SCAN_ODOM_TOPIC
    while topic in log.topic_names:
        topic += "_derived"
    start = _now()
    try:
        result, name = derive(
            log,
            scans[0],
            topic=topic,
            base_frame=cfg.base_link_frame,
            world_frame=cfg.world,
            static_tfs=static_tfs,
            time_source=time_source,
        )
    except DdrReplayError as err:
        return (
            role_map,
            {},
            {
                "from": scans[0],
                "fused": False,
                "note": f"lidar odometry from {scans[0]} not derived: {err.message} (--no-scan-odom: don't try)",
            },
        )
    why = untrusted(result)
    if why is not None:
        return (
            role_map,
            {},
            {
                "from": name,
                "fused": False,
                **result.summary(),
                "note": f"lidar odometry derived from {name} NOT fused: {why}; "
                "`ddr-replay scan-odom` writes it for a look",
            },
        )
    roles = RoleMap({**role_map.topics, "lidar_odom": topic}, {**role_map.how, "lidar_odom": f"derived from {name}"})
    info = {
        "from": name,
        "topic": topic,
        "fused": True,
        **result.summary(),
        "elapsed_s": round(_now() - start, 4),
        "note": f"lidar odometry derived from the scans of {name} (scan-to-map registration: {result.matched} of "
        f"{result.scans} scans matched) and fused in the lidar_odom role as {topic}; --no-scan-odom turns it off",
    }
    return roles, {topic: result.odometry}, info
