"""``ddr-replay run`` and ``ddr-replay sweep``: the whole chain on logs, and parameter sweeps over it."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from cli.errors import handles_errors
from cli.options import (
    FIT_HELP,
    MAX_WORKERS,
    DistroOpt,
    MsgPathOpt,
    NoScanOdomOpt,
    RoleOpt,
    SalvageOpt,
    State,
    StaticTfOpt,
    TimeOffsetOpt,
    _read_options,
)
from ddr_replay import jsonio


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
    no_scan_odom: NoScanOdomOpt = False,
    static_tf: StaticTfOpt = None,
) -> None:
    """The whole way: read, EKF, controller re-simulation, metrics, recording, figures, report.md."""
    import dataclasses

    from cli.progress import progress
    from ddr_replay import pipeline
    from ddr_replay.checks import option
    from ddr_replay.errors import UsageError
    from ddr_replay.outputs import output_dir
    from ddr_replay.pipeline import expand_logs, parse_role_overrides

    if workers is not None:
        option(workers, "--workers", low=1, high=MAX_WORKERS, integer=True)
    if reference is not None:
        pipeline.parse_reference(reference)
    paths, notes = expand_logs(logs)
    for note in notes:
        print(f"ddr-replay: note: {note}", file=sys.stderr)
    cfg = pipeline.load_run_config(config)
    changes: dict[str, Any] = {"recording": recording, "figures": figures_}
    for key, value in (("reference", reference), ("truth", truth)):
        if value is not None:
            changes[key] = value
    # the command line's EKF replaces whatever EKF the configuration names (its [ekf] table included)
    if ekf_config is not None and ekf_preset is not None:
        raise UsageError("give either `ekf_config` FILE or `ekf_preset` NAME, not both")
    if ekf_config is not None:
        changes.update(ekf_config=str(ekf_config), ekf_preset=None, ekf_inline=None)
    if ekf_preset is not None:
        changes.update(ekf_preset=ekf_preset, ekf_config=None, ekf_inline=None)
    if sync:
        changes["sync"] = True
    if no_scan_odom:
        changes["scan_odom"] = False
    cfg = dataclasses.replace(cfg, **changes)
    if static_tf:  # after the configuration's: for the same two frames the command line's wins
        cfg = dataclasses.replace(cfg, static_tfs=(*cfg.static_tfs, *static_tf))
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
        for warning in (summary["ekf"] or {}).get("warnings", []):  # (-q too, as ekf)
            print(f"ddr-replay: warning: {warning}", file=sys.stderr)
        if not State.quiet:
            from cli.flags import as_flags

            for item in summary["skipped"]:
                print(f"ddr-replay: skipped: {as_flags(item, run)}", file=sys.stderr)
            others = sorted(f for f in summary["files"].values() if f != "report.md")
            print(f"wrote {out}/report.md (and {', '.join(others)})", file=sys.stderr)
        return
    writing = output_dir(
        root, inputs=[*logs, *paths], force=force, command="run", markers=("summary.md", "summary.json")
    )
    with writing, progress(len(paths), f"{len(paths)} logs", quiet=State.quiet) as bar:
        result = pipeline.run_many(
            paths, root, cfg, workers=workers, options=options, roles=overrides, done=lambda _r: bar.advance()
        )
    failed = [r for r in result["runs"] if r["error"]]
    for r in result["runs"]:  # (-q too, as for one log)
        for warning in r.get("warnings", []):
            print(f"ddr-replay: warning: {Path(r['log']).name}: {warning}", file=sys.stderr)
    if not State.quiet:
        print(
            f"wrote {root}/summary.md ({len(paths) - len(failed)} of {len(paths)} logs, {result['workers']} processes)",
            file=sys.stderr,
        )
    if failed:
        from cli.errors import fail

        raise fail("; ".join(f"{Path(r['log']).name}: {r['error']}" for r in failed))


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
    from ddr_replay.checks import option
    from ddr_replay.pipeline import SCHEDULER_ENV, check_scheduler, parse_role_overrides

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
    if summary["failed"]:  # as `run` does: a sweep whose tasks failed is not a success, even under -q
        from cli.errors import fail
        from cli.flags import as_flags

        first = as_flags(str(summary["first_error"]), sweep)  # the library's names, as this command spells them
        raise fail(
            f"{summary['failed']} of {summary['tasks']} tasks failed, e.g. {first} (the others' "
            f"results are in {output}; --retry-failed runs the failed ones again)"
        )
