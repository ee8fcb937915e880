"""``ddr-replay control`` and ``ddr-replay simulate``: the controller re-simulated over a log, and closed-loop
simulated runs written as logs."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from cli.errors import handles_errors
from cli.options import (
    FIT_HELP,
    DistroOpt,
    MsgPathOpt,
    NoScanOdomOpt,
    RoleOpt,
    SalvageOpt,
    State,
    StaticTfOpt,
    _read_options,
)
from ddr_replay import jsonio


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
    static_tf: StaticTfOpt = None,
    no_scan_odom: NoScanOdomOpt = False,
) -> None:
    """Re-simulate the paper's controller open-loop over the logged states; compare with /cmd_vel."""
    from cli import render
    from ddr_replay import pipeline
    from ddr_replay.errors import UsageError
    from ddr_replay.pipeline import parse_role_overrides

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
        static_tfs=static_tf or (),
        scan_odom=not no_scan_odom,
    )
    if as_json:
        print(jsonio.dumps(summary, indent=2))
    else:
        render.control_summary(summary)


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
    from ddr_replay.pipeline import MAX_SIMULATION_S

    option(duration, "--duration", low=0, low_open=True, high=MAX_SIMULATION_S)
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
