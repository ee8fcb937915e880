"""ape and rpe: trajectory errors between two pose sources of a log, or two trajectory files.

A pose source is a topic that carries poses (nav_msgs/Odometry, geometry_msgs PoseStamped,
PoseWithCovarianceStamped, TransformStamped), a TF chain ``/tf:PARENT.CHILD`` (dynamic and static
transforms composed through intermediate frames), or ``EKF``: the fused estimate replayed here,
at the rows the live node would have published on /odometry/filtered.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import TopicError, TransformError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.metrics.evaluation import Evaluation, Settings, evaluate_ape, evaluate_rpe
from ddr_replay.metrics.trajectory import PoseTrajectory
from ddr_replay.pipeline.common import log_roles

EKF_SOURCE = "EKF"
POSE_TYPES = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
)
_TRANSFORM_FIELDS = (
    "transform.translation.x",
    "transform.translation.y",
    "transform.translation.z",
    "transform.rotation.x",
    "transform.rotation.y",
    "transform.rotation.z",
    "transform.rotation.w",
)


def parse_tf_source(spec: str) -> tuple[str, str, str] | None:
    """``/tf:PARENT.CHILD`` -> (topic, parent, child); None for anything that is not a TF source."""
    topic, sep, frames = spec.partition(":")
    if not sep:
        return None
    parent, dot, child = frames.partition(".")
    if not dot or not parent or not child or not topic:
        raise UsageError(f"{spec!r}: a TF source is TOPIC:PARENT.CHILD, e.g. /tf:odom.base_link")
    return topic, parent, child


def tf_chain(
    log: Log, topic: str, parent: str, child: str, *, time: str = "header"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps ns, translations, quaternions) of ``child`` in ``parent`` from the TF topic ``topic``
    and every static TF topic of the log."""
    from ddr_replay.logs.tf import TransformBuffer

    if log.msgtype(topic) != "tf2_msgs/msg/TFMessage":
        raise TopicError(
            f"{topic}:{parent}.{child}: {topic} is {log.msgtype(topic)}, not tf2_msgs/msg/TFMessage", path=log.path
        )
    tf = cast(rec.TransformSamples, log.read(topic, time=time))  # a TFMessage topic (checked above)
    static = log.transforms(time=time, static_only=True)
    if static is not None and static.topic != topic:
        tf = rec.TransformSamples.concat([tf, static])
    try:
        return TransformBuffer(tf).trajectory(parent, child)
    except TransformError as err:  # named with the source asked for and the log it was asked of
        raise TransformError(f"{topic}:{parent}.{child}: {err.message}", path=log.path) from None


def _tf_trajectory(log: Log, spec: str, topic: str, parent: str, child: str, time: str) -> PoseTrajectory:
    t_ns, trans, rot = tf_chain(log, topic, parent, child, time=time)
    return PoseTrajectory.of(spec, rec.stamps_s(t_ns), trans, rot)


def _topic_trajectory(log: Log, topic: str, time: str) -> PoseTrajectory:
    series = log.read(topic, time=time)
    if isinstance(series, rec.OdometrySamples | rec.PoseSamples):
        return PoseTrajectory.of(topic, rec.stamps_s(series.t_ns), series.position, series.orientation)
    if isinstance(series, rec.GenericSamples) and all(f in series.fields for f in _TRANSFORM_FIELDS):
        v = np.column_stack([np.asarray(series.fields[f], float) for f in _TRANSFORM_FIELDS])
        return PoseTrajectory.of(topic, rec.stamps_s(series.t_ns), v[:, :3], v[:, 3:])
    raise TopicError(
        f"{topic} is {series.msgtype}; a pose source is one of {', '.join(POSE_TYPES)}, "
        "a TF chain /tf:PARENT.CHILD, or EKF",
        path=log.path,
    )


def _ekf_trajectory(
    log: Log, *, ekf_config, ekf_preset, roles, time: str, static_tfs=(), scan_odom: bool = True
) -> PoseTrajectory:
    from ddr_replay import geometry
    from ddr_replay.pipeline.fusion import fuse
    from ddr_replay.scenario.loader import chosen_ekf_config

    cfg = chosen_ekf_config(ekf_config, ekf_preset)
    roles_ = log_roles(log, roles=roles)
    run, _scan = fuse(log, cfg, roles_, static_tfs=static_tfs, scan_odom=scan_odom, time_source=time)
    tr = run.trace()
    rows = np.flatnonzero(tr.published)
    x = tr.state[rows]
    return PoseTrajectory.of(
        f"EKF ({cfg.source})", rec.stamps_s(tr.t_ns[rows]), x[:, 0:3], geometry.from_rpy(x[:, 3], x[:, 4], x[:, 5])
    )


