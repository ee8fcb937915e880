"""run: the whole way in one command, for one log or many (in parallel processes).

read -> EKF -> controller re-simulation -> metrics -> Rerun recording -> figures -> report.md, with
the EKF and the re-simulation computed once and shared by the later stages. On a log without a known
reference (a user's plain recording) it does what the log allows and the report says what it
skipped and which option would enable it.

The run configuration (``--config run.toml``) is read by ``pipeline.run_config``; report.md is written by
``pipeline.run_report``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from ddr_replay import __version__
from ddr_replay.errors import DdrReplayError, LogError
from ddr_replay.logs import ReadOptions, open_log
from ddr_replay.memory import release_freed
from ddr_replay.outputs import ParquetRows, atomic_path, check_not_input, write_parquet, written_files
from ddr_replay.pipeline.common import log_roles, parse_static_tf
from ddr_replay.pipeline.run_config import (  # noqa: F401  (re-exported: running's names before the split)
    METRIC_KEYS,
    RUN_KEYS,
    TOP_KEYS,
    RunConfig,
    _check,
    _faults,
    _offsets,
    _typed,
    load_run_config,
)
from ddr_replay.pipeline.run_report import FILE_WHAT, _fmt, _sync_section, report  # noqa: F401  (re-exported)

if TYPE_CHECKING:
    from ddr_replay.estimation.replay import EkfRun, Engine
    from ddr_replay.estimation.windowed import FusedRun
    from ddr_replay.pipeline.controlling import ControlResult
    from ddr_replay.pipeline.tracks import Tracks
    from ddr_replay.records import RoleMap
    from ddr_replay.scenario.ekf_config import EkfConfig


def _synced_options(path: Path, cfg: RunConfig, options: ReadOptions | None, roles) -> tuple[ReadOptions, dict | None]:
    """The read options with the run's time offsets: the configuration's, ``sync``'s observable
    estimates (``cfg.sync``), then the command line's (each topic once, the later wins)."""
    options = options or ReadOptions()
    found = None
    offsets = dict(cfg.time_offsets)
    if cfg.sync:
        from ddr_replay.pipeline.syncing import observable_offsets, sync

        found = sync(path, roles=roles, options=dataclasses.replace(options, time_offsets=()))
        with open_log(path, dataclasses.replace(options, time_offsets=())) as log:
            truth = [t for t in (cfg.truth, log_roles(log, roles=roles).get("ground_truth")) if t]
        offsets.update(observable_offsets(found, skip=truth))
    offsets.update(options.time_offsets)
    return dataclasses.replace(options, time_offsets=tuple(offsets.items())), found


TRACKING_KEYS = ("steady_from", "steady_to", "laps", "auto_window", "velocity_error")  # the [metrics] tracking_of takes
ESTIMATION_KEYS = ("association", "tolerance_s", "alignment", "max_gap_s")  # the [metrics] estimation_of takes


def _estimation_options(cfg: RunConfig) -> dict:
    return {k: v for k, v in cfg.metrics.items() if k in ESTIMATION_KEYS}


def _fused_ape_without_sync(path: Path, cfg: RunConfig, options: ReadOptions | None, roles, truth: str) -> float | None:
    """``run --sync``: the fused APE of the same run without sync's estimates (the configuration's and
    the command line's offsets kept), against ``truth``, measured as the run measured its own: what sync
    did to it."""
    from ddr_replay.pipeline.fusion import fuse
    from ddr_replay.pipeline.measuring import estimation_of

    options = options or ReadOptions()
    offsets = {**dict(cfg.time_offsets), **dict(options.time_offsets)}
    with open_log(path, dataclasses.replace(options, time_offsets=tuple(offsets.items()))) as log:
        role_map = log_roles(log, roles=roles)
        run, _scan = fuse(
            log,
            ekf_config_of(cfg, log.scenario),
            role_map,
            static_tfs=cfg.static_tfs,
            scan_odom=cfg.scan_odom,
            engine=cfg.engine,
        )
        again = estimation_of(log, role_map, run, truth=truth, **_estimation_options(cfg))
    return None if again is None else float(again["sources"]["fused"]["ape_translation_rmse"])


