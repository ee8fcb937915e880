"""``ddr-replay``: the Typer app. Heavy modules (numpy, rosbags, pandas) load inside the commands."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Annotated, Any, cast

import typer

from cli.errors import handles_errors
from ddr_replay import __version__, jsonio

app = typer.Typer(
    name="ddr-replay",
    help="Replay differential-drive robot logs offline: read, fuse, re-simulate, measure, view.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain text: "[/LOG]" or "[x]" in one must not be read as markup
    context_settings={"help_option_names": ["-h", "--help"]},
)


class State:
    quiet = False
    verbose = 0


def _version(value: bool) -> None:
    if value:
        print(f"ddr-replay {__version__}")
        raise typer.Exit(0)


def _configure_logging(quiet: bool, verbose: int) -> None:
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logger = logging.getLogger("ddr_replay")
    logger.handlers.clear()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("ddr-replay: %(levelname)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="Only errors on stderr; no progress bars.")] = False,
    verbose: Annotated[
        int, typer.Option("-v", "--verbose", count=True, help="More detail on stderr (-vv: debug).")
    ] = 0,
) -> None:
    State.quiet, State.verbose = quiet, verbose
    _configure_logging(quiet, verbose)


# Options shared by the commands that read logs.
DistroOpt = Annotated[
    str | None,
    typer.Option(
        "--distro", help="ROS typestore for types the log does not define (default: the log's, else humble / noetic)."
    ),
]
MsgPathOpt = Annotated[
    list[Path] | None,
    typer.Option(
        "--msg-path", help="Folder with <package>/msg/<Type>.msg definitions (repeatable).", show_default=False
    ),
]
SalvageOpt = Annotated[
    bool, typer.Option("--salvage", help="Read what precedes damage in a truncated or corrupted file.")
]
ProfileOpt = Annotated[str, typer.Option("--profile", help="Topic-name profile for sensor roles.")]
RoleOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--role", help="Set a sensor role: ROLE=TOPIC (repeatable), e.g. wheel_odom=/odom.", show_default=False
    ),
]
TimeOpt = Annotated[
    str, typer.Option("--time", help="Order samples by header stamp or log (receive) time: header|log.")
]
TimeOffsetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--time-offset",
        help="TOPIC=SECONDS: that topic's stamps are late by SECONDS; moved by -SECONDS before use (repeatable; "
        "`ddr-replay sync` estimates them).",
        show_default=False,
    ),
]


def _read_options(distro: str | None, msg_path: list[Path] | None, salvage: bool, time_offset: list[str] | None = None):
    from ddr_replay.logs import ReadOptions
    from ddr_replay.logs.offsets import parse_offsets
    from ddr_replay.logs.typesys import check_distro

    return ReadOptions(
        distro=check_distro(distro),
        msg_paths=tuple(msg_path or ()),
        salvage=salvage,
        time_offsets=parse_offsets(time_offset or ()),
    )


@app.command()
@handles_errors
def info(
    logs: Annotated[
        list[Path],
        typer.Argument(
            metavar="LOG...", help="rosbag2 folders, .db3/.mcap files, ROS 1 .bag files, or folders of logs."
        ),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object per log (a list for several).")] = False,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    profile: ProfileOpt = "create3",
    role: RoleOpt = None,
) -> None:
    """Topics, types, counts, rates, time range, sensor roles and problems of each log."""
    from cli import render
    from cli.progress import progress
    from ddr_replay import pipeline
    from ddr_replay.logs.detect import expand_logs
    from ddr_replay.logs.roles import parse_role_overrides

    options = _read_options(distro, msg_path, salvage)
    overrides = parse_role_overrides(role or [])
    logs, skipped = expand_logs(logs)
    for note in skipped:
        print(f"ddr-replay: note: {note}", file=sys.stderr)
    results = []
    with progress(len(logs), "reading", quiet=State.quiet) as bar:
        for path in logs:
            bar.describe(f"reading {path.name}")
            results.append(pipeline.info(path, options, profile=profile, roles=overrides))
            bar.advance()
    if as_json:
        print(jsonio.dumps(results[0] if len(results) == 1 else results, indent=2))
    else:
        for result in results:
            render.info_table(result)


@app.command()
@handles_errors
def export(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="The log to read.")],
    topic: Annotated[
        list[str],
        typer.Option(
            "--topic",
            help="Topic to export, or a TF chain /tf:PARENT.CHILD (repeatable: several go into the folder -o, one "
            "file each, in one pass).",
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output file (one topic) or folder (several).")],
    fmt: Annotated[
        str | None,
        typer.Option(
            "--format", help="csv, parquet or tum (default: from the file name, else csv; parquet for several topics)."
        ),
    ] = None,
    time: TimeOpt = "header",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")] = False,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
) -> None:
    """Write topics as tables (CSV, Parquet) or as TUM trajectories (evo reads them)."""
    from ddr_replay import pipeline

    summary = pipeline.export(
        log, topic, output, fmt=fmt, time=time, force=force, options=_read_options(distro, msg_path, salvage)
    )
    if not State.quiet:
        for f in summary.get("files", [summary | {"topic": topic[0]}]):
            print(
                f"wrote {f['rows']} rows of {f['topic']} to {f['out']} ({f['format']}, "
                f"ordered by {f['time_source']} time)",
                file=sys.stderr,
            )


@app.command()
@handles_errors
def ekf(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="The log to replay.")],
    config: Annotated[
        Path | None, typer.Option("--config", help="robot_localization parameter file, or a native TOML/YAML config.")
    ] = None,
    preset: Annotated[str | None, typer.Option("--preset", help="A built-in configuration: paper.")] = None,
    node: Annotated[str | None, typer.Option("--node", help="The node of a parameter file holding several.")] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Folder for fused.parquet/.csv, config.json, summary.json.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    write_log: Annotated[
        bool,
        typer.Option("--write-log", help="Also write a rosbag2 MCAP log: the input's topics + /odometry/filtered."),
    ] = False,
    engine: Annotated[str, typer.Option("--engine", help="fast (numba) or filterpy (the reference).")] = "fast",
    timer: Annotated[
        bool | None,
        typer.Option(
            "--timer/--no-timer",
            help="Emulate the node's frequency timer and sensor_timeout on log time.",
            show_default=False,
        ),
    ] = None,
    static_tf: Annotated[
        list[str] | None,
        typer.Option(
            "--static-tf", help='"PARENT CHILD X Y Z ROLL PITCH YAW" (m, rad), repeatable.', show_default=False
        ),
    ] = None,
    fault: Annotated[
        list[str] | None,
        typer.Option("--fault", help="What-if fault, e.g. vo:drop:20-35 (repeatable).", show_default=False),
    ] = None,
    role: RoleOpt = None,
    time: TimeOpt = "header",
    force: Annotated[bool, typer.Option("--force", help="Overwrite files in a non-empty output folder.")] = False,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
    no_scan_odom: Annotated[
        bool,
        typer.Option(
            "--no-scan-odom",
            help="Do not derive lidar odometry from a LaserScan topic when the log has no lidar odometry.",
        ),
    ] = False,
) -> None:
    """Re-run robot_localization's EKF on a log, configured by its own YAML, a native file or a preset."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.logs.roles import parse_role_overrides

    summary = pipeline.ekf(
        log,
        config=config,
        preset=preset,
        node=node,
        out_dir=output,
        write_log=write_log,
        engine=engine,
        timer=timer,
        static_tfs=static_tf or (),
        faults=fault or (),
        roles=parse_role_overrides(role or []),
        time=time,
        force=force,
        options=_read_options(distro, msg_path, salvage, time_offset),
        scan_odom=not no_scan_odom,
    )
    if as_json:
        print(jsonio.dumps(summary, indent=2))
    else:
        render.ekf_summary(summary)


