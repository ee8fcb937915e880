"""``ddr-replay tune``: the EKF's noise settings searched offline, written as a robot_localization file."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import (
    MAX_WORKERS,
    DistroOpt,
    MsgPathOpt,
    NoScanOdomOpt,
    RoleOpt,
    SalvageOpt,
    StaticTfOpt,
    TimeOffsetOpt,
)


@handles_errors
def tune(
    logs: Annotated[
        list[Path],
        typer.Argument(metavar="LOG...", help="Training logs, or folders of logs (the objective is their mean)."),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Output folder (a rerun with the same settings resumes it).")
    ],
    truth: Annotated[
        str | None, typer.Option("--truth", help="Pose topic of ground truth (default: the log's ground_truth role).")
    ] = None,
    ekf_config: Annotated[
        Path | None, typer.Option("--ekf-config", help="Starting EKF configuration (robot_localization or native).")
    ] = None,
    ekf_preset: Annotated[
        str | None, typer.Option("--ekf-preset", help="Starting EKF preset (default: the log's, else paper).")
    ] = None,
    params: Annotated[
        list[str] | None,
        typer.Option(
            "--params",
            help="NAME[=LOW:HIGH], repeatable: process_noise.STATE[+STATE], initial_covariance.STATE, "
            "sensor.NAME.covariance_scale, sensor.NAME.rejection_threshold (default: what matters for the "
            "fused state).",
            show_default=False,
        ),
    ] = None,
    objective: Annotated[
        str | None,
        typer.Option(
            "--objective",
            help="ape, rpe (need ground truth), nis or nll (innovations only). Default: ape with ground truth, else "
            "nis.",
        ),
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", help="Configurations to try (the first is the starting one).")
    ] = 100,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the sampler (same seed, same search).")] = 0,
    workers: Annotated[int | None, typer.Option("--workers", help="Local processes (default: the cores).")] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler, tcp://host:8786 (or $DDR_REPLAY_SCHEDULER).")
    ] = None,
    holdout: Annotated[
        list[Path] | None,
        typer.Option(
            "--holdout",
            help="Hold-out log (repeatable): evaluated before and after, never used to choose.",
            show_default=False,
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option("--force", help="Tune anew in a folder holding another tune or other files.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
    static_tf: StaticTfOpt = None,
    no_scan_odom: NoScanOdomOpt = False,
) -> None:
    """Search the EKF's process noise, sensor covariance scales (and more) for the lowest APE, RPE or innovation
    inconsistency."""
    from cli.options import State, _read_options
    from cli.progress import progress
    from ddr_replay import jsonio
    from ddr_replay.checks import option
    from ddr_replay.errors import UsageError
    from ddr_replay.pipeline import SCHEDULER_ENV, TUNE_OBJECTIVES, check_scheduler, parse_role_overrides
    from ddr_replay.pipeline import tune as run_tune
    from ddr_replay.pipeline.tuning import rate_text

    if objective is not None and objective not in TUNE_OBJECTIVES:
        raise UsageError(f"--objective {objective!r}: choose {', '.join(TUNE_OBJECTIVES)}")
    option(trials, "--trials", low=1, high=100_000, integer=True)
    option(seed, "--seed", low=0, high=2**32 - 1, integer=True)
    if workers is not None:
        option(workers, "--workers", low=1, high=MAX_WORKERS, integer=True)
    if scheduler or os.environ.get(SCHEDULER_ENV):
        check_scheduler(scheduler or os.environ[SCHEDULER_ENV])
    with progress(trials, f"tune ({trials} trials)", quiet=State.quiet) as bar:
        summary = run_tune(
            logs,
            output,
            truth=truth,
            ekf_config=ekf_config,
            ekf_preset=ekf_preset,
            params=params or (),
            objective=objective,
            trials=trials,
            seed=seed,
            workers=workers,
            scheduler=scheduler,
            holdout=holdout or (),
            force=force,
            options=_read_options(distro, msg_path, salvage, time_offset),
            roles=parse_role_overrides(role or []),
            static_tfs=static_tf or (),
            scan_odom=not no_scan_odom,
            done=lambda _r: bar.advance(),
        )
    if as_json:
        print(jsonio.dumps(summary, indent=2))
    elif not State.quiet:
        print(
            f"{summary['objective']}: {summary['before']:.6g} -> {summary['after']:.6g} on the training logs "
            f"({summary['trials']} trials, {rate_text(summary)}); wrote {output}/tuned.yaml, "
            "tuned_native.yaml and report.md",
            file=sys.stderr,
        )
        for item in summary["driver_changes"]:
            print(f"ddr-replay: note: robot_localization cannot express: {item}", file=sys.stderr)
