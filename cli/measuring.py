"""``ddr-replay metrics`` and ``ddr-replay table``: the paper's tracking errors of a run, and its Table I."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, cast

import typer

from cli.errors import handles_errors
from cli.options import (
    FIT_HELP,
    DistroOpt,
    MsgPathOpt,
    NoScanOdomOpt,
    RoleOpt,
    SalvageOpt,
    StaticTfOpt,
    TimeOffsetOpt,
    _read_options,
)
from ddr_replay import jsonio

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


def _parse_gates(fail_if: list[str] | None, known: tuple[str, ...]) -> list:
    """The --fail-if bounds, checked before any work (a bad one, or one on a metric the command never
    gives, is a one-line error, exit 2)."""
    from ddr_replay.errors import UsageError
    from ddr_replay.pipeline import parse_gate

    gates = [parse_gate(t) for t in fail_if or []]
    for g in gates:
        if g.metric not in known:
            raise UsageError(f"--fail-if {g.text!r}: no metric {g.metric} (metrics: {', '.join(known)})")
    return gates


def _gates(gates: list, values: dict[str, float | None]) -> None:
    from cli.errors import fail

    # Gate.failed reports a None (not measured) value as a failure; its signature says float only.
    numbers = cast(dict[str, float], values)
    failures = [r for g in gates if (r := g.failed(numbers))]
    if failures:
        raise fail("gate failed: " + "; ".join(failures), code=1)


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
    static_tf: StaticTfOpt = None,
    no_scan_odom: NoScanOdomOpt = False,
) -> None:
    """Steady-state tracking errors (the paper's Table I rows) and, with ground truth, estimation errors."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.checks import metric_options
    from ddr_replay.pipeline import GATED_METRICS, parse_role_overrides

    gates = _parse_gates(fail_if, GATED_METRICS)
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
        static_tfs=static_tf or (),
        scan_odom=not no_scan_odom,
    )
    from cli.flags import as_flags

    result["skipped"] = [as_flags(s, metrics) for s in result.get("skipped", [])]  # the library's names as flags
    if as_json:
        print(jsonio.dumps(result, indent=2))
    else:
        render.metrics_summary(result)
    for warning in result.get("warnings", []):  # (-q and --json too, as ekf and run)
        print(f"ddr-replay: warning: {warning}", file=sys.stderr)
    untracked = [s for s in result.get("skipped", []) if s.startswith("tracking metrics")]
    if fail_if and untracked:
        from cli.errors import fail

        raise fail(f"--fail-if: no tracking metric to check: {untracked[0]}")
    _gates(gates, {k: v for k, v in result.items() if v is None or isinstance(v, float)})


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
    from ddr_replay.pipeline import TABLE_FORMATS, expand_logs, render_table

    if fmt not in TABLE_FORMATS:
        raise UsageError(f"--format {fmt!r}: choose one of {', '.join(TABLE_FORMATS)}")
    from ddr_replay.pipeline import TABLE_METRICS

    gates = _parse_gates(fail_if, TABLE_METRICS)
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
    sys.stdout.write(render_table(result, fmt))
    _gates(gates, {r["metric"]: r["candidate"] for r in result["rows"]})
