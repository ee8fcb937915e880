"""``ddr-replay``: the Typer app. Heavy modules (numpy, rosbags, pandas) load inside the commands."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from typing import Annotated, Any, NoReturn

import typer

from cli.options import (  # noqa: F401  (re-exported: cli.main's names before the split)
    FIT_HELP,
    DistroOpt,
    MsgPathOpt,
    ProfileOpt,
    RoleOpt,
    SalvageOpt,
    State,
    TimeOffsetOpt,
    TimeOpt,
    _read_options,
)
from ddr_replay import __version__


def _new_app() -> typer.Typer:
    return typer.Typer(
        name="ddr-replay",
        help="Replay differential-drive robot logs offline: read, fuse, re-simulate, measure, view.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        rich_markup_mode=None,  # help texts are plain text: "[/LOG]" or "[x]" in one must not be read as markup
        context_settings={"help_option_names": ["-h", "--help"]},
    )


app = _new_app()


def _version(value: bool) -> None:
    if value:
        print(f"ddr-replay {__version__}")
        raise typer.Exit(0)


def _once() -> Callable[[logging.LogRecord], bool]:
    """A logging filter that lets each distinct warning through once per command."""
    seen: set[tuple[int, str]] = set()

    def first(record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        key = (record.levelno, record.getMessage())
        if key in seen:
            return False
        seen.add(key)
        return True

    return first


def _configure_logging(quiet: bool, verbose: int) -> None:
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logger = logging.getLogger("ddr_replay")
    logger.handlers.clear()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("ddr-replay: %(levelname)s: %(message)s"))
    handler.addFilter(_once())  # a log read by several stages warns of each thing once
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False


def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="Only errors on stderr; no progress bars.")] = False,
    verbose: Annotated[
        int, typer.Option("-v", "--verbose", count=True, help="More detail on stderr (-vv: debug).")
    ] = 0,
) -> None:
    State.quiet, State.verbose = quiet, verbose
    _configure_logging(quiet, verbose)


app.callback()(_main)


from cli import control as _control  # noqa: E402  (each group of commands in its own module)
from cli import evaluate as _evaluate  # noqa: E402  (their own module: evo's many options)
from cli import fusion as _fusion  # noqa: E402
from cli import measuring as _measuring  # noqa: E402
from cli import reading as _reading  # noqa: E402
from cli import running as _running  # noqa: E402
from cli import scan_odom as _scan_odom  # noqa: E402
from cli import sync as _sync  # noqa: E402
from cli import tune as _tune  # noqa: E402
from cli import views as _views  # noqa: E402
from cli.measuring import _gates  # noqa: E402, F401  (re-exported)
from cli.running import MAX_WORKERS  # noqa: E402, F401  (re-exported)
from cli.views import _free_port, _serve_until_stopped, serve_url  # noqa: E402, F401  (re-exported)

COMMANDS: dict[str, Callable[..., Any]] = {
    "info": _reading.info,
    "export": _reading.export,
    "ekf": _fusion.ekf,
    "control": _control.control,
    "simulate": _control.simulate,
    "metrics": _measuring.metrics,
    "table": _measuring.table,
    "view": _views.view,
    "figures": _views.figures,
    "run": _running.run,
    "sweep": _running.sweep,
    "ape": _evaluate.ape,
    "rpe": _evaluate.rpe,
    "tune": _tune.tune,
    "scan-odom": _scan_odom.scan_odom,
    "sync": _sync.sync,
}
for _name, _command in COMMANDS.items():
    app.command(name=_name)(_command)

GLOBAL_FLAGS = {"-q", "--quiet", "-v", "--verbose", "-vv"}


def global_flags_first(args: list[str]) -> list[str]:
    """-q / -v are options of the app, but users put them after the command too."""
    cut = args.index("--") if "--" in args else len(args)
    head, tail = args[:cut], args[cut:]
    return [a for a in head if a in GLOBAL_FLAGS] + [a for a in head if a not in GLOBAL_FLAGS] + tail


def app_for(args: list[str]) -> typer.Typer:
    """The app that runs ``args`` (global flags first): where they name a command after global flags
    only, an app of that command alone, else the whole app (help, version, an unknown command). Typer
    reads every command's signature when it builds the CLI: 30 ms of each process for all 16."""
    first = next((i for i, a in enumerate(args) if a not in GLOBAL_FLAGS), len(args))
    name = args[first] if first < len(args) else None
    if name not in COMMANDS:
        return app
    one = _new_app()
    one.callback()(_main)
    one.command(name=name)(COMMANDS[name])
    return one


def main() -> None:
    """Console-script entry point."""
    import os
    import warnings

    from cli.errors import install_signal_handlers, one_line_warning, run_app

    # One OpenBLAS thread (unless the user set it): the linear algebra here is of 15x15 matrices, where
    # a second thread never gets work, yet it spins runnable after numpy's import and took 0.1-0.2 s of
    # CPU from each ekf or run process (and from the side processes and workers, who inherit this).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    install_signal_handlers()
    warnings.showwarning = one_line_warning
    args = global_flags_first(sys.argv[1:])
    try:
        run_app(app_for(args), args, "ddr-replay")
    except SystemExit as done:
        _exit(done.code)


def _exit(code: object) -> NoReturn:
    from ddr_replay.pipeline.exiting import exit_now

    exit_now(code)  # (no teardown of every module: 30-40 ms of an ekf process)


if __name__ == "__main__":
    main()
