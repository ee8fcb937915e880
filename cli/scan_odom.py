"""``ddr-replay scan-odom``: lidar odometry from a log's LaserScan topic."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import DistroOpt, MsgPathOpt, SalvageOpt, StaticTfOpt


@handles_errors
def scan_odom(
    log: Annotated[Path, typer.Argument(help="The log (rosbag2 folder or file, MCAP, ROS 1 bag).")],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            help="Trajectory file to write (TUM unless --format says otherwise or it ends in .csv / .parquet).",
        ),
    ],
    scan: Annotated[
        str | None, typer.Option("--scan", help="LaserScan topic (default: /scan, else the first LaserScan topic).")
    ] = None,
    fmt: Annotated[str | None, typer.Option("--format", help="tum, csv or parquet.")] = None,
    write_log: Annotated[
        Path | None,
        typer.Option(
            "--write-log", help="Also write a copy of the log with the odometry as --topic (an MCAP rosbag2 folder)."
        ),
    ] = None,
    topic: Annotated[str, typer.Option("--topic", help="Topic name of the odometry in --write-log.")] = "/odom_scan",
    base_frame: Annotated[
        str, typer.Option("--base-frame", help="The robot frame whose motion is estimated.")
    ] = "base_link",
    world_frame: Annotated[
        str, typer.Option("--world-frame", help="frame_id of the odometry (its origin: the first scan's base pose).")
    ] = "odom",
    static_tf: StaticTfOpt = None,
    time: Annotated[
        str, typer.Option("--time", help="Order and stamp by header (the scan's stamp) or log (receive) time.")
    ] = "header",
    map_scans: Annotated[
        int,
        typer.Option(
            "--map-scans",
            help="Register against the last N scans only (1: scan-to-scan, as RF2O; 0: the local map of every "
            "scan within range, KISS-ICP's).",
        ),
    ] = 0,
    force: Annotated[bool, typer.Option("--force", help="Replace the outputs if they exist.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as one JSON object.")] = False,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
) -> None:
    """Lidar odometry from raw scans: scan-to-local-map registration (KISS-ICP's recipe, in 2-D)."""
    from cli.options import State, _read_options
    from ddr_replay import jsonio
    from ddr_replay.pipeline import scan_odom as run

    summary = run(
        log,
        output,
        scan=scan,
        fmt=fmt,
        write_log=write_log,
        topic=topic,
        base_frame=base_frame,
        world_frame=world_frame,
        static_tfs=static_tf or [],
        time=time,
        map_scans=map_scans,
        force=force,
        options=_read_options(distro, msg_path, salvage),
    )
    if as_json:
        print(jsonio.dumps(summary, indent=2))
    elif not State.quiet:
        print(
            f"{summary['topic']}: {summary['matched']} of {summary['scans']} scans matched "
            f"({summary['failed']} failed, {summary['skipped']} skipped, {summary['gaps']} gaps); "
            f"path {summary['path_length_m']:.3f} m in {summary['elapsed_s']:.2f} s",
            file=sys.stderr,
        )
        for key, path in summary["outputs"].items():
            if key != "format":
                print(f"  wrote {key}: {path}", file=sys.stderr)
    for warning in summary["warnings"]:  # (-q too: the path printed is not to be trusted)
        print(f"ddr-replay: warning: {summary['topic']}: {warning}", file=sys.stderr)