FIT_HELP = (
    "fit: a circle fitted to the path, refused unless its RMS radial residual is at most 15% of r, it sweeps at "
    "least half a revolution and the heading stays within 0.35 rad RMS of its tangent. Default: the log's "
    "scenario's reference; without one, none is guessed"
)


@app.command()
@handles_errors
def control(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="The log to re-simulate over.")],
    preset: Annotated[
        str | None, typer.Option("--preset", help="create3 or bumperbot (default: the log's scenario, else create3).")
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="TOML/YAML file with a [controller] table of parameters.")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a parameter: KEY=VALUE (repeatable), e.g. k1=0.6.", show_default=False),
    ] = None,
    eta: Annotated[str | None, typer.Option("--eta", help="Sweep the learning rate: 0,0.4,0.8.")] = None,
    state: Annotated[str, typer.Option("--state", help="fused (EKF), wheel_odom, ground_truth, or a topic.")] = "fused",
    rate: Annotated[
        float | None, typer.Option("--rate", help="Tick at this rate (Hz) instead of at the logged /cmd_vel times.")
    ] = None,
    reference: Annotated[
        str | None,
        typer.Option(
            "--reference",
            help="circle:cx,cy,r,omega | line:... | figure8:... | file:PATH | topic:/x | fit. "
            + FIT_HELP
            + " (an error).",
        ),
    ] = None,
    ekf_config: Annotated[
        Path | None, typer.Option("--ekf-config", help="EKF configuration for --state fused.")
    ] = None,
    ekf_preset: Annotated[
        str | None, typer.Option("--ekf-preset", help="EKF preset for --state fused (default paper).")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Folder for control.parquet/.csv and summary.json.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite files in a non-empty output folder.")] = False,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
) -> None:
    """Re-simulate the paper's controller open-loop over the logged states; compare with /cmd_vel."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.errors import UsageError
    from ddr_replay.logs.roles import parse_role_overrides

    etas = None
    if eta is not None:
        try:
            etas = [float(v) for v in eta.split(",")]
        except ValueError:
            raise UsageError(f"--eta {eta!r}: a comma-separated list of numbers, e.g. 0,0.4,0.8") from None
    summary = pipeline.control(
        log,
        preset=preset,
        config=config,
        overrides=pipeline.parse_sets(set_ or []),
        state=state,
        rate=rate,
        reference=reference,
        etas=etas,
        ekf_config=ekf_config,
        ekf_preset=ekf_preset,
        out_dir=output,
        force=force,
        roles=parse_role_overrides(role or []),
        options=_read_options(distro, msg_path, salvage),
    )
    if as_json:
        print(jsonio.dumps(summary, indent=2))
    else:
        render.control_summary(summary)


@app.command()
@handles_errors
def simulate(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="The log to write (a rosbag2 folder, or a .mcap file).")
    ],
    preset: Annotated[str, typer.Option("--preset", help="create3 or bumperbot.")] = "create3",
    controller: Annotated[str, typer.Option("--controller", help="fbl (eta = 0) or intelligent.")] = "intelligent",
    eta: Annotated[
        float | None, typer.Option("--eta", help="Learning rate of the intelligent controller (default: the preset's).")
    ] = None,
    floor: Annotated[str, typer.Option("--floor", help="smooth, rugged or soft.")] = "smooth",
    duration: Annotated[float, typer.Option("--duration", help="Seconds of control.")] = 90.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every noise source.")] = 0,
    storage: Annotated[
        str, typer.Option("--storage", help="sqlite3, mcap (rosbag2) or mcap-file (plain MCAP).")
    ] = "mcap",
    vo_failure: Annotated[
        list[str] | None,
        typer.Option(
            "--vo-failure",
            help="Visual-odometry failure START-END (s since the start): no poses, then a map re-initialisation jump.",
            show_default=False,
        ),
    ] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="Override a controller parameter: KEY=VALUE.", show_default=False)
    ] = None,
    trajectory: Annotated[
        str,
        typer.Option(
            "--trajectory", help="circle (the paper's) or figure8 (yaw rate swinging both ways: what sync needs)."
        ),
    ] = "circle",
    delay: Annotated[
        list[str] | None,
        typer.Option(
            "--delay",
            help="TOPIC=SECONDS: that sensor stamps its messages SECONDS late (repeatable; recorded in the scenario; "
            "the loop itself runs on true time).",
            show_default=False,
        ),
    ] = None,
    room: Annotated[
        str | None,
        typer.Option(
            "--room",
            help="lab, corridor, cluttered or a room file (.yaml/.json/.toml: walls, boxes): the realistic sensor "
            "suite, what a robot records: /scan ray-cast in the room (RPLIDAR, 7.7 Hz, noise, dropouts), "
            "/odom_rf2o from those scans, wheel and visual odometry whose errors grow with distance and rotation. "
            "Recorded in the scenario. Default: the abstract pose sensors.",
            show_default=False,
        ),
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing output.")] = False,
) -> None:
    """Simulate a closed-loop run (plant, sensors, EKF, controller) and write it as an ordinary ROS 2 log."""
    from cli.progress import progress
    from ddr_replay import pipeline
    from ddr_replay.checks import option
    from ddr_replay.simulation.simulator import MAX_DURATION_S

    option(duration, "--duration", low=0, low_open=True, high=MAX_DURATION_S)
    option(seed, "--seed", low=0, high=2**63 - 1, integer=True)
    if eta is not None:
        option(eta, "--eta", low=0)
    with progress(1000, f"simulating {duration:g} s", quiet=State.quiet) as bar:
        done = [0]

        def report(fraction: float) -> None:
            step = int(fraction * 1000)
            bar.advance(step - done[0])
            done[0] = step

        summary = pipeline.simulate(
            output,
            preset=preset,
            controller=controller,
            eta=eta,
            floor=floor,
            duration_s=duration,
            seed=seed,
            storage=storage,
            vo_failures=vo_failure or (),
            overrides=pipeline.parse_sets(set_ or []),
            trajectory=trajectory,
            delays=delay or (),
            room=room,
            force=force,
            progress=report,
        )
    if not State.quiet:
        print(
            f"wrote {summary['messages']} messages to {summary['path']} ({storage}); "
            f"replay it with: ddr-replay control {summary['path']}",
            file=sys.stderr,
        )


MAX_WORKERS = 1024  # processes of `run` / `sweep --workers`

SteadyFrom = Annotated[float | None, typer.Option("--steady-from", help="Window start, s from the controller start.")]
SteadyTo = Annotated[float | None, typer.Option("--steady-to", help="Window end, s from the controller start.")]
Laps = Annotated[float | None, typer.Option("--laps", help="Drop this many revolutions of the reference.")]
AutoWindow = Annotated[
    bool, typer.Option("--auto-window", help="Start when the position error settles (rule in the docs).")
]
StateSrc = Annotated[str, typer.Option("--state", help="fused (EKF), wheel_odom, ground_truth, or a topic.")]
VelErr = Annotated[str, typer.Option("--velocity-error", help="inner (v - v_c, the paper's) or feedforward (v - v_d).")]
FailIf = Annotated[
    list[str] | None,
    typer.Option("--fail-if", help='Exit 1 when a metric breaks a bound: "E_x>0.05" (repeatable).', show_default=False),
]


def _gates(fail_if: list[str] | None, values: dict[str, float | None]) -> None:
    from cli.errors import fail
    from ddr_replay.metrics.gates import parse_gate

    # Gate.failed reports a None (not measured) value as a failure; its signature says float only.
    numbers = cast(dict[str, float], values)
    failures = [r for g in (parse_gate(t) for t in fail_if or []) if (r := g.failed(numbers))]
    if failures:
        raise fail("gate failed: " + "; ".join(failures), code=1)


@app.command()
@handles_errors
def metrics(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="The run to measure.")],
    state: StateSrc = "fused",
    steady_from: SteadyFrom = None,
    steady_to: SteadyTo = None,
    laps: Laps = None,
    auto_window: AutoWindow = False,
    velocity_error: VelErr = "inner",
    alignment: Annotated[
        str,
        typer.Option(
            "--align", help="Estimation errors: none, origin, se3 (Umeyama) or se2 (in the xy plane: projected first)."
        ),
    ] = "none",
    association: Annotated[
        str, typer.Option("--associate", help="interpolate ground truth, or nearest within --tolerance.")
    ] = "interpolate",
    tolerance: Annotated[float, typer.Option("--tolerance", help="Nearest association tolerance (s).")] = 0.02,
    max_gap: Annotated[
        float | None,
        typer.Option(
            "--max-gap",
            help="Interpolation never bridges a ground-truth gap longer than this (s; default 3 periods of the "
            "sparser source).",
        ),
    ] = None,
    reference: Annotated[
        str | None,
        typer.Option(
            "--reference",
            help="circle:cx,cy,r,omega | file:PATH | topic:/x | fit. "
            + FIT_HELP
            + " (the tracking metrics are skipped).",
        ),
    ] = None,
    truth: Annotated[
        str | None,
        typer.Option("--truth", help="Pose topic to take estimation errors against (default: the ground_truth role)."),
    ] = None,
    preset: Annotated[
        str | None, typer.Option("--preset", help="Controller preset (default: the log's scenario).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as JSON.")] = False,
    fail_if: FailIf = None,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
) -> None:
    """Steady-state tracking errors (the paper's Table I rows) and, with ground truth, estimation errors."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.checks import metric_options
    from ddr_replay.logs.roles import parse_role_overrides

    metric_options(
        dict(
            steady_from=steady_from,
            steady_to=steady_to,
            laps=laps,
            velocity_error=velocity_error,
            alignment=alignment,
            association=association,
            tolerance_s=tolerance,
            max_gap_s=max_gap,
        )
    )
    result = pipeline.metrics(
        log,
        state=state,
        steady_from=steady_from,
        steady_to=steady_to,
        laps=laps,
        auto_window=auto_window,
        velocity_error=velocity_error,
        association=association,
        tolerance_s=tolerance,
        alignment=alignment,
        max_gap_s=max_gap,
        reference=reference,
        truth=truth,
        preset=preset,
        roles=parse_role_overrides(role or []),
        options=_read_options(distro, msg_path, salvage, time_offset),
    )
    if as_json:
        print(jsonio.dumps(result, indent=2))
    else:
        render.metrics_summary(result)
    untracked = [s for s in result.get("skipped", []) if s.startswith("tracking metrics")]
    if fail_if and untracked:
        from cli.errors import fail

        raise fail(f"--fail-if: no tracking metric to check: {untracked[0]}")
    _gates(fail_if, {k: v for k, v in result.items() if v is None or isinstance(v, float)})


@app.command()
@handles_errors
def table(
    baseline: Annotated[
        str, typer.Argument(metavar="BASELINE", help="Baseline run(s): a log, a folder of logs, or LOG,LOG,...")
    ],
    candidate: Annotated[str, typer.Argument(metavar="CANDIDATE", help="Candidate run(s), the same way.")],
    label_baseline: Annotated[str, typer.Option("--label-baseline", help="Column title of the baseline.")] = "FBL",
    label_candidate: Annotated[
        str, typer.Option("--label-candidate", help="Column title of the candidate.")
    ] = "Intelligent",
    fmt: Annotated[str, typer.Option("--format", help="markdown, csv, latex or json.")] = "markdown",
    state: StateSrc = "fused",
    steady_from: SteadyFrom = None,
    steady_to: SteadyTo = None,
    laps: Laps = None,
    auto_window: AutoWindow = False,
    velocity_error: VelErr = "inner",
    fail_if: FailIf = None,
) -> None:
    """The paper's Table I: steady-state RMSE of baseline and candidate, and the change in %."""
    from ddr_replay import pipeline
    from ddr_replay.checks import metric_options
    from ddr_replay.errors import UsageError
    from ddr_replay.logs.detect import expand_logs
    from ddr_replay.metrics.table import FORMATS, render

    if fmt not in FORMATS:
        raise UsageError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    metric_options(dict(steady_from=steady_from, steady_to=steady_to, laps=laps, velocity_error=velocity_error))
    sides = []
    for arg in (baseline, candidate):
        runs, notes = expand_logs([Path(p) for p in arg.split(",") if p])
        for note in notes:
            print(f"ddr-replay: note: {note}", file=sys.stderr)
        sides.append(runs)
    result = pipeline.table(
        sides[0],
        sides[1],
        labels=(label_baseline, label_candidate),
        state=state,
        steady_from=steady_from,
        steady_to=steady_to,
        laps=laps,
        auto_window=auto_window,
        velocity_error=velocity_error,
    )
    sys.stdout.write(render(result, fmt))
    _gates(fail_if, {r["metric"]: r["candidate"] for r in result["rows"]})


@app.command()
@handles_errors
def view(
    log: Annotated[Path, typer.Argument(metavar="LOG|RUN_DIR", help="A log, or a `ddr-replay run` output folder.")],
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the recording to FILE.rrd (no viewer needed).")
    ] = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open the native Rerun viewer (needs a display).")] = False,
    serve: Annotated[bool, typer.Option("--serve", help="Serve the web viewer on localhost.")] = False,
    port: Annotated[int, typer.Option("--port", help="Web viewer port for --serve.")] = 9090,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --save file.")] = False,
    ekf_config: Annotated[
        Path | None, typer.Option("--ekf-config", help="EKF configuration (default: the paper preset).")
    ] = None,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
) -> None:
    """The whole run in the Rerun viewer: paths, the fused estimate, errors, commands, innovations."""
    import os
    import shutil
    import subprocess

    from ddr_replay import pipeline
    from ddr_replay.checks import option
    from ddr_replay.errors import UsageError
    from ddr_replay.logs.roles import parse_role_overrides

    option(port, "--port", low=0, high=65535, integer=True)
    if not (save or spawn or serve):
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            spawn = True
        else:
            raise UsageError("no display here: write the recording with --save FILE.rrd, or use --serve")
    result = pipeline.view(
        log,
        save=save,
        force=force,
        ekf_config=ekf_config,
        roles=parse_role_overrides(role or []),
        options=_read_options(distro, msg_path, salvage, time_offset),
    )
    rrd = result["path"]
    if save and not State.quiet:
        print(f"wrote {rrd}; open it with: rerun {rrd}", file=sys.stderr)
    viewer = shutil.which("rerun")
    if (spawn or serve) and viewer is None:
        raise UsageError("the rerun viewer is not on PATH (it comes with rerun-sdk)")
    if spawn:
        assert viewer is not None  # (checked above)
        subprocess.Popen([viewer, rrd])  # the viewer of the installed rerun-sdk
    if serve:
        assert viewer is not None  # (checked above)
        web_port, grpc_port = port or _free_port(), _free_port()
        # The web viewer's own address shows Rerun's welcome screen; ?url= names the gRPC proxy that
        # serves the recording, so this address opens it.
        print(f"serving the recording on {serve_url(web_port, grpc_port)} (Ctrl-C to stop)", file=sys.stderr)
        _serve_until_stopped(
            [
                viewer,
                "--serve-web",
                "--bind",
                "127.0.0.1",
                "--web-viewer-port",
                str(web_port),
                "--port",
                str(grpc_port),
                rrd,
            ]
        )


