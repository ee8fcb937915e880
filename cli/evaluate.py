"""``ddr-replay ape`` and ``ddr-replay rpe``: trajectory errors with evo's options and numbers."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import DistroOpt as Distro
from cli.options import MsgPathOpt as MsgPath
from cli.options import NoScanOdomOpt as NoScanOdom
from cli.options import SalvageOpt as Salvage
from cli.options import StaticTfOpt as StaticTf
from cli.options import TimeOffsetOpt as TimeOffset

Inputs = Annotated[
    list[str],
    typer.Argument(
        metavar="LOG REF EST | REF_FILE EST_FILE",
        help="Two pose sources of one log (a pose topic, a TF chain /tf:PARENT.CHILD, or EKF), or two "
        "trajectory files (TUM, or the CSV / Parquet that export writes).",
    ),
]
Align = Annotated[bool, typer.Option("-a", "--align", help="SE(3) Umeyama alignment (with -s: Sim(3)).")]
Scale = Annotated[
    bool, typer.Option("-s", "--correct-scale", help="Correct the scale (with -a: Sim(3); alone: scale only).")
]
AlignOrigin = Annotated[
    bool, typer.Option("--align-origin", help="Put the first estimate pose on the first reference pose.")
]
NToAlign = Annotated[int, typer.Option("--n-to-align", help="Align with the first N associated poses only (-1: all).")]
Relation = Annotated[
    str,
    typer.Option(
        "-r",
        "--pose-relation",
        help="trans_part, rot_part, full, angle_deg, angle_rad or point_distance (rpe also: "
        "point_distance_error_ratio, in %).",
    ),
]
TMaxDiff = Annotated[float, typer.Option("--t-max-diff", help="Largest stamp difference of an associated pair (s).")]
TOffset = Annotated[float, typer.Option("--t-offset", help="Added to the estimate's stamps for the association (s).")]
TStart = Annotated[
    float | None, typer.Option("--t-start", help="Only reference poses stamped at or after this (s, their own stamps).")
]
TEnd = Annotated[float | None, typer.Option("--t-end", help="Only reference poses stamped at or before this (s).")]
Plane = Annotated[
    str | None, typer.Option("--project-to-plane", help="Project both onto xy, xz or yz after alignment.")
]
Association = Annotated[str, typer.Option("--association", help="nearest (evo's, within --t-max-diff) or interpolate.")]
MaxGap = Annotated[
    float | None,
    typer.Option(
        "--max-gap",
        help="interpolate: never across a reference gap longer than this (s; default 3 periods of the sparser source).",
    ),
]
Time = Annotated[str, typer.Option("--time", help="Stamps of log topics: header (as evo) or log (receive time).")]
EkfConfig = Annotated[Path | None, typer.Option("--ekf-config", help="EKF configuration for the EKF source.")]
EkfPreset = Annotated[str | None, typer.Option("--ekf-preset", help="EKF preset for the EKF source (default paper).")]
Role = Annotated[
    list[str] | None, typer.Option("--role", help="ROLE=TOPIC for the EKF source (repeatable).", show_default=False)
]
AsJson = Annotated[bool, typer.Option("--json", help="Print the result as one JSON object.")]
Plot = Annotated[
    Path | None,
    typer.Option(
        "--plot", help="Write a figure: error over time and the trajectories coloured by error (.png/.pdf/.svg)."
    ),
]
SaveResults = Annotated[Path | None, typer.Option("--save-results", help="Folder for result.json and errors.parquet.")]
Force = Annotated[bool, typer.Option("--force", help="Replace the files --plot and --save-results write.")]


def _run(metric: str, params: dict) -> None:
    """The command's parameters: those of ``Settings`` configure the evaluation, the rest its inputs
    and outputs."""
    import dataclasses

    from cli.options import State, _read_options
    from ddr_replay import jsonio
    from ddr_replay.pipeline import EvaluationSettings, evaluating, parse_role_overrides

    fields = {f.name for f in dataclasses.fields(EvaluationSettings)}
    settings = EvaluationSettings(**{k: v for k, v in params.items() if k in fields})
    p = params
    inputs = p["inputs"]
    ev, summary = evaluating.evaluate(
        metric,
        inputs,
        settings,
        time=p["time"],
        ekf_config=p["ekf_config"],
        ekf_preset=p["ekf_preset"],
        roles=parse_role_overrides(p["role"] or []),
        static_tfs=p["static_tf"] or (),
        scan_odom=not p["no_scan_odom"],
        options=_read_options(p["distro"], p["msg_path"], p["salvage"], p["time_offset"]) if len(inputs) == 3 else None,
    )
    files = evaluating.write_outputs(
        ev, summary, inputs, plot=p["plot"], save_results=p["save_results"], force=p["force"], command=metric
    )
    if files:
        summary["files"] = files
    if p["as_json"]:
        print(jsonio.dumps(summary, indent=2))
    else:
        _print_table(summary)
    for side in ("ref", "est"):
        if summary[side]["dropped_non_finite"] and not State.quiet:
            print(
                f"ddr-replay: note: {summary[side]['dropped_non_finite']} poses of {summary[side]['name']} hold "
                "non-finite values (NaN, inf, a zero quaternion) and were left out",
                file=sys.stderr,
            )
    if not State.quiet and summary["association"]["dropped_in_gaps"]:
        print(
            f"ddr-replay: note: {summary['association']['dropped_in_gaps']} estimate poses fell in reference gaps "
            "longer than --max-gap and were not compared",
            file=sys.stderr,
        )


_RELATION_TEXT = {
    "trans_part": "translation part",
    "rot_part": "rotation part",
    "full": "full transformation",
    "angle_deg": "rotation angle in degrees",
    "angle_rad": "rotation angle in radians",
    "point_distance": "point distance",
    "point_distance_error_ratio": "point distance error ratio",
}


def _print_table(s: dict) -> None:
    unit = f" ({s['unit']})" if s["unit"] else ""
    title = f"{s['metric'].upper()} w.r.t. {_RELATION_TEXT[s['pose_relation']]}{unit}"
    if s["metric"] == "rpe":
        st = s["settings"]
        pairs = "all" if st["all_pairs"] else "consecutive"
        title += f" for delta = {st['delta']:g} ({st['delta_unit']}) using {pairs} pairs"
    align = s["alignment"]
    how = {
        "none": "not aligned",
        "se3": "SE(3) Umeyama alignment",
        "sim3": "Sim(3) Umeyama alignment",
        "scale": "scale corrected",
        "origin": "origin alignment",
        "scale+origin": "scale corrected, then origin alignment",
    }[align["method"]]
    if align["method"] in ("sim3", "scale", "scale+origin"):
        how += f", scale {align['scale']:.6g}"
    print(title)
    print(f"  reference  {s['ref']['name']} ({s['ref']['poses']} poses)")
    print(f"  estimate   {s['est']['name']} ({s['est']['poses']} poses)")
    a = s["association"]
    print(f"  {a['pairs']} of {a['candidates']} poses associated ({a['method']}); {how}; {s['dimension']}")
    for name in ("max", "mean", "median", "min", "rmse", "sse", "std"):
        value = s[name]
        print(f"  {name:>8}  {'nan' if value is None else f'{value:.6f}'}")
    for key, path in s.get("files", {}).items():
        print(f"  wrote {key}: {path}", file=sys.stderr)


@handles_errors
def ape(
    inputs: Inputs,
    align: Align = False,
    correct_scale: Scale = False,
    align_origin: AlignOrigin = False,
    n_to_align: NToAlign = -1,
    pose_relation: Relation = "trans_part",
    t_max_diff: TMaxDiff = 0.01,
    t_offset: TOffset = 0.0,
    t_start: TStart = None,
    t_end: TEnd = None,
    project_to_plane: Plane = None,
    association: Association = "nearest",
    max_gap: MaxGap = None,
    time: Time = "header",
    ekf_config: EkfConfig = None,
    ekf_preset: EkfPreset = None,
    role: Role = None,
    as_json: AsJson = False,
    plot: Plot = None,
    save_results: SaveResults = None,
    force: Force = False,
    distro: Distro = None,
    msg_path: MsgPath = None,
    salvage: Salvage = False,
    time_offset: TimeOffset = None,
    static_tf: StaticTf = None,
    no_scan_odom: NoScanOdom = False,
) -> None:
    """Absolute pose error of an estimate against a reference, as evo_ape computes it (3-D)."""
    _run("ape", dict(locals()))


@handles_errors
def rpe(
    inputs: Inputs,
    delta: Annotated[
        float, typer.Option("--delta", help="Distance between the poses of a pair, in --delta-unit.")
    ] = 1.0,
    delta_unit: Annotated[
        str, typer.Option("--delta-unit", help="f (frames), m (metres of path), d (degrees), r (radians).")
    ] = "f",
    all_pairs: Annotated[
        bool, typer.Option("--all-pairs", help="All pairs delta apart instead of consecutive ones.")
    ] = False,
    delta_tol: Annotated[
        float, typer.Option("--delta-tol", help="Relative tolerance of delta for --all-pairs (m, d, r).")
    ] = 0.1,
    pairs_from_reference: Annotated[
        bool, typer.Option("--pairs-from-reference", help="Choose the pairs on the reference's poses.")
    ] = False,
    align: Align = False,
    correct_scale: Scale = False,
    align_origin: AlignOrigin = False,
    n_to_align: NToAlign = -1,
    pose_relation: Relation = "trans_part",
    t_max_diff: TMaxDiff = 0.01,
    t_offset: TOffset = 0.0,
    t_start: TStart = None,
    t_end: TEnd = None,
    project_to_plane: Plane = None,
    association: Association = "nearest",
    max_gap: MaxGap = None,
    time: Time = "header",
    ekf_config: EkfConfig = None,
    ekf_preset: EkfPreset = None,
    role: Role = None,
    as_json: AsJson = False,
    plot: Plot = None,
    save_results: SaveResults = None,
    force: Force = False,
    distro: Distro = None,
    msg_path: MsgPath = None,
    salvage: Salvage = False,
    time_offset: TimeOffset = None,
    static_tf: StaticTf = None,
    no_scan_odom: NoScanOdom = False,
) -> None:
    """Relative pose error (drift over a delta of frames, metres or degrees), as evo_rpe computes it."""
    _run("rpe", dict(locals()))
