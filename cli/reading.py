"""``ddr-replay info`` and ``ddr-replay export``: what a log holds, and its topics as tables."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import (
    DistroOpt,
    MsgPathOpt,
    ProfileOpt,
    RoleOpt,
    SalvageOpt,
    State,
    TimeOpt,
    _read_options,
)
from ddr_replay import jsonio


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
    from ddr_replay.pipeline import expand_logs, parse_role_overrides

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
