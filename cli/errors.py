"""Map library errors to exit codes: 2 for bad input or usage (one line on stderr), 1 for a failed
check. Anything else is a bug and keeps its traceback."""

from __future__ import annotations

import errno
import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import TypeVar

import typer

F = TypeVar("F", bound=Callable)

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGINT, EXIT_SIGTERM = 130, 143  # 128 + the signal, as a shell reports it
# errors of the environment (a disk, a path, a device), not of the program: one line naming the path
_ENVIRONMENT = {
    errno.ENOSPC,
    errno.EROFS,
    errno.EACCES,
    errno.EPERM,
    errno.EDQUOT,
    errno.EFBIG,
    errno.EIO,
    errno.ELOOP,
    errno.ENAMETOOLONG,
    errno.ENXIO,
    errno.ENODEV,
}
_terminated = [False]


class Terminated(KeyboardInterrupt):
    """SIGTERM. A subclass, not KeyboardInterrupt itself: CPython remembers a bare KeyboardInterrupt
    raised under some C callers and would then end the process by SIGINT (130) at exit."""


_delivered = [False]
REDELIVER_S = 3.0  # longer than any unwinding takes (workers get 2 s)
_installed_by = [0]  # the pid of the command's process


def _on_sigterm(_signum, _frame) -> None:
    """SIGTERM unwinds as Ctrl-C does (temporaries removed, workers ended, locks released); exit 143.
    An exception raised in a signal handler can be swallowed by C code that clears errors; until the
    command has seen it, it is raised again every REDELIVER_S."""
    if os.getpid() != _installed_by[0]:
        # a worker forked by the command, signalled before its own handler is set (the pool's
        # initializer): it holds no task yet, so it ends as the default action would, without a
        # traceback of the interrupted at-fork machinery
        os._exit(143)
    if _delivered[0]:
        return  # already unwinding: let the cleanup finish
    if not _terminated[0]:
        _terminated[0] = True
        threading.Thread(target=_redeliver, daemon=True).start()
    raise Terminated


def _redeliver() -> None:
    while True:
        time.sleep(REDELIVER_S)
        if _delivered[0]:
            return
        os.kill(os.getpid(), signal.SIGTERM)


def _unraisable(hook):
    def quiet(info) -> None:
        # a SIGTERM that landed in a callback whose exceptions Python ignores (an at-fork hook of the
        # worker pool, a finalizer): not a bug to print; _redeliver raises it again where it unwinds
        if isinstance(info.exc_value, Terminated):
            return
        hook(info)

    return quiet


def install_signal_handlers() -> None:
    _installed_by[0] = os.getpid()
    signal.signal(signal.SIGTERM, _on_sigterm)
    sys.unraisablehook = _unraisable(sys.unraisablehook)


def one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the console script: a library's warning (matplotlib's, numpy's)
    as one line like the command's own, not the file path and source line Python prints."""
    text = " ".join(str(message).split())
    where = f"{category.__name__}, {os.path.basename(filename)}:{lineno}"
    print(f"ddr-replay: warning: {text} ({where})", file=file or sys.stderr)


def _click(module: str):
    """A module of the click that typer runs on (typer 0.28 carries its own copy, typer._click)."""
    import importlib

    return importlib.import_module(typer.Context.__mro__[1].__module__.rsplit(".", 1)[0] + "." + module)


def _utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:  # a byte that is not UTF-8, carried as a surrogate escape
        return False
    return True


def check_values() -> None:
    """Values every option and argument must have, whatever its command: no empty (or blank) string
    (``--format ''`` used to mean "from the file name", ``--preset ''`` the scenario's), and text and
    paths in UTF-8 (a path with another byte would come back in reports and JSON, which are UTF-8).
    One line naming the option and the value."""
    ctx = _click("globals").get_current_context(silent=True)
    if ctx is None:
        return
    for param in ctx.command.params:
        value = ctx.params.get(param.name or "")
        for item in value if isinstance(value, list | tuple) else [value]:
            options = [o for o in param.opts if o.startswith("-")]
            name = max(options, key=len) if options else (param.name or "").upper()  # an argument
            if isinstance(item, str) and not item.strip():
                raise fail(f"{name} {item!r}: must not be empty")
            if isinstance(item, str | os.PathLike) and not _utf8(os.fspath(item)):
                shown = ascii(os.fspath(item))[1:-1]
                raise fail(f"{name} {shown}: not valid UTF-8; use a name of UTF-8 characters")


def run_app(app: typer.Typer, args: list[str], prog_name: str) -> None:
    """Run ``app`` and exit: click's own usage errors (a bad option value, an unknown option, a missing
    argument) become one line on stderr, as the library's errors do, instead of click's usage block."""
    click = _click("exceptions")
    try:
        code = app(args=args, prog_name=prog_name, standalone_mode=False)
    except click.NoArgsIsHelpError as err:
        err.show()  # the bare command: its help, as click does
        sys.exit(EXIT_BAD_INPUT)
    except click.UsageError as err:
        where = err.ctx.command_path if err.ctx is not None else prog_name
        message = " ".join(err.format_message().split())
        print(f"ddr-replay: error: {where}: {message} (`{where} -h` shows the usage)", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    except click.ClickException as err:
        print(f"ddr-replay: error: {' '.join(err.format_message().split())}", file=sys.stderr)
        sys.exit(err.exit_code)
    except typer.Abort:
        sys.exit(EXIT_SIGTERM if _terminated[0] else EXIT_SIGINT)
    if code == EXIT_SIGINT and _terminated[0]:
        code = EXIT_SIGTERM  # a SIGTERM before a command's handler ran: click reports any interrupt as 130
    sys.exit(code if type(code) is int else EXIT_OK)


def fail(message: str, code: int = EXIT_BAD_INPUT) -> typer.Exit:
    print(f"ddr-replay: error: {message}", file=sys.stderr)
    return typer.Exit(code)


def handles_errors(fn: F) -> F:
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from cli.flags import as_flags
        from ddr_replay.errors import DdrReplayError

        try:
            check_values()
            return fn(*args, **kwargs)
        except DdrReplayError as err:
            raise fail(" ".join(as_flags(str(err), fn).split())) from None  # the library's names as flags
        except KeyboardInterrupt as err:
            # temporaries are gone and child processes ended by now: the blocks below unwound
            _delivered[0] = True
            terminated = isinstance(err, Terminated) or _terminated[0]
            print("ddr-replay: terminated" if terminated else "ddr-replay: interrupted", file=sys.stderr)
            raise typer.Exit(EXIT_SIGTERM if terminated else EXIT_SIGINT) from None
        except OSError as err:
            if err.errno not in _ENVIRONMENT:
                raise
            # a full or read-only disk, a denied path: the environment's problem, not a bug
            raise fail(f"{f'{err.filename}: ' if err.filename else ''}{err.strerror or err}") from None

    return wrapper  # type: ignore[return-value]
