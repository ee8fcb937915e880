"""Ending a process without the interpreter's teardown: a command (and a side process) that loaded
numpy, llvmlite, matplotlib or rerun spends 30-200 ms after its work freeing every module and object
one by one, time the user waits for and the operating system does at once anyway."""

from __future__ import annotations

import sys
from typing import NoReturn


def exit_now(code: object) -> NoReturn:
    """``sys.exit(code)`` less the teardown: the atexit handlers (logging's flush, Rerun's) run and
    the standard streams are flushed, then the process ends with ``code``'s status. With another
    thread still running, or no atexit runner in this Python, the ordinary exit."""
    import atexit
    import os
    import threading

    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if threading.active_count() > 1 or run_exitfuncs is None:
        raise SystemExit(code)
    if code is None or isinstance(code, int):
        status = code or 0
    else:
        print(code, file=sys.stderr)
        status = 1
    run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (| head): Python's own exit says 120
            status = status or 120
    os._exit(status)