def ekf_config_of(cfg: RunConfig, scenario: dict | None):
    """Inline [ekf] table, else a file, else a preset, else the log's scenario's, else the paper's."""
    from ddr_replay.scenario.loader import load_ekf_config
    from ddr_replay.scenario.native import from_mapping

    if cfg.ekf_inline is not None:
        return from_mapping(cfg.ekf_inline, Path(cfg.source or "run config"), source=f"{cfg.source} [ekf]")
    if cfg.ekf_config is not None:
        return load_ekf_config(cfg.ekf_config)
    if cfg.ekf_preset is not None:
        return load_ekf_config(preset=cfg.ekf_preset)
    named = (scenario or {}).get("ekf", "")
    if isinstance(named, str) and named.startswith("preset "):
        from ddr_replay.errors import ConfigError
        from ddr_replay.scenario.presets import PRESETS

        name = named.removeprefix("preset ")
        if name not in PRESETS:  # the log's word, not an option's
            raise ConfigError(
                f"the log's scenario names the EKF preset {name!r}, which is not one of {', '.join(PRESETS)}"
            )
        return load_ekf_config(preset=name)
    return load_ekf_config(preset="paper")


@dataclasses.dataclass
class Replayed:
    """What one log's replay computed: the stages' results, before anything is written."""

    info: dict
    scenario: dict | None
    role_map: RoleMap
    ekf_cfg: EkfConfig
    ekf_run: EkfRun | FusedRun | None
    control: ControlResult | None
    metrics: dict
    skipped: list[str]
    tracks: Tracks | None = None  # the sensor tracks the views use (pipeline.tracks.Tracks)
    windowed: bool = False  # read window by window (bounded memory), not whole


WINDOW_S = 30.0  # the windowed pass reads this much log time at once


