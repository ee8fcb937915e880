"""Writing outputs safely: never into an input log, never over an existing file without ``force``,
and atomically (a temporary file beside the target, renamed into place once complete)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ddr_replay.errors import OutputError


def check_output(out: Path, *, inputs: Iterable[Path] = (), force: bool = False) -> Path:
    out = Path(out)
    resolved = out.resolve()
    for src in inputs:
        src = Path(src).resolve()
        if resolved == src or (src.is_dir() and src in resolved.parents):
            raise OutputError("output would be written into the input log; choose another path", path=out)
    if out.exists() and not force:
        raise OutputError("output exists; pass --force to overwrite it", path=out)
    if out.is_dir():
        raise OutputError("output is a folder; give a file name", path=out)
    if not out.parent.exists():
        raise OutputError(f"folder {out.parent} does not exist", path=out)
    return out


@contextlib.contextmanager
def atomic_path(out: Path) -> Iterator[Path]:
    """A temporary path to write to; it replaces ``out`` only if the block finishes without error."""
    out = Path(out)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
