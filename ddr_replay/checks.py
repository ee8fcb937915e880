"""Checks of values at the boundary (options, and values read from files): the right type, finite, in
range. Each failure is a one-line ``ConfigError`` / ``UsageError`` naming the option or key, the value
and what is allowed."""

from __future__ import annotations

import math
import re
from pathlib import Path

from ddr_replay.errors import ConfigError, UsageError

# The largest magnitude a number without an upper bound may have: far beyond any physical value here
# (metres, seconds, kilograms, gains, variances), and small enough that squares and products of a few
# stay finite (1e308 passed every check and came out as NaN results with exit 0).
MAX_MAGNITUDE = 1e15


def _describe(low, high, low_open: bool, high_open: bool, integer: bool) -> str:
    kind = "an integer" if integer else "a finite number"
    lo, hi = (None if v is None else str(int(v)) if integer else f"{v:g}" for v in (low, high))
    if low is not None and high is not None:
        return f"{kind} in {'(' if low_open else '['}{lo}, {hi}{')' if high_open else ']'}"
    if low is not None:
        return f"{kind} {'>' if low_open else '>='} {lo}"
    if high is not None:
        return f"{kind} {'<' if high_open else '<='} {hi}"
    return kind


def number(
    value,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    path: str | Path | None = None,
    error: type[ConfigError] | type[UsageError] = ConfigError,
) -> float:
    """``value`` as a float (an int with ``integer``), or an error naming ``name``: not a number (a
    string, a bool, a list), not finite, or out of [low, high] (open ends with ``low_open`` /
    ``high_open``). Strings that spell numbers are accepted (``"0.5"``: options arrive as text)."""
    allowed = _describe(low, high, low_open, high_open, integer)
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    exact = _exact_int(value) if integer else None  # a seed beyond 2**53 is not a float
    try:
        number_ = float(value) if exact is None else exact
    except (ValueError, OverflowError):
        raise error(f"{name} {value!r}: must be {allowed}", path=path) from None
    if not math.isfinite(number_) or (integer and number_ != int(number_)):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    if (low is not None and (number_ <= low if low_open else number_ < low)) or (
        high is not None and (number_ >= high if high_open else number_ > high)
    ):
        raise error(f"{name} {value!r}: must be {allowed}", path=path)
    if high is None and abs(number_) > MAX_MAGNITUDE:
        raise error(f"{name} {value!r}: must be {allowed}, at most {MAX_MAGNITUDE:g} in magnitude", path=path)
    return int(number_) if integer else number_


def _exact_int(value) -> int | None:
    """``value`` as an exact int where it is one (an int, or text of digits), else None."""
    if isinstance(value, int):
        return value
    if isinstance(value, str) and len(value) < 100 and re.fullmatch(r"\s*[+-]?[0-9]+\s*", value):
        return int(value)
    return None


def option(value, name: str, **kwargs) -> float:
    """:func:`number` for a command-line option (a UsageError)."""
    return number(value, name, error=UsageError, **kwargs)


def choice(
    value,
    name: str,
    allowed,
    *,
    path: str | Path | None = None,
    error: type[ConfigError] | type[UsageError] = ConfigError,
) -> str:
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


# The window and error options of the metrics: CLI option name, and the check of a value.
METRIC_OPTIONS = {
    "steady_from": "--steady-from",
    "steady_to": "--steady-to",
    "laps": "--laps",
    "auto_window": "--auto-window",
    "velocity_error": "--velocity-error",
    "alignment": "--align",
    "association": "--associate",
    "tolerance_s": "--tolerance",
    "max_gap_s": "--max-gap",
}
METRIC_CHOICES = {
    "velocity_error": ("inner", "feedforward"),
    "alignment": ("none", "origin", "se2", "se3"),
    "association": ("interpolate", "nearest"),
}


def metric_options(values: dict, *, where: str | None = None, path: str | Path | None = None) -> dict:
    """``values`` (steady_from, ..., as ``pipeline.metrics`` takes them) checked: the window bounds
    finite (and steady_to after steady_from), laps >= 0, the tolerance > 0, the choices known. Named as
    the command-line options, or as ``where.KEY`` (a run configuration's [metrics] table)."""
    error = UsageError if where is None else ConfigError

    def name(key: str) -> str:
        return METRIC_OPTIONS.get(key, key) if where is None else f"{where}.{key}"

    for key in ("steady_from", "steady_to"):
        if values.get(key) is not None:
            number(values[key], name(key), path=path, error=error)
    if values.get("laps") is not None:
        number(values["laps"], name("laps"), low=0, path=path, error=error)
    for key in ("tolerance_s", "max_gap_s"):
        if values.get(key) is not None:
            number(values[key], name(key), low=0, low_open=True, path=path, error=error)
    a, b = values.get("steady_from"), values.get("steady_to")
    if a is not None and b is not None and float(b) <= float(a):
        raise error(f"{name('steady_to')} {b!r}: must be after {name('steady_from')} {a!r}", path=path)
    if values.get("auto_window") is not None and not isinstance(values["auto_window"], bool):
        raise error(f"{name('auto_window')} {values['auto_window']!r}: must be true or false", path=path)
    for key, allowed in METRIC_CHOICES.items():
        if values.get(key) is not None:
            choice(values[key], name(key), allowed, path=path, error=error)
    return values


def threshold(value, name: str, *, path: str | Path | None = None) -> float:
    """A rejection threshold (Mahalanobis sigmas): a number > 0, infinity allowed (no rejection)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value) or value <= 0:
        raise ConfigError(f"{name} {value!r}: must be a number > 0 (sigmas; .inf for none)", path=path)
    return float(value)