def replay(
    log,
    cfg: RunConfig,
    *,
    roles: dict[str, str] | None = None,
    ekf_set: dict | None = None,
    say: Callable[[str], None] | None = None,
    lap: Callable[[str], None] | None = None,
    on_trace: Callable | None = None,
) -> Replayed:
    """EKF, controller re-simulation and metrics of an opened log, each stage skipped (with the
    reason and the option that would enable it) where the log does not allow it. ``ekf_set``:
    parameter changes applied to the resolved EKF configuration (see ``with_ekf_changes``);
    ``on_trace``: called with the EKF's full trace (batch by batch in a windowed pass).

    Where the log and the EKF configuration allow it (MCAP or indexed sqlite3 storage, stamp order,
    no use_control, no faults), the log is read once, window by window, and only what the later
    stages use is kept: memory stays bounded on long logs, and the results are those of the whole
    log (``estimation.windowed``)."""
    from ddr_replay.control.references import ReferenceFitError
    from ddr_replay.estimation.faults import parse_fault
    from ddr_replay.estimation.windowed import WholeLogNeeded, windowed_reason
    from ddr_replay.pipeline.controlling import NO_REFERENCE, resimulate_log
    from ddr_replay.pipeline.estimating import run_ekf
    from ddr_replay.pipeline.measuring import NO_TRUTH, estimation_of, tracking_or_skipped
    from ddr_replay.pipeline.tracks import Tracks
    from ddr_replay.scenario.native import with_ekf_changes

    say = say or (lambda _name: None)
    lap = lap or (lambda _name: None)
    skipped: list[str] = []
    role_map = log_roles(log, roles=roles)
    scenario = log.scenario
    messages, _first, _last, duration = log.quick_summary()
    if not messages:
        raise LogError("the log holds no message: nothing to replay", path=log.path)
    info = {
        "path": str(log.path),
        "format": log.format,
        "storage": log.storage,
        "duration_s": duration,
        "messages": messages,
        "roles": dict(role_map.topics),
        "start_ns": _first,
    }
    ekf_cfg = ekf_config_of(cfg, scenario)
    if ekf_set:
        ekf_cfg = with_ekf_changes(ekf_cfg, ekf_set)
    faults = [parse_fault(f) for f in cfg.faults]
    track_topics = [
        role_map.get(r) for r in ("ground_truth", "wheel_odom", "lidar_odom", "visual_odom", "imu", "cmd_vel")
    ]
    tracks = Tracks(log, [*track_topics, cfg.truth])
    ekf_run = None
    from ddr_replay.pipeline.scanning import lidar_from_scans

    static_tfs = [parse_static_tf(t) for t in cfg.static_tfs]
    ekf_roles, derived, scan_info = lidar_from_scans(
        log, ekf_cfg, role_map, enabled=cfg.scan_odom, static_tfs=static_tfs
    )
    if scan_info:
        info["scan_odom"] = scan_info
    windowed = log.can_read_windows and windowed_reason(ekf_cfg, faults=faults) is None and not derived
    if windowed:
        try:
            ekf_run = _fuse_in_windows(log, ekf_cfg, cfg.engine, role_map, tracks, on_trace, static_tfs)
        except WholeLogNeeded:
            windowed, tracks = False, Tracks(log, tracks.topics)
    if windowed:
        lap("read+ekf")  # one pass: each window is read, then fused
        say("EKF")  # (done with the reading: the progress display counts it as a stage)
    else:
        log.prefetch(sorted(set(role_map.topics.values())))  # every stage's topics in one pass over the log
        lap("read")
        say("EKF")
        try:
            ekf_run = run_ekf(
                log,
                ekf_cfg,
                engine=cast("Engine", cfg.engine),  # checked by run_ekf
                roles=ekf_roles,
                faults=faults,
                extra_series=derived,
                static_tfs=static_tfs,
            )
            if on_trace is not None:
                on_trace(ekf_run.trace())
        except DdrReplayError as err:
            skipped.append(f"EKF: {err.message}")
        lap("ekf")
    control = None
    if ekf_run is not None:
        say("controller")
        try:
            cmd_topic = role_map.get("cmd_vel")
            control = resimulate_log(
                log,
                role_map,
                ekf_run.states(),
                ekf_run,
                preset=cfg.controller_preset,
                overrides=cfg.controller,
                reference=cfg.reference,
                required=False,
                commands=tracks.get(cmd_topic) if cmd_topic else None,
            )
        except ReferenceFitError:
            raise  # --reference fit on a path that is not a circle: refused, as the option was asked for
        except DdrReplayError as err:
            skipped.append(f"controller re-simulation: {err.message}")
        if control is None and not any(s.startswith("controller") for s in skipped):
            skipped.append(f"controller re-simulation and tracking metrics: {NO_REFERENCE}")
    lap("control")
    say("metrics")
    metrics: dict = {"log": str(log.path)}
    if control is not None:
        tracking_skipped: list[str] = []
        metrics.update(
            tracking_or_skipped(
                control, tracking_skipped, **{k: v for k, v in cfg.metrics.items() if k in TRACKING_KEYS}
            )
        )
        # run takes these from its configuration's [metrics] table, where metrics takes flags
        for item in tracking_skipped:
            for key in TRACKING_KEYS:
                item = item.replace(f"`{key}`", f"[metrics] {key}")
            skipped.append(item)
    est = estimation_of(
        log,
        role_map,
        ekf_run,
        truth=cfg.truth,
        tracks=tracks,
        **_estimation_options(cfg),
    )
    if est is not None:
        metrics["estimation"] = est
    elif ekf_run is not None:
        skipped.append(NO_TRUTH)
    lap("metrics")
    return Replayed(info, scenario, role_map, ekf_cfg, ekf_run, control, metrics, skipped, tracks, windowed)