def _serve_until_stopped(cmd: list[str]) -> None:
    """Run the viewer's server in a process group of its own, and end the whole group when this command
    ends (Ctrl-C, SIGTERM, an error): rerun's launcher script starts the native server as a child, which
    killing the launcher alone would leave running."""
    import os
    import signal
    import subprocess
    import time

    proc = subprocess.Popen(cmd, start_new_session=True)  # the viewer of the installed rerun-sdk
    try:
        proc.wait()
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):  # the whole group: the launcher and the server it started
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                proc.poll()  # reap the launcher, so that a zombie does not keep the group alive
                try:
                    os.killpg(proc.pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.05)
            else:
                continue
            break


def serve_url(web_port: int, grpc_port: int) -> str:
    """The address that opens the served recording in the web viewer (rerun-sdk 0.41's form)."""
    from urllib.parse import quote

    return f"http://127.0.0.1:{web_port}/?url={quote(f'rerun+http://127.0.0.1:{grpc_port}/proxy', safe='')}"


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@app.command()
@handles_errors
def figures(
    logs: Annotated[list[Path], typer.Argument(metavar="LOG|RUN_DIR...", help="One run, or two to show side by side.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the figures.")],
    fmt: Annotated[str, typer.Option("--format", help="png or pdf.")] = "png",
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing figures.")] = False,
) -> None:
    """The paper's figures as static images: trajectory against the reference, velocity errors."""
    from ddr_replay import pipeline

    written = pipeline.figures(logs, output, fmt=fmt, force=force)
    if not State.quiet:
        for path in written:
            print(f"wrote {path}", file=sys.stderr)


