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


class ParquetRows:
    """A Parquet file written batch by batch (``write`` a dict of columns), atomically: it appears at
    ``out`` on ``close`` only, and not at all when nothing was written or ``discard`` is called.
    The first batch fixes the schema."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self._writer = None
        self._tmp: Path | None = None
        self.rows = 0

    def write(self, columns: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(columns)
        if self._writer is None:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.out.name}.", suffix=".tmp", dir=self.out.parent)
            os.close(fd)
            self._tmp = Path(tmp)
            self._writer = pq.ParquetWriter(tmp, table.schema)
        else:
            table = table.cast(self._writer.schema)
        self._writer.write_table(table)
        self.rows += table.num_rows

    def close(self) -> bool:
        """Moves the file into place; False when nothing was written."""
        if self._writer is None:
            return False
        self._writer.close()
        os.replace(self._tmp, self.out)
        self._writer = None
        return True

    def discard(self) -> None:
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            self._writer = None


def write_parquet(columns: dict, out: Path) -> None:
    """One table of columns to ``out``, atomically (pyarrow directly: no pandas frame in between)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_path(out) as tmp:
        pq.write_table(pa.table(columns), tmp)
