"""Map library errors to exit codes: 2 for bad input or usage (one line on stderr), 1 for a failed
check. Anything else is a bug and keeps its traceback."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import TypeVar

import typer

F = TypeVar("F", bound=Callable)

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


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
        except KeyboardInterrupt:
            print("ddr-replay: interrupted", file=sys.stderr)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]