@app.command()
@handles_errors
def run(
    logs: Annotated[
        list[Path], typer.Argument(metavar="LOG...", help="Logs, or folders of logs (several run in parallel).")
    ],
    config: Annotated[
        Path | None, typer.Option("--config", help="Run configuration (TOML/YAML, or a run's config.json).")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Output folder (default: ./ddr-replay-runs[/LOG]).")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite files in a non-empty output folder.")] = False,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Parallel processes for several logs (default: the cores).")
    ] = None,
    reference: Annotated[
        str | None,
        typer.Option(
            "--reference",
            help="circle:cx,cy,r,omega | file:PATH | topic:/x | fit. "
            + FIT_HELP
            + " (the re-simulation and tracking metrics are skipped).",
        ),
    ] = None,
    truth: Annotated[str | None, typer.Option("--truth", help="Pose topic to take estimation errors against.")] = None,
    ekf_config: Annotated[
        Path | None, typer.Option("--ekf-config", help="EKF configuration file (robot_localization or native).")
    ] = None,
    ekf_preset: Annotated[
        str | None, typer.Option("--ekf-preset", help="EKF preset (default: the log's, else paper).")
    ] = None,
    recording: Annotated[bool, typer.Option("--recording/--no-recording", help="Write replay.rrd.")] = True,
    figures_: Annotated[bool, typer.Option("--figures/--no-figures", help="Write the figures.")] = True,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
    sync: Annotated[
        bool,
        typer.Option(
            "--sync",
            help="Estimate the sensors' time offsets first (as `ddr-replay sync`) and apply the observable ones; "
            "report.md shows the table.",
        ),
    ] = False,
    no_scan_odom: Annotated[
        bool,
        typer.Option(
            "--no-scan-odom",
            help="Do not derive lidar odometry from a LaserScan topic when the log has no lidar odometry.",
        ),
    ] = False,
) -> None:
    """The whole way: read, EKF, controller re-simulation, metrics, recording, figures, report.md."""
    import dataclasses

    from cli.progress import progress
    from ddr_replay import pipeline
    from ddr_replay.checks import option
    from ddr_replay.logs.detect import expand_logs
    from ddr_replay.logs.roles import parse_role_overrides
    from ddr_replay.outputs import output_dir

    if workers is not None:
        option(workers, "--workers", low=1, high=MAX_WORKERS, integer=True)
    if reference is not None:
        pipeline.parse_reference(reference)
    paths, notes = expand_logs(logs)
    for note in notes:
        print(f"ddr-replay: note: {note}", file=sys.stderr)
    cfg = pipeline.load_run_config(config)
    changes: dict[str, Any] = {"recording": recording, "figures": figures_}
    for key, value in (("reference", reference), ("truth", truth), ("ekf_preset", ekf_preset)):
        if value is not None:
            changes[key] = value
    if ekf_config is not None:
        changes.update(ekf_config=str(ekf_config), ekf_inline=None)
    if sync:
        changes["sync"] = True
    if no_scan_odom:
        changes["scan_odom"] = False
    cfg = dataclasses.replace(cfg, **changes)
    options = _read_options(
        distro, msg_path, salvage or cfg.salvage, time_offset
    )  # a salvaged run's config.json asks for it
    overrides = parse_role_overrides(role or [])
    root = output or Path("ddr-replay-runs")
    if len(paths) == 1:
        out = output or root / paths[0].name.removesuffix(".mcap").removesuffix(".bag")
        writing = output_dir(out, inputs=[*logs, *paths], force=force, command="run", markers=("report.md",))
        stages = ("reading", "EKF", "controller", "metrics", "recording", "figures", "writing")
        with writing, progress(len(stages), paths[0].name, quiet=State.quiet) as bar:

            def stage(name: str) -> None:
                bar.describe(f"{paths[0].name}: {name}")
                bar.advance()

            summary = pipeline.run_one(paths[0], out, cfg, options=options, roles=overrides, stage=stage)
        if not State.quiet:
            for item in summary["skipped"]:
                print(f"ddr-replay: skipped: {item}", file=sys.stderr)
            print(f"wrote {out}/report.md (and {', '.join(sorted(summary['files'].values()))})", file=sys.stderr)
        return
    writing = output_dir(
        root, inputs=[*logs, *paths], force=force, command="run", markers=("summary.md", "summary.json")
    )
    with writing, progress(len(paths), f"{len(paths)} logs", quiet=State.quiet) as bar:
        result = pipeline.run_many(
            paths, root, cfg, workers=workers, options=options, roles=overrides, done=lambda _r: bar.advance()
        )
    failed = [r for r in result["runs"] if r["error"]]
    if not State.quiet:
        print(
            f"wrote {root}/summary.md ({len(paths) - len(failed)} of {len(paths)} logs, {result['workers']} processes)",
            file=sys.stderr,
        )
    if failed:
        from cli.errors import fail

        raise fail("; ".join(f"{Path(r['log']).name}: {r['error']}" for r in failed))


