"""control: the controller re-simulated over a log's states."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import cast

import numpy as np

from ddr_replay import records as rec
from ddr_replay.errors import ConfigError, UsageError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.logs.log import Log
from ddr_replay.outputs import atomic_path, output_dir, write_parquet
from ddr_replay.pipeline.common import log_roles
from ddr_replay.pipeline.csv_text import write_csv
from ddr_replay.pipeline.fusion import state_stream

MAX_TICKS = 1_000_000  # controller ticks of one re-simulation (each keeps its state, command and weights)
NO_REFERENCE = (
    "no reference is known (the log carries no scenario with one); give one with --reference "
    "circle:cx,cy,r,omega, --reference file:PATH (CSV or TUM), --reference topic:/path, or --reference fit "
    "(a circle fitted to the driven path, refused when the path is not one)"
)


def parse_reference(text: str):
    """``circle:cx,cy,r,omega[,phase]``, ``line:x0,y0,heading,speed``, ``figure8:cx,cy,a,omega``,
    ``file:PATH`` (CSV or TUM), ``topic:/name``, or ``fit`` (a circle fitted to the driven path).
    Values are checked: finite, a radius / half-width > 0, a rate other than 0, a line's speed > 0."""
    from ddr_replay.scenario.controller_config import check_reference

    ref = _parse_reference(text)
    if ref != "fit":
        try:
            check_reference(ref, "reference")
        except ConfigError as err:
            raise UsageError(f"`reference` {text!r}: {err.message}") from None
    return ref


def _parse_reference(text: str):
    from ddr_replay.scenario.controller_config import ReferenceConfig

    kind, _, args = text.partition(":")
    try:
        values = [float(v) for v in args.split(",")] if kind in ("circle", "line", "figure8") else []
    except ValueError:
        raise UsageError(f"`reference` {text!r}: the values must be numbers") from None
    if kind == "circle" and len(values) in (4, 5):
        return ReferenceConfig(
            kind="circle",
            cx=values[0],
            cy=values[1],
            r=values[2],
            omega=values[3],
            phase=values[4] if len(values) == 5 else 0.0,
        )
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
    raise UsageError(
        f"`reference` {text!r}: write circle:cx,cy,r,omega, line:x0,y0,heading,speed, "
        "figure8:cx,cy,a,omega, file:PATH, topic:/name or fit"
    )


def controller_config(
    scenario: dict | None, *, preset: str | None = None, config: str | Path | None = None, overrides: dict | None = None
):
    """Preset (given, else the log's scenario's, else create3), then the scenario's controller values,
    then a config file's [controller] table, then command-line overrides."""
    from ddr_replay.scenario.controller_config import PRESETS, controller_preset, with_overrides
    from ddr_replay.yamlio import load_config_file

    scenario = scenario or {}
    if preset is None and "preset" in scenario and scenario["preset"] not in PRESETS:
        raise ConfigError(
            f"the log's scenario: preset {scenario['preset']!r} is unknown (presets: {', '.join(PRESETS)}); "
            "choose one with `preset`"
        )
    if "controller" in scenario and scenario["controller"] not in ("fbl", "intelligent"):
        raise ConfigError(
            f"the log's scenario: controller {scenario['controller']!r} is unknown (controllers: fbl, intelligent)"
        )
    name = preset or scenario.get("preset") or "create3"
    cfg = controller_preset(name)
    from_scenario: dict = {}
    if scenario.get("controller") in ("fbl", "intelligent"):
        from_scenario["eta"] = 0.0 if scenario["controller"] == "fbl" else scenario.get("eta", cfg.eta_v)
    for key in (
        "eta_v",
        "eta_omega",
        "lambda_v",
        "lambda_omega",
        "k1",
        "k2",
        "k3",
        "conversion",
        "rbf_input",
        "vr_dot",
        "rate_hz",
        "d",
        "max_speed",
    ):
        params = scenario.get("controller_params")
        if isinstance(params, dict) and key in params:
            from_scenario[key] = params[key]
    ref = scenario.get("reference")
    if isinstance(ref, dict):
        from_scenario["reference"] = {
            k: v
            for k, v in ref.items()
            if k in ("kind", "cx", "cy", "r", "omega", "phase", "t0_ns", "a", "x0", "y0", "heading", "speed")
        }
    cfg = with_overrides(cfg, from_scenario, where="the log's scenario")
    if config is not None:
        path = Path(config)
        doc = load_config_file(path)
        table = doc.get("controller") if isinstance(doc, dict) else None
        if not isinstance(table, dict):
            raise ConfigError("expected a [controller] table", path=path)
        if "preset" in table:
            cfg = controller_preset(str(table.pop("preset")))
        cfg = with_overrides(cfg, table, where=str(path))
    return with_overrides(cfg, overrides or {}, where="`overrides`")


