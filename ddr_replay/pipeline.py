"""One library function per command. The CLI parses, calls one of these, and renders the result;
a notebook or script calls them directly."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ddr_replay.errors import ConfigError, DdrReplayError, TopicError, UsageError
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


# -- control -----------------------------------------------------------------------------------------
STATE_SOURCES = ("fused", "wheel_odom", "ground_truth")


def state_stream(log: Log, source: str, *, ekf_config=None, ekf_preset: str | None = None, roles=None):
    """The planar state the controller sees: the EKF's fused estimate (re-run here), a role's topic, or
    any Odometry / pose topic. Pose-only topics get velocities by finite differences."""
    from ddr_replay import records as rec
    from ddr_replay.estimation import run_ekf
    from ddr_replay.scenario.loader import load_ekf_config

    if source == "fused":
        cfg = load_ekf_config(ekf_config, preset=None if ekf_config else (ekf_preset or "paper"))
        run = run_ekf(log, cfg, roles=roles)
        trace = run.trace()
        x = trace.state
        return rec.StateSamples(source=f"fused ({cfg.source})", t_ns=trace.t_ns, x=x[:, 0], y=x[:, 1], theta=x[:, 5],
                                v=x[:, 6], omega=x[:, 11]), run
    topic = roles.get(source) if source in STATE_SOURCES else source
    if topic is None:
        raise UsageError(f"--state {source}: the log has no {source} topic (set it with --role {source}=TOPIC)")
    series = log.read(topic)
    if isinstance(series, rec.OdometrySamples):
        return rec.StateSamples(source=topic, t_ns=series.t_ns, x=series.position[:, 0], y=series.position[:, 1],
                                theta=series.yaw_rad, v=series.linear_velocity[:, 0],
                                omega=series.angular_velocity[:, 2]), None
    if isinstance(series, rec.PoseSamples):
        t = (series.t_ns - series.t_ns[0]) / 1e9
        yaw = np.unwrap(series.yaw_rad)
        vx = np.gradient(series.position[:, 0], t)
        vy = np.gradient(series.position[:, 1], t)
        return rec.StateSamples(source=f"{topic} (velocities by differences)", t_ns=series.t_ns,
                                x=series.position[:, 0], y=series.position[:, 1], theta=series.yaw_rad,
                                v=np.cos(yaw) * vx + np.sin(yaw) * vy, omega=np.gradient(yaw, t)), None
    raise UsageError(f"--state {source}: {topic} is {series.msgtype}; give an Odometry or pose topic")


def parse_reference(text: str):
    """``circle:cx,cy,r,omega[,phase]``, ``line:x0,y0,heading,speed``, ``figure8:cx,cy,a,omega``,
    ``file:PATH`` (CSV or TUM), ``topic:/name``, or ``fit`` (a circle fitted to the driven path)."""
    from ddr_replay.scenario.controller_config import ReferenceConfig

    kind, _, args = text.partition(":")
    try:
        values = [float(v) for v in args.split(",")] if kind in ("circle", "line", "figure8") else []
    except ValueError:
        raise UsageError(f"--reference {text!r}: the values must be numbers") from None
    if kind == "circle" and len(values) in (4, 5):
        return ReferenceConfig(kind="circle", cx=values[0], cy=values[1], r=values[2], omega=values[3],
                               phase=values[4] if len(values) == 5 else 0.0)
    if kind == "line" and len(values) == 4:
        return ReferenceConfig(kind="line", x0=values[0], y0=values[1], heading=values[2], speed=values[3])
    if kind == "figure8" and len(values) == 4:
        return ReferenceConfig(kind="figure8", cx=values[0], cy=values[1], a=values[2], omega=values[3])
    if kind == "file" and args:
        return ReferenceConfig(kind="path", path=args)
    if kind == "topic" and args:
        return ReferenceConfig(kind="path", path=f"topic:{args}")
    if text == "fit":
        return "fit"
    raise UsageError(f"--reference {text!r}: write circle:cx,cy,r,omega, line:x0,y0,heading,speed, "
                     "figure8:cx,cy,a,omega, file:PATH, topic:/name or fit")


def controller_config(scenario: dict | None, *, preset: str | None = None, config: str | Path | None = None,
                      overrides: dict | None = None):
    """Preset (given, else the log's scenario's, else create3), then the scenario's controller values,
    then a config file's [controller] table, then command-line overrides."""
    from ddr_replay.scenario.controller_config import PRESETS, controller_preset, with_overrides
    from ddr_replay.scenario.yaml_io import load_yaml

    scenario = scenario or {}
    name = preset or (scenario.get("preset") if scenario.get("preset") in PRESETS else "create3")
    cfg = controller_preset(name)
    from_scenario: dict = {}
    if scenario.get("controller") in ("fbl", "intelligent"):
        from_scenario["eta"] = 0.0 if scenario["controller"] == "fbl" else scenario.get("eta", cfg.eta_v)
    for key in ("eta_v", "eta_omega", "lambda_v", "lambda_omega", "k1", "k2", "k3", "conversion", "rbf_input",
                "vr_dot", "rate_hz", "d", "max_speed"):
        if key in scenario.get("controller_params", {}):
            from_scenario[key] = scenario["controller_params"][key]
    ref = scenario.get("reference")
    if isinstance(ref, dict):
        from_scenario["reference"] = {k: v for k, v in ref.items() if k in ("kind", "cx", "cy", "r", "omega", "phase", "t0_ns")}
    cfg = with_overrides(cfg, from_scenario, where="the log's scenario")
    if config is not None:
        path = Path(config)
        if not path.is_file():
            raise ConfigError("no such file", path=path)
        text = path.read_text(encoding="utf-8")
        if path.suffix.lower() == ".toml":
            import tomllib

            doc = tomllib.loads(text)
        else:
            doc = load_yaml(text)
        table = doc.get("controller") if isinstance(doc, dict) else None
        if not isinstance(table, dict):
            raise ConfigError("expected a [controller] table", path=path)
        if "preset" in table:
            cfg = controller_preset(str(table.pop("preset")))
        cfg = with_overrides(cfg, table, where=str(path))
    return with_overrides(cfg, overrides or {}, where="--set")