@app.command()
@handles_errors
def sweep(
    logs: Annotated[list[Path], typer.Argument(metavar="LOG...", help="Logs, or folders of logs.")],
    grid: Annotated[Path, typer.Option("--grid", help="Grid file (YAML or TOML): parameters and their values.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder (a rerun resumes it).")] = Path(
        "ddr-replay-sweep"
    ),
    workers: Annotated[int | None, typer.Option("--workers", help="Local processes (default: the cores).")] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler, tcp://host:8786 (or $DDR_REPLAY_SCHEDULER).")
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="Base run configuration, as for run.")] = None,
    retry_failed: Annotated[
        bool, typer.Option("--retry-failed", help="Run again the tasks recorded as failed.")
    ] = False,
    force: Annotated[bool, typer.Option("--force", help="Write into a non-empty folder that holds no sweep.")] = False,
    json_: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
) -> None:
    """Parameter sweeps: every (log, grid point) is one task; one tidy table of parameters and metrics."""
    import contextlib

    from cli.progress import progress
    from ddr_replay import pipeline
    from ddr_replay.batch.executors import SCHEDULER_ENV, check_scheduler
    from ddr_replay.checks import option
    from ddr_replay.logs.roles import parse_role_overrides

    if workers is not None:
        option(workers, "--workers", low=1, high=MAX_WORKERS, integer=True)
    if scheduler or os.environ.get(SCHEDULER_ENV):
        check_scheduler(scheduler or os.environ[SCHEDULER_ENV])
    base = pipeline.load_run_config(config)
    options = _read_options(distro, msg_path, False)
    with contextlib.ExitStack() as stack:
        bars = []  # the bar opens once the sweep knows how many tasks are left

        def planned(total: int, todo: int) -> None:
            if total > todo and not State.quiet:
                print(f"ddr-replay: resuming: {total - todo} of {total} tasks already done", file=sys.stderr)
            bars.append(stack.enter_context(progress(todo, f"sweep ({todo} tasks)", quiet=State.quiet)))

        summary = pipeline.sweep(
            logs,
            grid,
            output,
            base=base,
            workers=workers,
            scheduler=scheduler,
            retry_failed=retry_failed,
            force=force,
            options=options,
            roles=parse_role_overrides(role or []),
            planned=planned,
            done=lambda _row: bars[0].advance(),
        )
    if not State.quiet:
        for note in summary["notes"]:
            print(f"ddr-replay: note: {note}", file=sys.stderr)
    if json_:
        print(jsonio.dumps(summary, indent=2, default=str))
    elif not State.quiet:
        best = summary["ranking"][0] if summary["ranking"] else None
        print(
            f"{summary['tasks']} tasks ({summary['ran']} run on {summary['executor']}, {summary['resumed']} resumed, "
            f"{summary['failed']} failed) in {summary['elapsed_s']:.1f} s; wrote {output}/results.parquet and "
            "summary.md",
            file=sys.stderr,
        )
        if best and best["mean"] is not None:
            print(f"best by {summary['rank']}: {jsonio.dumps(best['point'])} ({best['mean']:.4f})", file=sys.stderr)


from cli import evaluate as _evaluate  # noqa: E402  (their own module: evo's many options)
from cli import scan_odom as _scan_odom  # noqa: E402
from cli import sync as _sync  # noqa: E402
from cli import tune as _tune  # noqa: E402

app.command(name="ape")(_evaluate.ape)
app.command(name="rpe")(_evaluate.rpe)
app.command(name="tune")(_tune.tune)
app.command(name="scan-odom")(_scan_odom.scan_odom)
app.command(name="sync")(_sync.sync)

GLOBAL_FLAGS = {"-q", "--quiet", "-v", "--verbose", "-vv"}


def global_flags_first(args: list[str]) -> list[str]:
    """-q / -v are options of the app, but users put them after the command too."""
    cut = args.index("--") if "--" in args else len(args)
    head, tail = args[:cut], args[cut:]
    return [a for a in head if a in GLOBAL_FLAGS] + [a for a in head if a not in GLOBAL_FLAGS] + tail


def main() -> None:
    """Console-script entry point."""
    from cli.errors import install_signal_handlers

    install_signal_handlers()
    app(args=global_flags_first(sys.argv[1:]), prog_name="ddr-replay")


if __name__ == "__main__":
    main()
