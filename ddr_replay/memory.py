"""Giving freed memory back to the operating system between the stages of a long run.

glibc keeps the memory that numpy, pyarrow and rerun's threads free in its arenas, where later
allocations of other sizes do not reuse it: over an hour-long log that held back about 100 MB.
``release_freed`` asks glibc to return it (``malloc_trim``); elsewhere it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_trim = None
if sys.platform.startswith("linux"):
    try:
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        _trim = getattr(_libc, "malloc_trim", None)  # glibc only (not musl)
    except OSError:
        _trim = None


def release_freed() -> None:
    if _trim is not None:
        _trim(0)