def parse_sets(items: Sequence[str]) -> dict:
    """``["k1=0.6", "conversion=integrate"]`` -> dict with numbers converted."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--set {item!r}: write KEY=VALUE, e.g. --set k1=0.6")
        value = value.strip()
        try:
            parsed: object = float(value)
        except ValueError:
            parsed = [float(v) for v in value.split(",")] if "," in value else value
        out[key.strip()] = parsed
    return out


@dataclasses.dataclass
class ControlResult:
    summary: dict  # what ``ddr-replay control --json`` prints
    trace: object  # records.ControlTrace, one row per tick
    states: object  # records.StateSamples the controller stepped over
    ekf: object | None  # estimation.EkfRun when the state is the fused estimate
    reference: object  # the reference trajectory (``at(t)``)
    roles: object  # logs.RoleMap of the log


def control(path: str | Path, **kwargs) -> dict:
    """Re-simulate the controller open-loop over a logged run; compare with the logged commands.
    Returns the summary (what ``--json`` prints); ``control_trace`` returns everything."""
    return control_trace(path, **kwargs).summary


def control_trace(
    path: str | Path,
    *,
    preset: str | None = None,
    config: str | Path | None = None,
    overrides: dict | None = None,
    state: str = "fused",
    rate: float | None = None,
    reference: str | None = None,
    etas: Sequence[float] | None = None,
    ekf_config: str | Path | None = None,
    ekf_preset: str | None = None,
    out_dir: str | Path | None = None,
    force: bool = False,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
):
    import dataclasses
    import json

    from ddr_replay.control import fit_circle, make_reference
    from ddr_replay.control.resim import command_error, one_step_tracking_error, resimulate
    from ddr_replay.scenario.controller_config import ReferenceConfig

    log_path = Path(path)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        _check_out_dir(out, log_path, force)
    notes: list[str] = []
    with open_log(log_path, options) as log:
        scenario = log.scenario
        role_map = log_roles(log, roles=roles)
        cfg = controller_config(scenario, preset=preset, config=config, overrides=overrides)
        states, ekf_run = state_stream(log, state, ekf_config=ekf_config, ekf_preset=ekf_preset, roles=role_map)
        cmd_topic = role_map.get("cmd_vel")
        logged = None
        if cmd_topic is not None:
            cmd = log.read(cmd_topic, time="log")
            logged = (cmd.t_ns, np.column_stack([cmd.linear[:, 0], cmd.angular[:, 2]]))
        ref_cfg = parse_reference(reference) if reference else cfg.reference
        if ref_cfg == "fit" or (reference is None and not scenario and config is None):
            fitted = fit_circle((states.t_ns - states.t_ns[0]) / 1e9, states.x, states.y)
            ref_cfg = ReferenceConfig(kind="circle", cx=fitted.cx, cy=fitted.cy, r=fitted.r, omega=fitted.omega,
                                      phase=fitted.phase, t0_ns=int(states.t_ns[0]))
            notes.append(f"reference: a circle fitted to the {states.source} path (centre ({fitted.cx:.3f}, "
                         f"{fitted.cy:.3f}), r {fitted.r:.3f} m, omega {fitted.omega:.3f} rad/s); set it with --reference")
        t0 = ref_cfg.t0_ns
        if t0 is None:
            t0 = int((scenario or {}).get("controller_start_ns") or (logged[0][0] if logged and logged[0].size else states.t_ns[0]))
        cfg = dataclasses.replace(cfg, reference=dataclasses.replace(ref_cfg, t0_ns=t0))
        ref = make_reference(cfg.reference, log=log, t0_ns=t0)
        if rate is None and logged is not None and logged[0].size:
            ticks = logged[0]
            tick_rule = f"the log times of {cmd_topic}"
        else:
            period = 1e9 / (rate or cfg.rate_hz)
            ticks = np.arange(t0, states.t_ns[-1] + 1, period).astype(np.int64)
            tick_rule = f"{rate or cfg.rate_hz:g} Hz from the controller start"
        trace = resimulate(states, ticks, cfg, ref, t0, logged_cmd=logged)
        summary = {
            "log": str(log.path),
            "ticks": len(trace),
            "tick_rule": tick_rule,
            "state": states.source,
            "cmd_error": command_error(trace),
            "one_step_tracking_error_m": one_step_tracking_error(trace, ref),
            "final_weights": {"v": trace.w_v[-1].tolist(), "omega": trace.w_omega[-1].tolist()},
            "parameters": cfg.to_json(),
            "notes": notes,
        }
        if etas:
            sweep = []
            for eta in etas:
                c = dataclasses.replace(cfg, eta_v=float(eta), eta_omega=float(eta))
                tr = resimulate(states, ticks, c, ref, t0, logged_cmd=logged)
                sweep.append({"eta": float(eta), "cmd_error": command_error(tr),
                              "one_step_tracking_error_m": one_step_tracking_error(tr, ref),
                              "v_tilde_rms": [float(np.sqrt(np.mean(tr.v_tilde[:, i] ** 2))) for i in range(2)]})
            summary["sweep"] = sweep
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            frame = trace.to_dataframe()
            with atomic_path(out / "control.parquet") as tmp:
                frame.to_parquet(tmp, index=False)
            with atomic_path(out / "control.csv") as tmp:
                frame.to_csv(tmp, index=False)
            with atomic_path(out / "summary.json") as tmp:
                tmp.write_text(json.dumps(summary, indent=2))
            summary["outputs"] = {"control_parquet": str(out / "control.parquet"), "control_csv": str(out / "control.csv"),
                                  "summary": str(out / "summary.json")}
    return ControlResult(summary, trace, states, ekf_run, ref, role_map)


# -- metrics -----------------------------------------------------------------------------------------
def _trajectory(series):
    from ddr_replay import records as rec
    from ddr_replay.metrics.estimation import Trajectory

    if isinstance(series, rec.OdometrySamples):
        # A twist whose covariance says "not measured" (REP 105's huge variances) is not compared.
        big = lambda k: len(series) and float(np.median(series.twist_covariance[:, k, k])) >= 1e3  # noqa: E731
        return Trajectory(series.t_ns, series.position[:, 0], series.position[:, 1], series.yaw_rad,
                          None if big(0) else series.linear_velocity[:, 0], None if big(5) else series.angular_velocity[:, 2])
    if isinstance(series, rec.PoseSamples):
        return Trajectory(series.t_ns, series.position[:, 0], series.position[:, 1], series.yaw_rad)
    raise UsageError(f"{series.topic} is {series.msgtype}: no poses to compare")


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
    preset: str | None = None,
    config: str | Path | None = None,
    overrides: dict | None = None,
    reference: str | None = None,
    ekf_config: str | Path | None = None,
    ekf_preset: str | None = None,
    roles: dict[str, str] | None = None,
    options: ReadOptions | None = None,
) -> dict:
    """Table I's steady-state errors of one run (and estimation errors when it has ground truth)."""
    from ddr_replay.metrics.estimation import Trajectory, estimation_errors
    from ddr_replay.metrics.tracking import ROWS, tracking_errors, tracking_metrics
    from ddr_replay.metrics.windows import steady_state_window

    if velocity_error not in ("inner", "feedforward"):
        raise UsageError(f"--velocity-error {velocity_error!r}: choose inner or feedforward")
    res = control_trace(path, preset=preset, config=config, overrides=overrides, state=state, reference=reference,
                        ekf_config=ekf_config, ekf_preset=ekf_preset, roles=roles, options=options)
    tr = res.trace
    pose, ref = tr.state[:, :3], tr.reference[:, :3]
    if velocity_error == "inner":
        vel = tr.v_tilde  # v - v_c: the inner loop's error (the paper's E_v, E_omega)
    else:
        vel = tr.state[:, 3:5] - tr.reference[:, 3:5]  # against the feed-forward v_d, omega_d
    omega = res.summary["parameters"]["reference"].get("omega")
    err = tracking_errors(pose, ref, vel)
    window = steady_state_window(
        tr.t_s, omega=omega, start_s=steady_from, end_s=steady_to, laps=laps,
        auto_error=np.hypot(err["E_x"], err["E_y"]), rule="auto" if auto_window else None,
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
    out["notes"] = res.summary["notes"]
    gt_topic = res.roles.get("ground_truth")
    if gt_topic is not None:
        with open_log(Path(path), options) as log:
            gt = _trajectory(log.read(gt_topic))
            sources = {}
            for role in ("wheel_odom", "lidar_odom", "visual_odom"):
                topic = res.roles.get(role)
                if topic is not None:
                    sources[role] = (topic, _trajectory(log.read(topic)))
        if res.ekf is not None:
            et = res.ekf.trace()
            sources["fused"] = ("EKF", Trajectory(et.t_ns, et.state[:, 0], et.state[:, 1], et.state[:, 5],
                                                   et.state[:, 6], et.state[:, 11]))
        out["estimation"] = {
            "ground_truth": gt_topic, "association": association, "alignment": alignment,
            "sources": {name: {"topic": topic, **estimation_errors(traj, gt, association=association,
                                                                  tolerance_s=tolerance_s, alignment=alignment)}
                        for name, (topic, traj) in sources.items()},
        }
    return out


def table(baseline: Sequence[str | Path], candidate: Sequence[str | Path], *, labels=("FBL", "Intelligent"),
          **metric_options) -> dict:
    """Table I from runs of each side (each run's own metrics; several runs give mean and spread)."""
    from ddr_replay.metrics.table import build_table

    base = [metrics(p, **metric_options) for p in baseline]
    cand = [metrics(p, **metric_options) for p in candidate]
    out = build_table(base, cand, labels=labels)
    out["baseline_logs"] = [str(p) for p in baseline]
    out["candidate_logs"] = [str(p) for p in candidate]
    return out


# -- visualization -----------------------------------------------------------------------------------
def scene(path: str | Path, *, ekf_config=None, ekf_preset: str | None = None, roles: dict[str, str] | None = None,
          options: ReadOptions | None = None, name: str | None = None):
    """Everything a view of one log shows: odometry paths, the EKF replay (paper preset unless told),
    the controller re-simulation where the reference is known, sensor series and dropouts."""
    from ddr_replay.estimation import run_ekf
    from ddr_replay.estimation.measurement import PART_NAMES
    from ddr_replay.estimation.state import STATE_NAMES, TWO_D_INDICES
    from ddr_replay.scenario.loader import load_ekf_config
    from ddr_replay.viz.scene import Path2D, Scene, Series, gaps

    log_path = Path(path)
    with open_log(log_path, options) as log:
        role_map = log_roles(log, roles=roles)
        sc = Scene(name=name or log_path.name.removesuffix(".mcap"), start_ns=int(log.start_ns or 0),
                   labels=dict(role_map.topics))
        if log.scenario and log.scenario.get("controller"):
            sc.labels["controller"] = str(log.scenario["controller"])
        for role in ("ground_truth", "wheel_odom", "lidar_odom", "visual_odom"):
            topic = role_map.get(role)
            if topic is None:
                continue
            series = log.read(topic)
            if hasattr(series, "position"):
                sc.paths[role] = Path2D(series.t_ns, series.position[:, 0], series.position[:, 1], series.position[:, 2],
                                        series.yaw_rad)
                period = float(np.median(np.diff(series.log_ns))) / 1e9 if len(series) > 2 else 0.0
                if period > 0:
                    sc.dropouts[topic] = gaps(series.log_ns, period)
        imu_topic = role_map.get("imu")
        if imu_topic is not None:
            imu = log.read(imu_topic)
            sc.series["imu/angular_velocity"] = Series(imu.t_ns, imu.angular_velocity, ("x", "y", "z"))
            sc.series["imu/linear_acceleration"] = Series(imu.t_ns, imu.linear_acceleration, ("x", "y", "z"))
        cmd_topic = role_map.get("cmd_vel")
        if cmd_topic is not None:
            cmd = log.read(cmd_topic)
            sc.series["commands/cmd_vel"] = Series(cmd.t_ns, np.column_stack([cmd.linear[:, 0], cmd.angular[:, 2]]), ("v", "omega"))
        ekf_run = None
        control = None
        can_fuse = role_map.get("wheel_odom") is not None or imu_topic is not None
        if log.scenario and can_fuse:
            control = control_trace(log_path, ekf_config=ekf_config, ekf_preset=ekf_preset, roles=roles, options=options)
            ekf_run = control.ekf
        elif can_fuse:
            try:
                ekf_run = run_ekf(log, load_ekf_config(ekf_config, preset=None if ekf_config else (ekf_preset or "paper")),
                                  roles=role_map)
            except DdrReplayError as err:
                sc.labels["ekf"] = f"not run: {err.message}"
    if ekf_run is not None:
        tr = ekf_run.trace()
        x = tr.state
        sc.paths["fused"] = Path2D(tr.t_ns, x[:, 0], x[:, 1], x[:, 2], x[:, 5])
        pub = np.flatnonzero(tr.published)
        keep = pub[:: max(1, pub.size // 600)]  # covariance ellipses: a few hundred are plenty
        k = np.searchsorted(pub, keep)
        sc.covariance = (tr.t_ns[keep], x[keep][:, :2], tr.pose_covariance[k][:, :2, :2])
        m, r = ekf_run.measurements, ekf_run.result
        rejected = np.flatnonzero(r.status == 2)
        names = [s.display for s in ekf_run.config.sensors]
        for j in rejected:
            t = int(m.t_ns[j])
            sc.rejected.append((t, float(np.interp(t, tr.t_ns, x[:, 0])), float(np.interp(t, tr.t_ns, x[:, 1])),
                                f"{names[m.sensor[j]]} {PART_NAMES[m.part[j]]}"))
        for i, sensor in enumerate(ekf_run.config.sensors):
            for p, pname in enumerate(PART_NAMES):
                rows = np.flatnonzero((m.sensor == i) & (m.part == p) & ((r.status == 1) | (r.status == 2)))
                if rows.size == 0:
                    continue
                measured = m.mask[rows].any(axis=0)
                if m.two_d[rows].any():
                    measured[list(TWO_D_INDICES)] = False  # two_d_mode's pseudo-measurements are not the sensor's
                cols = [k for k in range(15) if measured[k] and np.isfinite(r.innovation[rows, k]).any()]
                label = f"{sensor.display}_{pname}"
                if cols:
                    sc.series[f"innovation/{label}"] = Series(m.t_ns[rows], r.innovation[rows][:, cols],
                                                              tuple(STATE_NAMES[k] for k in cols))
                sc.series[f"nis/{label}"] = Series(m.t_ns[rows], r.nis[rows])
    if control is not None:
        ct = control.trace
        sc.controller_start_ns = int(ct.t_ns[0] - ct.t_s[0] * 1e9)
        sc.reference = Path2D(ct.t_ns, ct.reference[:, 0], ct.reference[:, 1])
        sc.series["errors/pose"] = Series(ct.t_ns, ct.reference[:, :3] - ct.state[:, :3], ("x", "y", "theta"))
        sc.series["errors/pose"].values[:, 2] = (sc.series["errors/pose"].values[:, 2] + np.pi) % (2 * np.pi) - np.pi
        sc.series["errors/velocity"] = Series(ct.t_ns, ct.v_tilde, ("v", "omega"))
        sc.series["velocity/v"] = Series(ct.t_ns, np.column_stack([ct.state[:, 3], ct.v_c[:, 0], ct.cmd[:, 0], ct.logged_cmd[:, 0]]),
                                         ("measured", "reference", "command", "logged"))
        sc.series["yaw_rate/omega"] = Series(ct.t_ns, np.column_stack([ct.state[:, 4], ct.v_c[:, 1], ct.cmd[:, 1], ct.logged_cmd[:, 1]]),
                                             ("measured", "reference", "command", "logged"))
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
        out = check_output(Path(save), inputs=[source], force=force)
        import shutil

        with atomic_path(out) as tmp:
            shutil.copyfile(existing, tmp)
        return {"path": str(out), "entities": None, "existing": True}
    if save is not None:
        out = Path(save)
        if out.suffix != ".rrd":
            raise UsageError(f"--save {out}: give a .rrd file name")
        check_output(out, inputs=[source], force=force)
    else:
        out = Path(tempfile.mkdtemp(prefix="ddr-replay-view-")) / f"{source.name}.rrd"
    sc = scene(source, **scene_options)
    return write_recording(sc, out)


def figures(paths: Sequence[str | Path], out_dir: str | Path, *, fmt: str = "png", force: bool = False,
            **scene_options) -> list[str]:
    """The paper's figures of one run, or of two runs side by side (FBL, intelligent)."""
    from ddr_replay.viz.figures import FORMATS, write_figures

    if fmt not in FORMATS:
        raise UsageError(f"--format {fmt!r}: choose png or pdf")
    out = Path(out_dir)
    for p in paths:
        if Path(p).resolve() == out.resolve():
            raise UsageError("the output folder is an input")
    out.mkdir(parents=True, exist_ok=True)
    targets = [out / f"trajectory.{fmt}", out / f"velocity_errors.{fmt}"]
    if any(t.exists() for t in targets) and not force:
        from ddr_replay.errors import OutputError

        raise OutputError("figures exist; pass --force to overwrite them", path=out)
    scenes = []
    for p in paths:
        sc = scene(p, **scene_options)
        if "controller" in sc.labels:
            sc.name = f"{sc.name} ({sc.labels['controller']})"
        scenes.append(sc)
    return write_figures(scenes, out, fmt)


# -- simulation --------------------------------------------------------------------------------------
def simulate(
    out: str | Path,
    *,
    preset: str = "create3",
    controller: str = "intelligent",
    eta: float | None = None,
    floor: str = "smooth",
    duration_s: float = 90.0,
    seed: int = 0,
    storage: str = "mcap",
    vo_failures: Sequence[str] = (),
    overrides: dict | None = None,
    force: bool = False,
    progress=None,
) -> dict:
    """Run the closed-loop simulator and write an ordinary ROS 2 log (atomically: a temporary sibling
    renamed into place)."""
    import shutil
    import tempfile

    from ddr_replay.errors import OutputError
    from ddr_replay.logs.writer import STORAGES
    from ddr_replay.simulation import SimulationConfig
    from ddr_replay.simulation import simulate as run_simulation
    from ddr_replay.simulation.sensors import VoFailure

    if storage not in STORAGES or storage == "rosbag1":
        raise UsageError(f"--storage {storage!r}: choose sqlite3, mcap or mcap-file")
    failures = []
    for text in vo_failures:
        a, sep, b = text.partition("-")
        try:
            failures.append(VoFailure(float(a), float(b)))
        except ValueError:
            raise UsageError(f"--vo-failure {text!r}: write START-END in seconds since the log's start") from None
        if not sep or failures[-1].end_s <= failures[-1].start_s:
            raise UsageError(f"--vo-failure {text!r}: write START-END in seconds since the log's start")
    cfg = SimulationConfig(preset=preset, controller=controller, eta=eta, floor=floor, duration_s=duration_s, seed=seed,
                           vo_failures=tuple(failures), controller_overrides=overrides or {})
    cfg.check()
    out = Path(out)
    if out.exists() and not force:
        raise OutputError("exists; pass --force to replace it", path=out)
    if not out.parent.exists():
        raise OutputError(f"folder {out.parent} does not exist", path=out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        staged = tmp / out.name
        summary = run_simulation(cfg, staged, storage=storage, progress=progress)
        if out.exists():
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        staged.rename(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary["path"] = str(out)
    return summary


def info_many(paths: Sequence[str | Path], options: ReadOptions | None = None, **kwargs) -> list[dict]:
    return [info(p, options, **kwargs) for p in paths]
