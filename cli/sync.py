"""``ddr-replay sync``: each sensor's time offset against the wheel odometry, estimated from the log."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import DistroOpt, MsgPathOpt, RoleOpt, SalvageOpt, TimeOffsetOpt

SYNC_HELP = (
    "Estimate each sensor's time offset against a reference (default: the wheel odometry) by cross-correlating "
    "yaw rates: a gyro, a twist, or poses differentiated (Odometry with an all-zero twist, PoseStamped, a TF chain "
    "/tf:PARENT.CHILD given with --topics). Both rates are resampled on a 2 ms grid and band-passed (changes between "
    "0.1 s and 8 s), the peak of the normalised correlation within --max-offset is refined by a parabola, and the "
    "standard error is a 10-block jackknife. offset_s > 0: the topic's stamps are late; undo it with "
    "--time-offset TOPIC=offset_s (run --sync does). An offset is printed only when observable: band-passed yaw-rate "
    "std >= 0.01 rad/s (a straight run or a steady turn is not), peak correlation >= 0.8, no other peak reaching 90 % "
    "of it, not at the search bound, standard error <= 20 ms; otherwise 'not observable' and why. Also the receive "
    "latency (log time - header stamp: median, 95th percentile) and the clock of each topic's stamps."
)


def _fmt_ms(v) -> str:
    return "-" if v is None else f"{v * 1000:+.2f}"


@handles_errors
def sync(
    log: Annotated[Path, typer.Argument(metavar="LOG", help="The log.")],
    reference: Annotated[
        str | None, typer.Option("--reference", help="Reference topic (default: the wheel_odom role).")
    ] = None,
    topics: Annotated[
        list[str] | None,
        typer.Option(
            "--topics",
            help="Topics to compare (repeatable, or comma-separated; default: every Imu, Odometry, TwistStamped, "
            "PoseStamped topic). A TF chain: /tf:PARENT.CHILD.",
            show_default=False,
        ),
    ] = None,
    max_offset: Annotated[float, typer.Option("--max-offset", help="Largest offset searched (s).")] = 0.5,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as one JSON object.")] = False,
    time_offset: TimeOffsetOpt = None,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
) -> None:
    from cli.options import _read_options
    from ddr_replay import jsonio
    from ddr_replay.pipeline import parse_role_overrides
    from ddr_replay.pipeline import sync as run_sync

    named = [t.strip() for value in topics or () for t in value.split(",") if t.strip()]  # /imu,/odom: two
    if topics and not named:  # an empty value is a mistake, never "every topic"
        from ddr_replay.errors import UsageError

        raise UsageError(f"--topics {','.join(topics)!r}: names no topic")
    result = run_sync(
        log,
        reference=reference,
        topics=named,
        max_offset=max_offset,
        roles=parse_role_overrides(role or []),
        options=_read_options(distro, msg_path, salvage, time_offset),
    )
    if as_json:
        print(jsonio.dumps(result, indent=2))
        return
    print(
        f"{result['log']}: offsets against {result['reference']} (> 0: stamps late; apply with --time-offset TOPIC=S)"
    )
    rows = [("topic", "method", "offset ms", "+- ms", "corr", "latency ms (median / p95)", "clock / why not")]
    for r in result["topics"]:
        lat = r["latency_s"]
        latency = "-" if lat["median"] is None else f"{lat['median'] * 1000:.1f} / {lat['p95'] * 1000:.1f}"
        offset = (
            "reference" if r.get("reference") else (_fmt_ms(r["offset_s"]) if r["observable"] else "not observable")
        )
        corr = "-" if r["correlation"] is None else f"{r['correlation']:.3f}"
        note = r["clock"] if r["observable"] else f"{r['reason']}; clock {r['clock']}"
        rows.append(
            (
                r["topic"],
                r["method"],
                offset,
                "-" if r["std_s"] is None or r.get("reference") else f"{r['std_s'] * 1000:.2f}",
                corr,
                latency,
                note,
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row[:-1], widths, strict=True)) + "  " + row[-1])


sync.__doc__ = SYNC_HELP