def _fuse_in_windows(log, ekf_cfg, engine: str, role_map, tracks, on_trace, static_tfs=()):
    """One pass over the log window by window: the EKF fuses each batch as it becomes final and the
    tracks keep their few columns; nothing else of a window is kept."""
    from ddr_replay.estimation.windowed import FusedRun, WholeLogNeeded
    from ddr_replay.pipeline.estimating import windowed_ekf

    try:
        ekf = windowed_ekf(
            log, ekf_cfg, roles=role_map, engine=cast("Engine", engine), static_tfs=static_tfs
        )  # (engine: a checked RunConfig's)
    except DdrReplayError as err:  # the whole-log replay reports it (and skips the EKF) as it always did
        raise WholeLogNeeded(err.message) from None
    from concurrent.futures import Future, ThreadPoolExecutor

    run = FusedRun(ekf, on_trace)
    # Window k is fused in a thread while this one reads window k + 1 and keeps what batch k - 1 gave:
    # the compiled kernel runs without the GIL. The windows are fused one at a time, in order, and the
    # batches are kept in order, so the results are those of the loop one window after the other.
    fusing: Future | None = None
    try:
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ddr-replay-ekf") as pool:
            topics = sorted(set(ekf.sensor_topics) | set(tracks.topics))
            for k, window in enumerate(log.windows(topics, seconds=WINDOW_S)):
                tracks.add(window)
                batch = fusing.result() if fusing is not None else None
                fusing = pool.submit(ekf.feed, window)
                run.add(batch)
                if k % 10 == 9:
                    release_freed()
            batch, fusing = (fusing.result() if fusing is not None else None), None
            run.add(batch)
        run.add(ekf.finish())
    except DdrReplayError as err:
        fused = _fused(fusing)  # (a window fused before the error came from reading the next one)
        if run.n_measurements == 0 and (fused is None or fused.n_measurements == 0):
            # nothing went out yet (an undecodable topic): as the whole log would
            raise WholeLogNeeded(err.message) from None
        raise  # a log damaged half-way: the run fails, naming it
    release_freed()
    return run


def _fused(fusing) -> Any:
    """The batch of a window whose fusing ended without an error, else None."""
    if fusing is None or not fusing.done() or fusing.exception() is not None:
        return None
    return fusing.result()


def run_one(
    path: str | Path,
    out_dir: str | Path,
    cfg: RunConfig | None = None,
    *,
    options: ReadOptions | None = None,
    roles: dict[str, str] | None = None,
    stage: Callable[[str], None] | None = None,
    side_processes: bool = True,
) -> dict:
    """The whole way for one log into ``out_dir`` (created; the caller checked it may be written).

    ``side_processes``: the recording and the figures are written by processes of their own, started
    now so that they import rerun and matplotlib while this one reads and fuses, where this process may use
    two cores or more (``pipeline.side_process.worth_it``); the outputs are the same either way."""
    from ddr_replay.pipeline.side_process import SideProcess, worth_it

    cfg = cfg or RunConfig()
    sides: dict[str, SideProcess] = {}
    try:  # (started inside: a signal while the second one starts still ends the first)
        if side_processes and worth_it():
            if cfg.recording:
                # (pandas: pyarrow imports it at its first array, which rerun's logging is: 0.2 s
                # after the job came, unless imported ahead)
                sides["recording"] = SideProcess(["pandas", "ddr_replay.viz.recording"])
            if cfg.figures:
                sides["figures"] = SideProcess(["ddr_replay.viz.figures"])
        return _run_one(path, out_dir, cfg, options=options, roles=roles, stage=stage, sides=sides)
    finally:
        for side in sides.values():  # a run that failed: they stop, and what they wrote goes
            side.cancel()


