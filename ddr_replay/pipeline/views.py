"""view and figures: the Rerun recording and the static figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay.errors import DdrReplayError, UsageError
from ddr_replay.geometry import wrap_angle
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.outputs import atomic_path, output_dir, output_file
from ddr_replay.pipeline.common import log_roles, parse_static_tf
from ddr_replay.pipeline.controlling import resimulate_log
from ddr_replay.pipeline.fusion import state_stream


def scene(
    path: str | Path,
    *,
    ekf_config=None,
    ekf_preset: str | None = None,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
    name: str | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
):
    """Everything a view of one log shows: odometry paths, the EKF replay (paper preset unless told),
    the controller re-simulation where the reference is known, sensor series and dropouts."""
    from ddr_replay.scenario.loader import load_ekf_config

    log_path = Path(path)
    if ekf_config is not None:
        load_ekf_config(ekf_config)  # a configuration the user named is checked, not noted away below
    tfs = [parse_static_tf(t) for t in static_tfs]  # likewise the transforms
    with open_log(log_path, options) as log:
        role_map = log_roles(log, roles=roles)
        ekf_run = control = None
        note = None
        if role_map.get("wheel_odom") is not None or role_map.get("imu") is not None:
            try:
                states, ekf_run = state_stream(
                    log,
                    "fused",
                    ekf_config=ekf_config,
                    ekf_preset=ekf_preset,
                    roles=role_map,
                    static_tfs=tfs,
                    scan_odom=scan_odom,
                )
                if log.scenario:
                    control = resimulate_log(log, role_map, states, ekf_run, required=False)
            except DdrReplayError as err:
                note = f"not run: {err.message}"
        sc = scene_of(log, role_map, ekf_run, control, name=name)
        if note:
            sc.labels["ekf"] = note
        return sc


def scene_of(log: Log, role_map, ekf_run, control, *, name: str | None = None, tracks=None):
    """The scene of an opened log from what was computed on it (EKF run, re-simulation; either None).
    ``tracks``: the sensor tracks a windowed run gathered (else they are read from the log)."""
    from ddr_replay.estimation.state import STATE_NAMES
    from ddr_replay.pipeline.tracks import CommandTrack, ImuTrack, PoseTrack, Tracks, source_track
    from ddr_replay.viz.scene import Path2D, Scene, Series, gaps

    tracks = tracks or Tracks(log, [])
    sc = Scene(
        name=name or log.path.name.removesuffix(".mcap"),
        start_ns=int(log.quick_summary()[1] or 0),
        labels=dict(role_map.topics),
    )
    if log.scenario and log.scenario.get("controller"):
        sc.labels["controller"] = str(log.scenario["controller"])
    for role in ("ground_truth", "wheel_odom", "lidar_odom", "visual_odom"):
        found = source_track(role, role_map, tracks, ekf_run)  # (lidar odometry derived from scans too)
        if found is None:
            continue
        topic, track = found
        sc.labels.setdefault(role, topic)
        if isinstance(track, PoseTrack):
            sc.paths[role] = Path2D(track.t_ns, track.x, track.y, track.z, track.yaw)
            period = float(np.median(np.diff(track.log_ns))) / 1e9 if len(track) > 2 else 0.0
            if period > 0:
                sc.dropouts[topic] = gaps(track.log_ns, period)
    imu_topic = role_map.get("imu")
    if imu_topic is not None:
        imu = tracks.get(imu_topic)
        if isinstance(imu, ImuTrack):
            sc.series["imu/angular_velocity"] = Series(imu.t_ns, imu.angular_velocity, ("x", "y", "z"))
            sc.series["imu/linear_acceleration"] = Series(imu.t_ns, imu.linear_acceleration, ("x", "y", "z"))
    cmd_topic = role_map.get("cmd_vel")
    cmd = tracks.get(cmd_topic) if cmd_topic is not None else None
    if isinstance(cmd, CommandTrack):
        sc.series["commands/cmd_vel"] = Series(cmd.t_ns, np.column_stack([cmd.v, cmd.omega]), ("v", "omega"))
    if ekf_run is not None:
        st = ekf_run.states()
        pub = ekf_run.published_rows()  # the path as /odometry/filtered shows it: at the node's rate
        sc.paths["fused"] = Path2D(st.t_ns[pub], st.x[pub], st.y[pub], st.z[pub], st.theta[pub])
        t_pub, xy, cov = ekf_run.covariance_xy()
        keep = np.arange(0, t_pub.size, max(1, t_pub.size // 600))  # covariance ellipses: a few hundred are plenty
        sc.covariance = (t_pub[keep], xy[keep], cov[keep])
        t_rej, labels = ekf_run.rejected()
        if t_rej.size:
            rx, ry = np.interp(t_rej, st.t_ns, st.x), np.interp(t_rej, st.t_ns, st.y)
            sc.rejected = [
                (int(t), float(a), float(b), label) for t, a, b, label in zip(t_rej, rx, ry, labels, strict=True)
            ]
        for label, (t, measured, innovation, nis) in ekf_run.residuals().items():
            if innovation.shape[1]:
                sc.series[f"innovation/{label}"] = Series(
                    t, innovation, tuple(STATE_NAMES[k] for k in np.flatnonzero(measured))
                )
            sc.series[f"nis/{label}"] = Series(t, nis)
    if control is not None:
        ct = control.trace
        sc.controller_start_ns = int(ct.t_ns[0] - ct.t_s[0] * 1e9)
        sc.reference = Path2D(ct.t_ns, ct.reference[:, 0], ct.reference[:, 1])
        sc.series["errors/pose"] = Series(ct.t_ns, ct.reference[:, :3] - ct.state[:, :3], ("x", "y", "theta"))
        sc.series["errors/pose"].values[:, 2] = wrap_angle(sc.series["errors/pose"].values[:, 2])
        sc.series["errors/velocity"] = Series(ct.t_ns, ct.v_tilde, ("v", "omega"))
        sc.series["velocity/v"] = Series(
            ct.t_ns,
            np.column_stack([ct.state[:, 3], ct.v_c[:, 0], ct.cmd[:, 0], ct.logged_cmd[:, 0]]),
            ("measured", "reference", "command", "logged"),
        )
        sc.series["yaw_rate/omega"] = Series(
            ct.t_ns,
            np.column_stack([ct.state[:, 4], ct.v_c[:, 1], ct.cmd[:, 1], ct.logged_cmd[:, 1]]),
            ("measured", "reference", "command", "logged"),
        )
        sc.series["rbf/d_hat"] = Series(ct.t_ns, ct.d_hat, ("v", "omega"))
        sc.series["rbf/w_v"] = Series(ct.t_ns, ct.w_v, tuple(f"w{i}" for i in range(ct.w_v.shape[1])))
        sc.series["rbf/w_omega"] = Series(ct.t_ns, ct.w_omega, tuple(f"w{i}" for i in range(ct.w_omega.shape[1])))
    return sc


def view(path: str | Path, *, save: str | Path | None = None, force: bool = False, **scene_options) -> dict:
    """Write the Rerun recording of a log (or find a run folder's replay.rrd)."""
    import tempfile

    from ddr_replay.viz.recording import write_recording

    source = Path(path)
    if source.is_dir() and (source / "replay.rrd").is_file():
        existing = source / "replay.rrd"
        if save is None:
            return {"path": str(existing), "entities": None, "existing": True}
        import shutil

        with output_file(Path(save), inputs=[source], force=force, command="view") as out, atomic_path(out) as tmp:
            shutil.copyfile(existing, tmp)
        return {"path": str(out), "entities": None, "existing": True}
    if save is None:
        out = Path(tempfile.mkdtemp(prefix="ddr-replay-view-")) / f"{source.name}.rrd"
        return write_recording(scene(source, **scene_options), out)
    out = Path(save)
    if out.suffix != ".rrd":
        raise UsageError(f"`save` {out}: give a .rrd file name")
    with output_file(out, inputs=[source], force=force, command="view"):
        return write_recording(scene(source, **scene_options), out)


def figures(
    paths: Sequence[str | Path], out_dir: str | Path, *, fmt: str = "png", force: bool = False, **scene_options
) -> list[str]:
    """The paper's figures of one run, or of two runs side by side (FBL, intelligent)."""
    from ddr_replay.viz.figures import FORMATS, write_figures

    if fmt not in FORMATS:
        raise UsageError(f"`fmt` {fmt!r}: choose png or pdf")
    if not 1 <= len(paths) <= 2:
        raise UsageError(f"{len(paths)} logs: give one, or two to show side by side")
    out = Path(out_dir)
    targets = (f"trajectory.{fmt}", f"velocity_errors.{fmt}")  # other files in the folder are no concern
    with output_dir(out, inputs=paths, force=force, command="figures", targets=targets):
        scenes = []
        for p in paths:
            sc = scene(p, **scene_options)
            if "controller" in sc.labels:
                sc.name = f"{sc.name} ({sc.labels['controller']})"
            scenes.append(sc)
        return write_figures(scenes, out, fmt)