@dataclasses.dataclass
class ControlResult:
    summary: dict  # what ``ddr-replay control --json`` prints
    trace: rec.ControlTrace  # one row per tick
    states: rec.StateSamples  # the states the controller stepped over
    ekf: object | None  # estimation.EkfRun when the state is the fused estimate
    reference: object  # the reference trajectory (``at(t)``)
    roles: rec.RoleMap  # of the log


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
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
) -> ControlResult:
    from ddr_replay import jsonio

    def control_of(log: Log) -> ControlResult:
        *_, result = resimulate_opened(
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
            rate=rate,
            reference=reference,
            etas=etas,
        )
        return cast(ControlResult, result)  # (required: an unknown reference raised UsageError)

    log_path = Path(path)
    out = Path(out_dir) if out_dir is not None else None
    if out is None:
        with open_log(log_path, options) as log:
            return control_of(log)
    with (
        output_dir(out, inputs=[log_path], force=force, command="control", markers=("summary.json",)),
        open_log(log_path, options) as log,
    ):
        result = control_of(log)
        columns = result.trace.columns()  # (no pandas: its import is 0.2-0.5 s of a process)
        write_parquet(columns, out / "control.parquet")
        with atomic_path(out / "control.csv") as tmp:
            write_csv(columns, tmp)  # the text pandas' to_csv wrote
        with atomic_path(out / "summary.json") as tmp:
            tmp.write_text(jsonio.dumps(result.summary, indent=2))
        result.summary["outputs"] = {
            "control_parquet": str(out / "control.parquet"),
            "control_csv": str(out / "control.csv"),
            "summary": str(out / "summary.json"),
        }
    return result


def resimulate_opened(
    log: Log,
    *,
    roles: dict[str, str] | None = None,
    state: str = "fused",
    ekf_config: str | Path | None = None,
    ekf_preset: str | None = None,
    static_tfs: Sequence[str] = (),
    scan_odom: bool = True,
    **resim,
) -> tuple[rec.RoleMap, rec.StateSamples, object | None, ControlResult | None]:
    """(role map, states, EKF run or None, ``resimulate_log``'s result) of an opened log: its roles
    (``roles`` given by the user), the ``state`` stream the controller steps over (``fused`` runs the
    EKF, with the transforms ``static_tfs`` the log lacks and, unless ``scan_odom`` is off, lidar
    odometry from the scans where the log has none) and the re-simulation over it (``resim``:
    ``resimulate_log``'s keywords); what control and metrics share."""
    role_map = log_roles(log, roles=roles)
    states, ekf_run = state_stream(
        log,
        state,
        ekf_config=ekf_config,
        ekf_preset=ekf_preset,
        roles=role_map,
        static_tfs=static_tfs,
        scan_odom=scan_odom,
    )
    return role_map, states, ekf_run, resimulate_log(log, role_map, states, ekf_run, **resim)


