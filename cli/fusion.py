"""``ddr-replay ekf``: robot_localization's EKF re-run on a log."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import (
    DistroOpt,
    MsgPathOpt,
    NoScanOdomOpt,
    RoleOpt,
    SalvageOpt,
    StaticTfOpt,
    TimeOffsetOpt,
    TimeOpt,
    _read_options,
)
from ddr_replay import jsonio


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
    static_tf: StaticTfOpt = None,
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
    no_scan_odom: NoScanOdomOpt = False,
) -> None:
    """Re-run robot_localization's EKF on a log, configured by its own YAML, a native file or a preset."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.pipeline import parse_role_overrides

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
    for warning in summary["warnings"]:  # (-q and --json too: the fused numbers are not what they seem)
        print(f"ddr-replay: warning: {warning}", file=sys.stderr)
