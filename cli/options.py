"""What the commands share: the app's global state (-q / -v), the options of the commands that read logs,
and their ReadOptions."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


class State:
    quiet = False
    verbose = 0


MAX_WORKERS = 1024  # processes of `run`, `sweep` and `tune --workers`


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
StaticTfOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--static-tf",
        help='"PARENT CHILD X Y Z ROLL PITCH YAW" (m, rad): a transform the log lacks, e.g. a sensor\'s mounting '
        "(repeatable).",
        show_default=False,
    ),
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

NoScanOdomOpt = Annotated[
    bool,
    typer.Option(
        "--no-scan-odom",
        help="Do not derive lidar odometry from a LaserScan topic when the log has no lidar odometry.",
    ),
]


def _read_options(distro: str | None, msg_path: list[Path] | None, salvage: bool, time_offset: list[str] | None = None):
    from ddr_replay.pipeline import ReadOptions, check_distro, parse_offsets

    return ReadOptions(
        distro=check_distro(distro),
        msg_paths=tuple(msg_path or ()),
        salvage=salvage,
        time_offsets=parse_offsets(time_offset or ()),
    )


FIT_HELP = (
    "fit: a circle fitted to the path, refused unless its RMS radial residual is at most 15% of r, it sweeps at "
    "least half a revolution and the heading stays within 0.35 rad RMS of its tangent. Default: the log's "
    "scenario's reference; without one, none is guessed"
)