def resimulate_log(
    log: Log,
    role_map,
    states,
    ekf_run,
    *,
    preset: str | None = None,
    config: str | Path | None = None,
    overrides: dict | None = None,
    rate: float | None = None,
    reference: str | None = None,
    etas: Sequence[float] | None = None,
    required: bool = True,
    commands=None,
) -> ControlResult | None:
    """The re-simulation over ``states`` of an opened log. The reference comes from ``reference``, a
    config file, ``reference`` overrides, or the log's scenario; it is never guessed: unknown, it is a
    ``UsageError`` naming ``--reference``, or with ``required=False`` there is no re-simulation (None).
    ``reference="fit"`` fits a circle to the path (``summary["reference_fit"]`` says how well), and
    refuses a path that is not a circle (``control.references.circle_fit``). ``commands``: the logged
    commands as a ``pipeline.tracks.CommandTrack`` (else they are read from the log)."""
    from ddr_replay.checks import option
    from ddr_replay.control import make_reference
    from ddr_replay.control.references import circle_fit
    from ddr_replay.control.resim import command_error, one_step_tracking_error, resimulate
    from ddr_replay.scenario.controller_config import ReferenceConfig

    if rate is not None:
        option(rate, "`rate`", low=0, low_open=True)
    for eta in etas or ():
        option(eta, "`eta`", low=0)
    notes: list[str] = []
    scenario = log.scenario
    cfg = controller_config(scenario, preset=preset, config=config, overrides=overrides)
    cmd_topic = role_map.get("cmd_vel")
    logged = None
    if commands is not None:
        logged = commands.by_arrival()
    elif cmd_topic is not None:
        cmd = cast(rec.TwistSamples, log.read(cmd_topic, time="log"))  # the role takes twists only
        logged = (cmd.t_ns, np.column_stack([cmd.linear[:, 0], cmd.angular[:, 2]]))
    ref_cfg = parse_reference(reference) if reference else cfg.reference
    overridden = any(k == "reference" or str(k).startswith("reference.") for k in (overrides or {}))
    unknown = reference is None and not (scenario and scenario.get("reference")) and config is None and not overridden
    if unknown:
        if required:
            raise UsageError(NO_REFERENCE)
        return None
    fit = None
    if ref_cfg == "fit":
        fitted, fit = circle_fit(
            (states.t_ns - states.t_ns[0]) / 1e9, states.x, states.y, states.theta, source=f"{states.source} path"
        )
        ref_cfg = ReferenceConfig(
            kind="circle",
            cx=fitted.cx,
            cy=fitted.cy,
            r=fitted.r,
            omega=fitted.omega,
            phase=fitted.phase,
            t0_ns=int(states.t_ns[0]),
        )
        notes.append(
            f"reference: a circle fitted to the {states.source} path (centre ({fitted.cx:.3f}, "
            f"{fitted.cy:.3f}), r {fitted.r:.3f} m, omega {fitted.omega:.3f} rad/s; RMS radial residual "
            f"{fit['rms_residual_m']:.3f} m, {fit['rms_residual_rel']:.1%} of r)"
        )
    t0 = ref_cfg.t0_ns
    if t0 is None:
        t0 = int(
            (scenario or {}).get("controller_start_ns")
            or (logged[0][0] if logged and logged[0].size else states.t_ns[0])
        )
    cfg = dataclasses.replace(cfg, reference=dataclasses.replace(ref_cfg, t0_ns=t0))
    ref_topic = (
        cfg.reference.path[6:] if cfg.reference.kind == "path" and cfg.reference.path.startswith("topic:") else None
    )
    ref = make_reference(cfg.reference, poses=log.read(ref_topic) if ref_topic else None, t0_ns=t0)
    if rate is None and logged is not None and logged[0].size:
        ticks = logged[0]
        tick_rule = f"the log times of {cmd_topic}"
    else:
        hz = rate or cfg.rate_hz
        count = max(0.0, (float(states.t_ns[-1]) - t0) / 1e9) * hz
        if count > MAX_TICKS:  # bound the trace before allocating it
            name = "`rate`" if rate else "rate_hz"
            span = max(0.0, (float(states.t_ns[-1]) - t0) / 1e9)
            raise UsageError(
                f"{name} {hz:g}: {count:.3g} ticks over the {span:.1f} s from the controller start, more "
                f"than the {MAX_TICKS} allowed (at most {MAX_TICKS / max(span, 1e-9):.4g} Hz for this log)"
            )
        period = 1e9 / hz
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
    if fit is not None:
        summary["reference_fit"] = fit
    if etas:
        sweep = []
        for eta in etas:
            c = dataclasses.replace(cfg, eta_v=float(eta), eta_omega=float(eta))
            tr = resimulate(states, ticks, c, ref, t0, logged_cmd=logged)
            sweep.append(
                {
                    "eta": float(eta),
                    "cmd_error": command_error(tr),
                    "one_step_tracking_error_m": one_step_tracking_error(tr, ref),
                    "v_tilde_rms": [float(np.sqrt(np.mean(tr.v_tilde[:, i] ** 2))) for i in range(2)],
                }
            )
        summary["sweep"] = sweep
    return ControlResult(summary, trace, states, ekf_run, ref, role_map)
