"""The library's error messages name parameters and settings as Python does (`` `t_start` ``, in
backticks); on the command line the same thing is a flag. ``as_flags`` rewrites a message for the
command that failed: each backticked name that is one of the command's options becomes its flag."""

from __future__ import annotations

import functools
import re
import typing
from collections.abc import Callable

_NAME = re.compile(r"`([a-z][a-z0-9_]*)`")
# Library names that are neither a command's parameter nor its flag spelled in Python: the
# parameter they are, and how a message writes it.
_ALIASES = {
    "overrides": ("set", "--set"),
    "controller_overrides": ("set", "--set"),  # SimulationConfig's: simulate --set
    "out_dir": ("output", "-o"),
    "out": ("output", "-o"),
    "ekf_preset": ("preset", "--preset"),  # `ekf` calls its EKF preset --preset (run, tune: --ekf-preset)
}


@functools.cache
def command_flags(command: Callable[..., object]) -> dict[str, str]:
    """Python name -> flag of every option of a Typer command function: its parameter's name, and the
    flag's own name in Python spelling (``alignment`` and ``align`` both -> ``--align``)."""
    import typer.models

    out: dict[str, str] = {}
    try:
        hints = typing.get_type_hints(command, include_extras=True)
    except Exception:  # an annotation that does not resolve: messages keep the Python names
        return out
    for name, hint in hints.items():
        infos = [m for m in getattr(hint, "__metadata__", ()) if isinstance(m, typer.models.OptionInfo)]
        if not infos:
            continue
        # In Annotated[..., typer.Option("--flag")] the flag is the option's first argument, its default.
        given = (infos[0].default, *(infos[0].param_decls or ()))
        decls = [d for d in given if isinstance(d, str) and d.startswith("--")]
        flag = decls[0] if decls else "--" + name.rstrip("_").replace("_", "-")
        out[name.rstrip("_")] = flag
        out.setdefault(flag[2:].replace("-", "_"), flag)
    return out


def as_flags(message: str, command: Callable[..., object]) -> str:
    """``message`` with each `` `name` `` of an option of ``command`` as its flag; other backticked
    names as plain words."""
    flags = command_flags(command)

    def flag(m: re.Match[str]) -> str:
        name = m.group(1)
        if name in flags:  # the command's own name first: an alias only where the command lacks it
            return flags[name]
        if name in _ALIASES and _ALIASES[name][0] in flags:
            return _ALIASES[name][1]
        # a plural setting (ReadOptions.msg_paths) is a repeatable flag (--msg-path); a Python name
        # may carry its unit (duration_s) where the flag does not (--duration)
        return flags.get(name) or flags.get(name.removesuffix("s")) or flags.get(name.removesuffix("_s")) or name

    return _NAME.sub(flag, message)