def pose_source(
    log: Log,
    spec: str,
    *,
    time: str = "header",
    ekf_config=None,
    ekf_preset: str | None = None,
    roles: dict[str, str] | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
) -> PoseTrajectory:
    """The trajectory of one pose source of ``log`` (a topic, ``/tf:PARENT.CHILD`` or ``EKF``; for the
    EKF, ``static_tfs``: transforms the log lacks, ``scan_odom``: lidar odometry from the scans where
    the log has none, as ``ekf`` and ``run``)."""
    if spec == EKF_SOURCE:
        ekf = {"ekf_config": ekf_config, "ekf_preset": ekf_preset, "roles": roles, "static_tfs": static_tfs}
        return _ekf_trajectory(log, time=time, scan_odom=scan_odom, **ekf)
    tf = parse_tf_source(spec)
    if tf is not None:
        return _tf_trajectory(log, spec, *tf, time=time)
    return _topic_trajectory(log, spec, time)


def trajectory_file(path: str | Path) -> PoseTrajectory:
    from ddr_replay.logs.trajectory_files import read_trajectory_file

    return PoseTrajectory.of(str(path), *read_trajectory_file(path))


def load_pair(
    inputs: Sequence[str | Path],
    *,
    time: str = "header",
    ekf_config=None,
    ekf_preset: str | None = None,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
) -> tuple[PoseTrajectory, PoseTrajectory]:
    """(reference, estimate) from ``LOG REF EST`` or ``REF_FILE EST_FILE``."""
    if len(inputs) == 3:
        ekf = {
            "ekf_config": ekf_config,
            "ekf_preset": ekf_preset,
            "roles": roles,
            "static_tfs": static_tfs,
            "scan_odom": scan_odom,
        }
        with open_log(Path(inputs[0]), options) as log:
            topics = [str(t) for t in inputs[1:] if str(t) != EKF_SOURCE and parse_tf_source(str(t)) is None]
            if all(t in log.topic_names for t in topics):
                log.prefetch(topics)  # both topics in one pass over the storage (an MCAP chunk holds both)
            ref = pose_source(log, str(inputs[1]), time=time, **ekf)
            est = pose_source(log, str(inputs[2]), time=time, **ekf)
        return ref, est
    if len(inputs) == 2:
        first = Path(inputs[0])
        if first.is_dir() or first.suffix.lower() in (".mcap", ".db3", ".bag", ".yaml"):
            raise UsageError(f"{first} is a log: give LOG REF EST (two pose sources of it), or REF_FILE EST_FILE")
        return trajectory_file(inputs[0]), trajectory_file(inputs[1])
    raise UsageError(
        f"give LOG REF EST (two pose sources of one log) or REF_FILE EST_FILE; got {len(inputs)} argument(s)"
    )


def evaluate(metric: str, inputs: Sequence[str | Path], settings: Settings, **load) -> tuple[Evaluation, dict]:
    """(evaluation, its JSON object) of ``ape`` or ``rpe``."""
    ref, est = load_pair(inputs, **load)
    ev = (evaluate_ape if metric == "ape" else evaluate_rpe)(ref, est, settings)
    out = ev.to_json()
    out["ref"] = {"name": ref.name, "poses": len(ref), "dropped_non_finite": ref.dropped}
    out["est"] = {"name": est.name, "poses": len(est), "dropped_non_finite": est.dropped}
    if len(inputs) == 3:
        out["log"] = str(inputs[0])
    return ev, out


def write_outputs(
    ev: Evaluation,
    summary: dict,
    inputs: Sequence[str | Path],
    *,
    plot: Path | None = None,
    save_results: Path | None = None,
    force: bool = False,
    command: str = "ape",
) -> dict:
    """``--save-results DIR`` (``result.json``, ``errors.parquet``: error, stamp, distance of each value)
    and ``--plot FILE``; returns the paths written."""
    from ddr_replay import jsonio
    from ddr_replay.outputs import atomic_path, output_dir, output_file, write_parquet

    sources = [Path(inputs[0])] if len(inputs) == 3 else [Path(p) for p in inputs]
    files: dict[str, str] = {}
    if plot is not None:
        from ddr_replay.viz.figures import write_error_figure

        with output_file(Path(plot), inputs=sources, force=force, command=command) as path:
            files["plot"] = write_error_figure(ev, path)
    if save_results is not None:
        with output_dir(
            Path(save_results), inputs=sources, force=force, command=command, targets=("result.json", "errors.parquet")
        ) as out:
            columns = {"error": ev.errors.errors, "t_s": ev.errors.t_s, "distance_m": ev.errors.distances}
            if ev.errors.pair_index is not None:
                columns["pose_i"], columns["pose_j"] = ev.errors.pair_index[:, 0], ev.errors.pair_index[:, 1]
            write_parquet(columns, out / "errors.parquet")
            files["errors"], files["result"] = str(out / "errors.parquet"), str(out / "result.json")
            with atomic_path(out / "result.json") as tmp:
                tmp.write_text(jsonio.dumps({**summary, "files": files}, indent=2))
    return files
