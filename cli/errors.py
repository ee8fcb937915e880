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
_ENVIRONMENT = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}
_terminated = [False]


class Terminated(KeyboardInterrupt):
    """SIGTERM. A subclass, not KeyboardInterrupt itself: CPython remembers a bare KeyboardInterrupt
    raised under some C callers and would then end the process by SIGINT (130) at exit."""


_delivered = [False]
REDELIVER_S = 3.0  # longer than any unwinding takes (workers get 2 s)


def _on_sigterm(_signum, _frame) -> None:
    """SIGTERM unwinds as Ctrl-C does (temporaries removed, workers ended, locks released); exit 143.
    An exception raised in a signal handler can be swallowed by C code that clears errors; until the
    command has seen it, it is raised again every REDELIVER_S."""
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


def install_signal_handlers() -> None:
    signal.signal(signal.SIGTERM, _on_sigterm)


def fail(message: str, code: int = EXIT_BAD_INPUT) -> typer.Exit:
    print(f"ddr-replay: error: {message}", file=sys.stderr)
    return typer.Exit(code)


def handles_errors(fn: F) -> F:
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from ddr_replay.errors import DdrReplayError

        try:
            return fn(*args, **kwargs)
        except DdrReplayError as err:
            raise fail(" ".join(str(err).split())) from None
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