def _run_one(path, out_dir, cfg: RunConfig, *, options, roles, stage, sides) -> dict:
    from ddr_replay.pipeline.views import scene_of
    from ddr_replay.scenario.native import to_native

    say = stage or (lambda _name: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}  # the stages one after the other
    output_s: dict[str, float] = {}  # the outputs, written side by side within the "outputs" stage
    files: dict[str, str] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        release_freed()  # what the stage freed goes back before the next one allocates
        now = time.perf_counter()
        times[name] = round(now - clock, 4)
        clock = now

    say("reading")
    base_options = options
    options, synced = _synced_options(Path(path), cfg, options, roles)
    fused = ParquetRows(out / "fused.parquet")  # written as the EKF goes (batch by batch when windowed)
    try:
        with open_log(Path(path), options) as log:
            r = replay(log, cfg, roles=roles, say=say, lap=lap, on_trace=lambda trace: fused.write(trace.columns()))
            r.info["salvage"] = log.salvage_notes  # read with --salvage: what it recovered (the report says it)
            scene = (
                scene_of(log, r.role_map, r.ekf_run, r.control, tracks=r.tracks)
                if cfg.recording or cfg.figures
                else None
            )
    except BaseException:
        fused.discard()
        raise
    if fused.close():
        files["fused"] = "fused.parquet"
    info, scenario, ekf_cfg, control, metrics, skipped = r.info, r.scenario, r.ekf_cfg, r.control, r.metrics, r.skipped
    info["windowed"] = r.windowed
    # What the summary needs of the EKF, now: its arrays can go before the outputs (long logs).
    ekf_native = to_native(_with_found_topics(ekf_cfg, r.ekf_run))["ekf"]
    ekf_summary = (
        None
        if r.ekf_run is None
        else {
            "config": ekf_cfg.source,
            "engine": r.ekf_run.engine,
            "measurements": r.ekf_run.n_measurements,
            "sensors": r.ekf_run.sensor_stats(),
            "final": r.ekf_run.final(info["start_ns"]),
            "notes": r.ekf_run.notes,
            "warnings": [r.ekf_run.flattened] if r.ekf_run.flattened else [],
        }
    )
    del r
    lap("scene")

    def timed(job: Callable[[], None]) -> Callable[[], float]:
        def run() -> float:
            t0 = time.perf_counter()
            job()
            return time.perf_counter() - t0

        return run

    def figures_job() -> None:
        from ddr_replay.viz.figures import write_figures

        assert scene is not None  # made when figures are asked for
        for written in write_figures([scene], out, cfg.figure_format):
            files[Path(written).stem] = Path(written).name

    control_summary = None if control is None else control.summary

    def tables_job() -> None:
        nonlocal control
        if control is not None:
            write_parquet(control.trace.columns(), out / "control.parquet")
            files["control"] = "control.parquet"
        control = None  # its trace has been written: what the views still show, the scene holds

    def recording_job() -> None:
        nonlocal scene
        from ddr_replay.viz.recording import write_recording

        assert scene is not None  # made when a recording is asked for
        write_recording(scene, out / "replay.rrd")
        files["recording"] = "replay.rrd"
        scene = scene.for_figures()  # the rest of it can go

    if sides:  # side by side: the recording and the figures in their processes, the tables here
        from ddr_replay.viz.figures import FIGURE_STEMS, write_figures
        from ddr_replay.viz.recording import write_recording

        assert scene is not None  # made when a recording or figures are asked for
        if "recording" in sides:
            sides["recording"].submit(write_recording, scene, out / "replay.rrd", outputs=[out / "replay.rrd"])
        if "figures" in sides:
            names = [out / f"{stem}.{cfg.figure_format}" for stem in FIGURE_STEMS]
            sides["figures"].submit(write_figures, [scene.for_figures()], out, cfg.figure_format, outputs=names)
        scene = None
        output_s["tables"] = round(timed(tables_job)(), 4)
        say("writing")
        for name, side in sides.items():
            value, _written, seconds = side.result()
            output_s[name] = round(seconds, 4)
            if name == "recording":
                files["recording"] = "replay.rrd"
            else:
                for written in value:
                    files[Path(written).stem] = Path(written).name
            say(name)
    else:  # one after the other, in this process: in threads they slowed each other down, and their
        # peaks of memory added up. What each one freed goes back before the next (``release_freed``).
        for name, job in (
            ("tables", tables_job),
            ("recording", recording_job if cfg.recording else None),
            ("figures", figures_job if cfg.figures else None),
        ):
            if job is not None:
                output_s[name] = round(timed(job)(), 4)
                release_freed()
                say({"tables": "writing"}.get(name, name))
    lap("outputs")
    order = list(FILE_WHAT)
    ordered = sorted(files, key=lambda k: order.index(k) if k in order else len(order))
    files = {k: files[k] for k in ordered}
    resolved = {
        "ddr_replay": __version__,
        "run": {
            "engine": cfg.engine,
            "recording": cfg.recording,
            "figures": cfg.figures,
            "figure_format": cfg.figure_format,
            **({"truth": cfg.truth} if cfg.truth else {}),
            **({"faults": list(cfg.faults)} if cfg.faults else {}),
            **({"salvage": True} if cfg.salvage or (options is not None and options.salvage) else {}),
            **({} if cfg.scan_odom else {"scan_odom": False}),
            **({"static_tfs": list(cfg.static_tfs)} if cfg.static_tfs else {}),
            # the offsets applied (sync's estimates included): config.json repeats them without --sync
            **({"time_offsets": dict(options.time_offsets)} if options.time_offsets else {}),
        },
        "ekf": ekf_native,
        "metrics": dict(cfg.metrics),
    }
    if control_summary is not None:
        params = dict(control_summary["parameters"])
        ref = params.pop("reference")
        resolved["controller"] = {**params, "reference": ref}
    with atomic_path(out / "config.json") as tmp:
        tmp.write_text(json.dumps(resolved, indent=2))
    files["config"] = "config.json"
    summary: dict[str, Any] = {
        "log": info,
        "scenario": scenario,
        "ekf": None,
        "control": None,
        "metrics": metrics,
        "skipped": skipped,
        "files": files,
        "out_dir": str(out),
    }
    summary["ekf"] = ekf_summary
    summary["time_offsets"] = dict(options.time_offsets)
    if synced is not None:
        summary["sync"] = synced
        est = metrics.get("estimation") or {}
        applied = est.get("sources", {}).get("fused")
        if applied is not None:  # what sync did to the fused APE (issue: the report shows it)
            without = _fused_ape_without_sync(Path(path), cfg, base_options, roles, est["ground_truth"])
            if without is not None:
                synced["fused_ape"] = {"with_sync": applied["ape_translation_rmse"], "without_sync": without}
    if control_summary is not None:
        s = control_summary
        summary["control"] = {k: s[k] for k in ("ticks", "tick_rule", "state", "cmd_error", "final_weights", "notes")}
        summary["control"]["controller"] = {
            k: s["parameters"][k] for k in ("preset", "eta_v", "eta_omega", "conversion")
        }
    metrics["skipped"] = skipped
    with atomic_path(out / "metrics.json") as tmp:
        tmp.write_text(json.dumps(metrics, indent=2))
    files["metrics"] = "metrics.json"
    lap("write")
    summary["stage_s"] = times
    summary["output_s"] = output_s
    summary["elapsed_s"] = round(sum(times.values()), 4)
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text(report(summary), errors="backslashreplace")  # a path with non-UTF-8 bytes reads \xff
    files["report"] = "report.md"
    return summary


