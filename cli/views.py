"""``ddr-replay view`` and ``ddr-replay figures``: the run in the Rerun viewer, and as static figures."""

from __future__ import annotations

import os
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
    State,
    StaticTfOpt,
    TimeOffsetOpt,
    _read_options,
)


@handles_errors
def view(
    log: Annotated[Path, typer.Argument(metavar="LOG|RUN_DIR", help="A log, or a `ddr-replay run` output folder.")],
    save: Annotated[
        Path | None, typer.Option("--save", help="Write the recording to FILE.rrd (no viewer needed).")
    ] = None,
    spawn: Annotated[bool, typer.Option("--spawn", help="Open the native Rerun viewer (needs a display).")] = False,
    serve: Annotated[bool, typer.Option("--serve", help="Serve the web viewer on localhost.")] = False,
    port: Annotated[int, typer.Option("--port", help="Web viewer port for --serve.")] = 9090,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --save file.")] = False,
    ekf_config: Annotated[
        Path | None, typer.Option("--ekf-config", help="EKF configuration (default: the paper preset).")
    ] = None,
    role: RoleOpt = None,
    distro: DistroOpt = None,
    msg_path: MsgPathOpt = None,
    salvage: SalvageOpt = False,
    time_offset: TimeOffsetOpt = None,
    static_tf: StaticTfOpt = None,
    no_scan_odom: NoScanOdomOpt = False,
) -> None:
    """The whole run in the Rerun viewer: paths, the fused estimate, errors, commands, innovations."""
    import shutil
    import subprocess

    from ddr_replay import pipeline
    from ddr_replay.checks import option
    from ddr_replay.errors import UsageError
    from ddr_replay.pipeline import parse_role_overrides

    option(port, "--port", low=0, high=65535, integer=True)
    if not (save or spawn or serve):
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            spawn = True
        else:
            raise UsageError("no display here: write the recording with --save FILE.rrd, or use --serve")
    viewer = shutil.which("rerun")
    if (spawn or serve) and viewer is None:  # before the recording is written, not after
        raise UsageError("the rerun viewer is not on PATH (it comes with rerun-sdk)")
    result = pipeline.view(
        log,
        save=save,
        force=force,
        ekf_config=ekf_config,
        roles=parse_role_overrides(role or []),
        options=_read_options(distro, msg_path, salvage, time_offset),
        static_tfs=static_tf or (),
        scan_odom=not no_scan_odom,
    )
    rrd = result["path"]
    if save and not State.quiet:
        print(f"wrote {rrd}; open it with: rerun {rrd}", file=sys.stderr)
    # without --save the recording is a temporary file: the served one goes when the server does (the
    # spawned viewer reads it after this command has ended, so that one stays for it)
    temporary = None if save or result.get("existing") else Path(rrd).parent
    if spawn:
        assert viewer is not None  # (checked above)
        subprocess.Popen([viewer, rrd])  # the viewer of the installed rerun-sdk
    if serve:
        assert viewer is not None  # (checked above)
        web_port, grpc_port = port or _free_port(), _free_port()
        # The web viewer's own address shows Rerun's welcome screen; ?url= names the gRPC proxy that
        # serves the recording, so this address opens it.
        print(f"serving the recording on {serve_url(web_port, grpc_port)} (Ctrl-C to stop)", file=sys.stderr)
        try:
            _serve_until_stopped(
                [
                    viewer,
                    "--serve-web",
                    "--bind",
                    "127.0.0.1",
                    "--web-viewer-port",
                    str(web_port),
                    "--port",
                    str(grpc_port),
                    rrd,
                ]
            )
        finally:
            if temporary is not None and temporary.name.startswith("ddr-replay-view-"):
                shutil.rmtree(temporary, ignore_errors=True)


def _serve_until_stopped(cmd: list[str]) -> None:
    """Run the viewer's server in a process group of its own, and end the whole group when this command
    ends (Ctrl-C, SIGTERM, an error): rerun's launcher script starts the native server as a child, which
    killing the launcher alone would leave running."""
    import signal
    import subprocess
    import time

    proc = subprocess.Popen(cmd, start_new_session=True)  # the viewer of the installed rerun-sdk
    try:
        proc.wait()
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):  # the whole group: the launcher and the server it started
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                proc.poll()  # reap the launcher, so that a zombie does not keep the group alive
                try:
                    os.killpg(proc.pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(0.05)
            else:
                continue
            break


def serve_url(web_port: int, grpc_port: int) -> str:
    """The address that opens the served recording in the web viewer (rerun-sdk 0.41's form)."""
    from urllib.parse import quote

    return f"http://127.0.0.1:{web_port}/?url={quote(f'rerun+http://127.0.0.1:{grpc_port}/proxy', safe='')}"


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@handles_errors
def figures(
    logs: Annotated[
        list[Path],
        typer.Argument(metavar="LOG [LOG2]", help="One log, or two to show side by side (FBL, intelligent)."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the figures.")],
    fmt: Annotated[str, typer.Option("--format", help="png or pdf.")] = "png",
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing figures.")] = False,
) -> None:
    """The paper's figures as static images: trajectory against the reference, velocity errors."""
    from ddr_replay import pipeline

    written = pipeline.figures(logs, output, fmt=fmt, force=force)
    if not State.quiet:
        for path in written:
            print(f"wrote {path}", file=sys.stderr)
