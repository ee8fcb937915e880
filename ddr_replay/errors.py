"""Errors the library raises for bad input; the CLI turns them into a one-line message and exit 2.

A message names the parameter or setting at fault as Python spells it, in backticks
(`` `time` 'sideways': choose header or log ``); the CLI shows each such name as its flag.
Anything that is not a ``DdrReplayError`` is a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def did_you_mean(word: object, choices: Iterable[str], *, listing: str | None = None) -> str:
    """The hint that follows a message naming an unknown ``word``: ``"; did you mean X?"`` for the
    closest of ``choices`` (difflib's ratio at least 0.6), else ``" (LISTING: a, b, ...)"`` listing every
    choice when ``listing`` names them (``"keys"``), else ``""``. A set's choices are listed sorted."""
    import difflib

    names = sorted(choices) if isinstance(choices, set | frozenset) else list(choices)
    close = difflib.get_close_matches(str(word), names, n=1)
    if close:
        return f"; did you mean {close[0]}?"
    return f" ({listing}: {', '.join(names)})" if listing else ""


class DdrReplayError(Exception):
    """A problem with what the user gave us (a file, a topic, an option), named in the message."""

    def __init__(self, message: str, *, path: str | Path | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.path = Path(path) if path is not None else None

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path is not None else self.message


class UsageError(DdrReplayError):
    """Options that contradict each other or name something that does not exist."""


class LogError(DdrReplayError):
    """A log that cannot be opened or read."""


class LogDamagedError(LogError):
    """A truncated or corrupted storage file. ``--salvage`` may recover what precedes the damage."""


class TopicError(LogError):
    """A topic that is missing from a log, or whose messages cannot be decoded."""


class TransformError(DdrReplayError):
    """A transform lookup that the recorded TF tree cannot answer."""


class OutputError(DdrReplayError):
    """An output that would overwrite something (without --force) or land inside an input log."""


class ConfigError(DdrReplayError):
    """A configuration file or option that cannot be used as given."""


class EstimationError(DdrReplayError):
    """An EKF replay that cannot run with the log and configuration given (a missing transform, ...)."""
