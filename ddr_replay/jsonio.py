"""JSON in and out, the one way: results are written as valid JSON (no bare NaN / Infinity: a
non-finite number becomes null) and untrusted JSON is read with bounded size and nesting."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ddr_replay.errors import ConfigError

MAX_DEPTH = 64  # nesting of lists / objects in what is read
MAX_TEXT = 64 * 1024 * 1024  # characters of one JSON document


def finite(value):
    """``value`` with every non-finite float (NaN, +-inf; numpy's too) replaced by None; tuples become
    lists, numpy scalars and arrays plain Python."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        return finite(value.tolist())
    return value


def dumps(value, **kwargs) -> str:
    """``json.dumps`` of ``value`` after :func:`finite`, with ``allow_nan=False``: always valid JSON."""
    kwargs.setdefault("allow_nan", False)
    return json.dumps(finite(value), **kwargs)


def write(path: str | Path, value, *, indent: int | None = 2, **kwargs) -> None:
    Path(path).write_text(dumps(value, indent=indent, **kwargs), encoding="utf-8")


def check_depth(value, where: str, *, limit: int = MAX_DEPTH, path: str | Path | None = None) -> None:
    """A ConfigError when lists / mappings in ``value`` nest deeper than ``limit`` (checked without
    recursion, so a hostile document cannot overflow the stack here)."""
    stack = [(value, 1)]
    seen: set[int] = set()
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list | tuple):
            if depth > limit:
                raise ConfigError(f"{where}: nested deeper than {limit} levels; refused", path=path)
            if id(item) in seen:
                continue
            seen.add(id(item))
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)


def loads(text: str, where: str = "JSON", *, path: str | Path | None = None):
    """``json.loads`` of untrusted text: bounded size and nesting, any failure a ConfigError naming
    ``where``. NaN / Infinity literals are refused too (they are not JSON)."""
    if len(text) > MAX_TEXT:
        raise ConfigError(f"{where}: {len(text)} characters, more than the {MAX_TEXT} allowed; refused", path=path)

    def no_constant(name: str):
        raise ValueError(f"{name} is not JSON")

    try:
        value = json.loads(text, parse_constant=no_constant)
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply; refused", path=path) from None
    except (ValueError, TypeError) as err:
        raise ConfigError(
            f"{where}: not valid JSON ({str(err).splitlines()[0] if str(err) else err})", path=path
        ) from None
    check_depth(value, where, path=path)
    return value
