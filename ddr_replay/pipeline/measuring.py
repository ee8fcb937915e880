"""metrics and table: the steady-state errors and the paper's Table I."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.pipeline.controlling import NO_REFERENCE, resimulate_opened

if TYPE_CHECKING:
    from ddr_replay.metrics.estimation import AssociationName, EstimationAlignment
    from ddr_replay.pipeline.trials import CachedLog

NO_TRUTH = (
    "estimation errors: no ground-truth topic; name a pose topic to compare against with --truth TOPIC "
    "(motion capture, AMCL, a map-based localizer)"
)


def _trajectory(track):
    from ddr_replay.metrics.estimation import Trajectory
    from ddr_replay.pipeline.tracks import PoseTrack

    if not isinstance(track, PoseTrack):
        raise UsageError(f"{track.topic} has no poses to compare")
    v = omega = None
    if track.twist_variance is not None and len(track):
        # A twist whose covariance says "not measured" (REP 105's huge variances) is not compared.
        big = lambda k: float(np.median(track.twist_variance[:, k])) >= 1e3  # noqa: E731
        v, omega = (None if big(0) else track.v), (None if big(1) else track.omega)
    return Trajectory(track.t_ns, track.x, track.y, track.yaw, v, omega, track.z)


def metrics(
    path: str | Path,
    *,
    state: str = "fused",
    steady_from: float | None = None,
    steady_to: float | None = None,
    laps: float | None = None,
    auto_window: bool = False,
    velocity_error: str = "inner",
    association: str = "interpolate",
    tolerance_s: float = 0.02,
    alignment: str = "none",
    max_gap_s: float | None = None,
    truth: str | None = None,
    preset: str | None = None,
    config: str | Path | None = None,
    overrides: dict | None = None,
    reference: str | None = None,
    ekf_config: str | Path | None = None,
    ekf_preset: str | None = None,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
) -> dict:
    """Table I's steady-state errors of one run (and estimation errors when it has ground truth).

    What cannot be computed is listed in ``skipped`` with the reason and the option that enables it:
    the tracking metrics without a reference (the log's scenario or ``reference``; none is guessed) or
    with an empty steady-state window (a short log), the estimation errors without ground truth."""
    skipped: list[str] = []
    with open_log(Path(path), options) as log:
        role_map, states, ekf_run, res = resimulate_opened(
            log,
            roles=roles,
            static_tfs=static_tfs,
            scan_odom=scan_odom,
            state=state,
            ekf_config=ekf_config,
            ekf_preset=ekf_preset,
            preset=preset,
            config=config,
            overrides=overrides,
            reference=reference,
            required=False,
        )
        if res is None:
            skipped.append(f"tracking metrics: {NO_REFERENCE}")
            out: dict = {"log": str(log.path), "state": states.source}
        else:
            out = tracking_or_skipped(
                res,
                skipped,
                steady_from=steady_from,
                steady_to=steady_to,
                laps=laps,
                auto_window=auto_window,
                velocity_error=velocity_error,
            )
        est = estimation_of(
            log,
            role_map,
            ekf_run,
            truth=truth,
            association=association,
            tolerance_s=tolerance_s,
            alignment=alignment,
            max_gap_s=max_gap_s,
        )
    if est is not None:
        out["estimation"] = est
    else:
        skipped.append(NO_TRUTH)
    if ekf_run is not None:  # what the fused state is made of: a sensor skipped, lidar odometry derived
        out["notes"] = [*(f"EKF: {n}" for n in getattr(ekf_run, "notes", ())), *out.get("notes", [])]
        flattened = getattr(ekf_run, "flattened", None)
        out["warnings"] = [f"EKF: {flattened}"] if flattened else []  # the numbers are of a flattened path
    out["skipped"] = skipped
    return out


def tracking_or_skipped(res, skipped: list[str], **options) -> dict:
    """``tracking_of``; where the steady-state window is empty (a log shorter than it), what describes
    the re-simulation without the metrics, and the reason appended to ``skipped``."""
    from ddr_replay.metrics.windows import EmptyWindowError

    try:
        return tracking_of(res, **options)
    except EmptyWindowError as err:
        skipped.append(f"tracking metrics: {err.message}")
    p = res.summary["parameters"]
    out = {
        "log": res.summary["log"],
        "state": res.states.source,
        "controller": {k: p[k] for k in ("preset", "eta_v", "eta_omega", "conversion")},
        "reference": p["reference"],
    }
    if "reference_fit" in res.summary:
        out["reference_fit"] = res.summary["reference_fit"]
    out["notes"] = res.summary["notes"]
    return out


def tracking_of(
    res,
    *,
    steady_from: float | None = None,
    steady_to: float | None = None,
    laps: float | None = None,
    auto_window: bool = False,
    velocity_error: str = "inner",
) -> dict:
    """The tracking metrics of a re-simulation (``ControlResult``) over its steady-state window."""
    from ddr_replay.metrics.tracking import ROWS, tracking_errors, tracking_metrics
    from ddr_replay.metrics.windows import steady_state_window

    if velocity_error not in ("inner", "feedforward"):
        raise UsageError(f"`velocity_error` {velocity_error!r}: choose inner or feedforward")
    tr = res.trace
    pose, ref = tr.state[:, :3], tr.reference[:, :3]
    # inner: v - v_c, the inner loop's error (the paper's E_v, E_omega); else against the feed-forward v_d, omega_d
    vel = tr.v_tilde if velocity_error == "inner" else tr.state[:, 3:5] - tr.reference[:, 3:5]
    omega = res.summary["parameters"]["reference"].get("omega")
    err = tracking_errors(pose, ref, vel)
    window = steady_state_window(
        tr.t_s,
        omega=omega,
        start_s=steady_from,
        end_s=steady_to,
        laps=laps,
        auto_error=np.hypot(err["E_x"], err["E_y"]),
        rule="auto" if auto_window else None,
    )
    stats = tracking_metrics(tr.t_s, pose, ref, vel, window)
    out: dict = {"log": res.summary["log"], "state": res.states.source}
    out.update({name: stats[name].rmse for name in ROWS})
    for name in ("along_track", "cross_track", "heading"):
        out[name] = stats[name].rmse
    out["stats"] = {name: st.to_json() for name, st in stats.items()}
    out["window"] = window.to_json()
    out["velocity_error"] = "v - v_c (inner loop)" if velocity_error == "inner" else "v - v_d (feed-forward)"
    out["controller"] = {k: res.summary["parameters"][k] for k in ("preset", "eta_v", "eta_omega", "conversion")}
    out["reference"] = res.summary["parameters"]["reference"]
    if "reference_fit" in res.summary:
        out["reference_fit"] = res.summary["reference_fit"]
    out["notes"] = res.summary["notes"]
    return out


def estimation_of(
    log: Log | CachedLog,
    role_map,
    ekf_run,
    *,
    truth: str | None = None,
    association: str = "interpolate",
    tolerance_s: float = 0.02,
    alignment: str = "none",
    max_gap_s: float | None = None,
    tracks=None,
) -> dict | None:
    """Every odometry source and the EKF against ground truth (the ground_truth role, or the pose
    topic ``truth``); None when the log has no such topic."""
    from ddr_replay.metrics.estimation import Trajectory, estimation_errors
    from ddr_replay.pipeline.tracks import Tracks, source_track

    gt_topic = truth or role_map.get("ground_truth")
    if gt_topic is None:
        return None
    tracks = tracks or Tracks(log, [])
    gt_track = tracks.get(gt_topic)
    if gt_track is None:
        raise UsageError(f"{gt_topic} is {log.msgtype(gt_topic)}: no poses to compare")
    gt = _trajectory(gt_track)
    sources = {}
    for role in ("wheel_odom", "lidar_odom", "visual_odom"):
        found = source_track(role, role_map, tracks, ekf_run)  # (lidar odometry derived from scans too)
        if found is not None and found[0] != gt_topic:
            sources[role] = (found[0], _trajectory(found[1]))
    if ekf_run is not None:
        s = ekf_run.states()
        sources["fused"] = ("EKF", Trajectory(s.t_ns, s.x, s.y, s.theta, s.v, s.omega, s.z))
    return {
        "ground_truth": gt_topic,
        "association": association,
        "alignment": alignment,
        "sources": {
            name: {
                "topic": topic,
                **estimation_errors(
                    traj,
                    gt,
                    association=cast("AssociationName", association),  # checked by estimation_errors
                    tolerance_s=tolerance_s,
                    alignment=cast("EstimationAlignment", alignment),  # checked by estimation_errors
                    max_gap_s=max_gap_s,
                ),
            }
            for name, (topic, traj) in sources.items()
        },
    }


def table(
    baseline: Sequence[str | Path], candidate: Sequence[str | Path], *, labels=("FBL", "Intelligent"), **metric_options
) -> dict:
    """Table I from runs of each side (each run's own metrics; several runs give mean and spread)."""
    from ddr_replay.metrics.table import build_table

    base = [metrics(p, **metric_options) for p in baseline]
    cand = [metrics(p, **metric_options) for p in candidate]
    for run in base + cand:
        if "E_x" not in run:
            reason = next(s for s in run["skipped"] if s.startswith("tracking metrics"))
            raise UsageError(f"{run['log']}: no Table I row: {reason}")
    out = build_table(base, cand, labels=labels)
    out["baseline_logs"] = [str(p) for p in baseline]
    out["candidate_logs"] = [str(p) for p in candidate]
    return out
