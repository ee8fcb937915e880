"""``ddr-replay``: the Typer app. Heavy modules (numpy, rosbags, pandas) load inside the commands."""

from __future__ import annotations

import logging
import sys
from typing import Annotated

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

app = typer.Typer(
    name="ddr-replay",
    help="Replay differential-drive robot logs offline: read, fuse, re-simulate, measure, view.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain text: "[/LOG]" or "[x]" in one must not be read as markup
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        print(f"ddr-replay {__version__}")
        raise typer.Exit(0)


def _configure_logging(quiet: bool, verbose: int) -> None:
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else logging.INFO if verbose else logging.WARNING)
    logger = logging.getLogger("ddr_replay")
    logger.handlers.clear()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("ddr-replay: %(levelname)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False


@app.callback()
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

app.command(name="info")(_reading.info)
app.command(name="export")(_reading.export)
app.command(name="ekf")(_fusion.ekf)
app.command(name="control")(_control.control)
app.command(name="simulate")(_control.simulate)
app.command(name="metrics")(_measuring.metrics)
app.command(name="table")(_measuring.table)
app.command(name="view")(_views.view)
app.command(name="figures")(_views.figures)
app.command(name="run")(_running.run)
app.command(name="sweep")(_running.sweep)
app.command(name="ape")(_evaluate.ape)
app.command(name="rpe")(_evaluate.rpe)
app.command(name="tune")(_tune.tune)
app.command(name="scan-odom")(_scan_odom.scan_odom)
app.command(name="sync")(_sync.sync)

GLOBAL_FLAGS = {"-q", "--quiet", "-v", "--verbose", "-vv"}


def global_flags_first(args: list[str]) -> list[str]:
    """-q / -v are options of the app, but users put them after the command too."""
    cut = args.index("--") if "--" in args else len(args)
    head, tail = args[:cut], args[cut:]
    return [a for a in head if a in GLOBAL_FLAGS] + [a for a in head if a not in GLOBAL_FLAGS] + tail


def main() -> None:
    """Console-script entry point."""
    from cli.errors import install_signal_handlers, run_app

    install_signal_handlers()
    run_app(app, global_flags_first(sys.argv[1:]), "ddr-replay")


if __name__ == "__main__":
    main()
