"""Checks of values at the boundary (options, and values read from files): the right type, finite, in
range. Each failure is a one-line ``ConfigError`` / ``UsageError`` naming the option or key, the value
and what is allowed."""

from __future__ import annotations

import math
from pathlib import Path

from ddr_replay.errors import ConfigError, UsageError


def _describe(low, high, low_open: bool, high_open: bool, integer: bool) -> str:
    kind = "an integer" if integer else "a finite number"
    if low is not None and high is not None:
        return f"{kind} in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{kind} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{kind} {'<' if high_open else '<='} {high:g}"
    return kind


def number(value, name: str, *, low: float | None = None, high: float | None = None, low_open: bool = False,
           high_open: bool = False, integer: bool = False, path: str | Path | None = None,
           error: type[ConfigError] | type[UsageError] = ConfigError) -> float:
    """``value`` as a float (an int with ``integer``), or an error naming ``name``: not a number (a
    string, a bool, a list), not finite, or out of [low, high] (open ends with ``low_open`` /
    ``high_open``). Strings that spell numbers are accepted (``"0.5"``: options arrive as text)."""
    allowed = _describe(low, high, low_open, high_open, integer)
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    try:
        number_ = float(value)
    except (ValueError, OverflowError):
        raise error(f"{name} {value!r}: must be {allowed}", path=path) from None
    if not math.isfinite(number_) or (integer and number_ != int(number_)):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    if (low is not None and (number_ <= low if low_open else number_ < low)) or (
            high is not None and (number_ >= high if high_open else number_ > high)):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    return int(number_) if integer else number_


def option(value, name: str, **kwargs) -> float:
    """:func:`number` for a command-line option (a UsageError)."""
    return number(value, name, error=UsageError, **kwargs)


def choice(value, name: str, allowed, *, path: str | Path | None = None,
           error: type[ConfigError] | type[UsageError] = ConfigError) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise error(f"{name} {value!r}: must be one of {', '.join(allowed)}", path=path)
    return value


def text(value, name: str, *, path: str | Path | None = None) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{name} {value!r}: must be a string", path=path)
    return value


def flag(value, name: str, *, path: str | Path | None = None) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{name} {value!r}: must be true or false", path=path)
    return value


def numbers(value, name: str, *, length: int | None = None, path: str | Path | None = None, **kwargs) -> tuple:
    """A list of numbers, each checked as :func:`number` (``length``: exactly that many)."""
    if not isinstance(value, list | tuple) or (length is not None and len(value) != length):
        what = f"a list of {length} numbers" if length is not None else "a list of numbers"
        raise ConfigError(f"{name} {value!r}: must be {what}", path=path)
    return tuple(number(v, f"{name}[{i}]", path=path, **kwargs) for i, v in enumerate(value))