def _with_found_topics(cfg, ekf_run):
    """The configuration with each sensor's role replaced by the topic it was found on, so that
    config.json repeats this run on this log exactly (role overrides included)."""
    if ekf_run is None:
        return cfg
    # The run's own configuration: there "auto" sensors carry the kind their topic's type gave them.
    sensors = tuple(
        dataclasses.replace(s, topic=ekf_run.topics[s.name])
        if s.name in ekf_run.topics and ekf_run.topics[s.name] not in getattr(ekf_run, "derived", ())
        else s
        for s in ekf_run.config.sensors
    )
    return dataclasses.replace(cfg, sensors=sensors)


def _worker(args):
    path, out, cfg, options, roles = args
    existed = out.exists()
    try:
        with written_files(out, markers=("report.md",)):  # a failed log leaves nothing that looks done
            return run_one(path, out, cfg, options=options, roles=roles, side_processes=False)  # the cores run logs
    except DdrReplayError as err:
        if not existed and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # nor an empty folder of its name
        return {"error": str(err), "log": {"path": str(path)}, "out_dir": str(out)}


def run_many(
    paths: Sequence[Path],
    out_root: Path,
    cfg: RunConfig,
    *,
    workers: int | None = None,
    options: ReadOptions | None = None,
    roles: dict[str, str] | None = None,
    done: Callable[[dict], None] | None = None,
) -> dict:
    """Several logs in parallel processes, each into ``out_root/<log name>``, and a summary table."""
    from ddr_replay.batch import run_tasks

    names = [Path(p).name.removesuffix(".mcap").removesuffix(".bag") for p in paths]
    if len(set(names)) != len(names):
        names = [f"{i:02d}_{n}" for i, n in enumerate(names)]
    jobs = [(Path(p), out_root / n, cfg, options, roles) for p, n in zip(paths, names, strict=True)]
    for _p, out, *_rest in jobs:  # out_root/<log name> may be a log of out_root
        check_not_input(out, paths, "output folder")
    from ddr_replay.machine import usable_cores

    workers = max(1, min(workers or usable_cores(), len(jobs)))
    by_out: dict[str, dict] = {}

    def finished(result: dict) -> None:
        by_out[result["out_dir"]] = result
        if done:
            done(result)

    run_tasks(
        _worker, jobs, finished, workers=workers, scheduler=False
    )  # local processes, whatever $DDR_REPLAY_SCHEDULER says
    results = [by_out[str(out)] for _p, out, *_rest in jobs]  # in the order of the logs, not of completion
    rows = []
    for r in results:
        m = r.get("metrics", {})
        rows.append(
            {
                "log": r["log"]["path"],
                "out_dir": r.get("out_dir"),
                "error": r.get("error"),
                "controller": (r.get("scenario") or {}).get("controller"),
                "floor": (r.get("scenario") or {}).get("floor"),
                **{k: m.get(k) for k in ("E_x", "E_y", "E_theta", "E_v", "E_omega")},
                "cmd_v_max": ((r.get("control") or {}).get("cmd_error") or {}).get("v_max"),
                "fused_ape": (((m.get("estimation") or {}).get("sources") or {}).get("fused") or {}).get(
                    "ape_translation_rmse"
                ),
                "warnings": list((r.get("ekf") or {}).get("warnings", [])),
            }
        )
    summary = {"runs": rows, "workers": workers}
    with atomic_path(out_root / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2))
    lines = [
        "# ddr-replay runs",
        "",
        "| log | controller | floor | E_x | E_y | E_theta | E_v | E_omega | fused APE | report |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row, (_p, out, *_rest) in zip(rows, jobs, strict=True):
        if row["error"]:
            lines.append(f"| `{Path(row['log']).name}` | failed: {row['error']} |  |  |  |  |  |  |  |  |")
            continue
        lines.append(
            f"| `{Path(row['log']).name}` | {row['controller'] or '-'} | {row['floor'] or '-'} | "
            + " | ".join(_fmt(row[k]) for k in ("E_x", "E_y", "E_theta", "E_v", "E_omega", "fused_ape"))
            + f" | [{out.name}/report.md]({out.name}/report.md) |"
        )
    warned = [(Path(row["log"]).name, w) for row in rows for w in row["warnings"]]
    if warned:  # what makes a row's numbers not what they seem (two_d_mode on a slope, say)
        lines += ["", "## Warnings", "", *(f"- `{name}`: {w}" for name, w in warned)]
    with atomic_path(out_root / "summary.md") as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return summary
