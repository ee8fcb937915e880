"""Writing outputs safely: never into an input log, never over an existing file without ``force``,
never over anything but a regular file, one writer per output at a time (a lock file), atomically
(a temporary file beside the target, renamed into place once complete, with the mode the umask
gives), and nothing left that looks complete when a command fails.

Temporary names are ``.NAME.XXXXXXXX.tmp`` (``tempfile``'s 8 random characters); the leftovers of a
killed run never count as an output, and the next writer that holds the lock removes them."""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from ddr_replay.errors import OutputError

LOCK_NAME = ".ddr-replay.lock"
TEMP_NAME = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$")
LOG_FILE = re.compile(r"^(metadata\.yaml|.+\.(mcap|db3|db3-shm|db3-wal|bag))$")  # what a log folder holds
_log = logging.getLogger("ddr_replay")


def is_temp_name(name: str) -> bool:
    return bool(TEMP_NAME.match(name))


def is_ours(name: str) -> bool:
    """Entries of an output folder that are ours and never "an output that exists"."""
    return name == LOCK_NAME or name.endswith(".ddr-replay.lock") or is_temp_name(name)


def file_mode() -> int:
    """The mode a new file gets under this process's umask (``mkstemp`` makes 0600 files)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _as_output_error(err: OSError, out: Path) -> OutputError:
    where = err.filename if err.filename not in (None, str(out)) else None
    detail = err.strerror or str(err)
    return OutputError(f"cannot be written: {detail}" + (f" ({where})" if where else ""), path=out)


def check_path_text(out: Path) -> None:
    try:
        str(out).encode("utf-8")
    except UnicodeEncodeError:
        raise OutputError(
            "the output path is not valid UTF-8; choose a name of UTF-8 characters", path=ascii(str(out))[1:-1]
        ) from None


def _within(out: Path, src: Path) -> bool:
    return out == src or (src.is_dir() and src in out.parents)


def _resolved(path: str | Path) -> Path:
    """``path`` made absolute, its symbolic links followed as far as they go (a loop stops there)."""
    try:
        return Path(path).resolve()
    except (OSError, RuntimeError):  # a symbolic link loop (RuntimeError before Python 3.13)
        return Path(os.path.abspath(path))


def check_not_input(out: Path, inputs: Iterable[str | Path], what: str = "output") -> None:
    resolved = _resolved(out)
    for src in inputs:
        src = _resolved(src)
        if _within(resolved, src):
            raise OutputError(f"{what} would be written into the input log {src}; choose another path", path=out)


def check_replaceable(out: Path) -> None:
    """``out`` is absent or a regular file (a symlink to one counts): a rename never replaces a
    device, a fifo, a socket or a folder."""
    try:
        st = os.stat(out)
    except FileNotFoundError:
        return  # absent (or a dangling symlink, which a rename replaces)
    except OSError as err:
        raise _as_output_error(err, out) from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError("output is a folder; give a file name", path=out)
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a character device"
            if stat.S_ISCHR(st.st_mode)
            else "a block device"
            if stat.S_ISBLK(st.st_mode)
            else "a fifo"
            if stat.S_ISFIFO(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "not a file"
        )
        raise OutputError(f"is {kind}, not a regular file; outputs replace regular files only", path=out)


def check_output(out: Path, *, inputs: Iterable[str | Path] = (), force: bool = False) -> Path:
    out = Path(out)
    check_path_text(out)
    check_not_input(out, inputs)
    if not out.parent.is_dir():
        what = "is not a folder" if out.parent.exists() else "does not exist"
        raise OutputError(f"folder {out.parent} {what}", path=out)
    check_replaceable(out)
    if out.exists() and not force:
        raise OutputError("output exists; pass `force` to overwrite it", path=out)
    return out


# --- one writer at a time --------------------------------------------------------------------


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def process_start(pid: int) -> str | None:
    """When process ``pid`` started (field 22 of /proc/PID/stat, clock ticks since boot), or None where
    there is no /proc. A pid can be reused; the pair (pid, start) names one process."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            fields = f.read().rsplit(")", 1)[1].split()  # the command name, in (), may hold spaces
        return fields[19]  # field 22; the fields after the name start at field 3
    except (OSError, IndexError):
        return None


def _holder(lock: Path) -> tuple[int | None, str | None, str]:
    """(pid, start, command) of a lock file: "PID COMMAND" and, where /proc exists, "start START"."""
    try:
        lines = lock.read_text(encoding="utf-8", errors="replace").splitlines()
        first = lines[0].split(maxsplit=1)
        pid = int(first[0])
    except (OSError, ValueError, IndexError):
        return None, None, "ddr-replay"
    start = next((ln.split()[1] for ln in lines[1:] if ln.startswith("start ") and len(ln.split()) == 2), None)
    return pid, start, first[1].strip() if len(first) > 1 else "ddr-replay"


def _create_with(path: Path, content: str) -> None:
    """Create ``path`` holding ``content``, or FileExistsError: it appears complete (a hard link of a
    written temporary), so that another writer never reads a lock that is still empty and takes it
    for a stale one. Where hard links are not allowed, O_EXCL and a write."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(content)
        os.chmod(tmp, 0o644)
        try:
            os.link(tmp, path)
            return
        except FileExistsError:
            raise
        except OSError as err:
            if err.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK, errno.ENOSYS):
                raise
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(content)


@contextlib.contextmanager
def output_lock(lock: Path, command: str = "ddr-replay") -> Iterator[Path]:
    """Hold ``lock`` (created with O_EXCL, holding "PID COMMAND" and the process's start time) for the
    block. A lock whose process is alive is an error naming it; a stale one (its process is gone, or
    its pid now belongs to a process that started at another time) is taken over with a note."""
    lock = Path(lock)
    start = process_start(os.getpid())
    content = f"{os.getpid()} {command}\n" + (f"start {start}\n" if start else "")
    for _attempt in range(3):
        try:
            _create_with(lock, content)
        except FileExistsError:
            pid, start, doing = _holder(lock)
            alive = pid is not None and pid != os.getpid() and _alive(pid)
            reused = alive and pid is not None and start is not None and process_start(pid) not in (None, start)
            if alive and not reused:
                raise OutputError(
                    f"is being written by process {pid} ({doing}); wait for it to finish, "
                    f"or remove {lock} if that process is not ddr-replay",
                    path=lock.parent,
                ) from None
            why = (
                f" of process {pid}, whose number now belongs to another process"
                if reused
                else f" of process {pid}, which is gone"
                if pid
                else ""
            )
            _log.warning(f"taking over the stale lock {lock}{why}")
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()
            continue
        except FileNotFoundError:
            continue  # our temporary went (a writer holding the folder cleaned it up): try again
        except OSError as err:
            raise _as_output_error(err, lock.parent) from None
        break
    else:
        raise OutputError(f"cannot take the lock {lock}", path=lock.parent)
    try:
        yield lock
    finally:
        with contextlib.suppress(OSError, ValueError, IndexError):
            if int(lock.read_text(encoding="utf-8").split()[0]) == os.getpid():
                lock.unlink()


def clean_leftovers(folder: Path, prefix: str = "") -> None:
    """Remove the temporaries of a killed run (our ``.NAME.XXXXXXXX.tmp`` names only); call it holding
    the folder's lock."""
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            if is_temp_name(entry.name) and entry.name.startswith(prefix):
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    with contextlib.suppress(OSError):
                        os.unlink(entry.path)


# --- what this invocation wrote --------------------------------------------------------------

_trackers: list[list[Path]] = []


def _record(path: Path) -> None:
    for written in _trackers:
        written.append(Path(path))


@contextlib.contextmanager
def written_files(folder: Path | None = None, markers: Sequence[str] = ()) -> Iterator[list[Path]]:
    """The files the block writes (through ``atomic_path``, ``ParquetRows``, ``replace_with``); if the
    block fails they are removed, and with them the ``markers`` in ``folder`` (a previous run's
    report.md, say), so that nothing left looks like a complete output."""
    written: list[Path] = []
    _trackers.append(written)
    try:
        yield written
    except BaseException:
        if written and folder is not None:
            written += [Path(folder) / m for m in markers]
        for path in written:
            with contextlib.suppress(OSError):
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                elif path.is_file():
                    path.unlink()
        raise
    finally:
        # by identity: a nested block records the same files as the one around it, so the two lists
        # are equal, and list.remove took the outer one (a traceback as the outer block ended)
        del _trackers[next(i for i, t in enumerate(_trackers) if t is written)]


@contextlib.contextmanager
def output_dir(
    out: Path,
    *,
    inputs: Iterable[str | Path] = (),
    force: bool = False,
    command: str = "ddr-replay",
    targets: Sequence[str] | None = None,
    markers: Sequence[str] = (),
) -> Iterator[Path]:
    """An output folder for the block: not an input, created with its parents, locked, rid of our
    leftovers, and, without ``force``, holding none of ``targets`` (None: nothing at all). Under
    ``force`` the command replaces its own files only; the others stay. If the block fails, what it
    wrote is removed (see ``written_files``)."""
    out = Path(out)
    check_path_text(out)
    check_not_input(out, inputs, "output folder")
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a folder", path=out)
    created = _missing_folders(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _remove_empty(created)
        raise _as_output_error(err, out) from None
    try:
        with output_lock(out / LOCK_NAME, command):
            clean_leftovers(out)
            if not force:
                present = sorted(
                    e.name for e in out.iterdir() if not is_ours(e.name) and (targets is None or e.name in targets)
                )
                if present:
                    raise OutputError(
                        "output folder is not empty (it holds "
                        f"{', '.join(present[:3])}{' ...' if len(present) > 3 else ''}); "
                        "pass `force` to replace this command's files in it",
                        path=out,
                    )
            with written_files(out, markers):
                yield out
    except BaseException:
        _remove_empty(created)  # a failed command leaves no empty folder it made (a full disk, say)
        raise


def _missing_folders(path: Path) -> list[Path]:
    """``path`` and those of its parents that do not exist yet, deepest first."""
    missing = []
    for p in (path, *path.parents):
        if os.path.lexists(p):
            break
        missing.append(p)
    return missing


def _remove_empty(folders: Sequence[Path]) -> None:
    for folder in folders:  # deepest first; one that holds anything stays, and so do its parents
        try:
            folder.rmdir()
        except OSError:
            return


@contextlib.contextmanager
def output_file(
    out: Path,
    *,
    inputs: Iterable[str | Path] = (),
    force: bool = False,
    command: str = "ddr-replay",
    log_folder: bool = False,
) -> Iterator[Path]:
    """One output path (a file, or with ``log_folder`` a log that may be a folder), checked, locked by
    a sibling ``.NAME.ddr-replay.lock``, rid of its leftover temporaries. ``log_folder``: the parents
    are created, and an existing folder is replaced only if it holds nothing but a log's files."""
    out = Path(out)
    check_path_text(out)
    check_not_input(out, inputs)
    created = _missing_folders(out.parent) if log_folder else []
    try:
        if log_folder:
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise _as_output_error(err, out) from None
            check_log_target(out, force)
        else:
            check_output(out, force=force)
        with output_lock(out.parent / f".{out.name}.ddr-replay.lock", command):
            clean_leftovers(out.parent, prefix=f".{out.name}.")
            with written_files():
                yield out
    except BaseException:
        _remove_empty(created)  # the parents it made for a log that failed
        raise


def check_log_target(out: Path, force: bool) -> None:
    if not (out.exists() or out.is_symlink()):
        return
    if not force:
        raise OutputError("exists; pass `force` to replace it", path=out)
    if out.is_symlink() or not out.is_dir():
        check_replaceable(out)
        if out.is_symlink():
            raise OutputError("is a symbolic link; not replacing it", path=out)
        return
    others = sorted(e.name for e in out.iterdir() if not (e.is_file() and LOG_FILE.match(e.name)))
    if others:
        raise OutputError(
            f"holds files that are not part of a log ({', '.join(others[:3])}"
            f"{' ...' if len(others) > 3 else ''}); replacing the log would delete them: "
            "choose another path or move them away",
            path=out,
        )


def replace_with(staged: Path, out: Path, scratch: Path) -> None:
    """Move ``staged`` (a file or a log folder) to ``out``; what was there goes into ``scratch`` (a
    temporary folder on the same filesystem that the caller removes)."""
    previous = scratch / "previous"
    moved = False
    try:
        if out.exists() or out.is_symlink():
            os.rename(out, previous)
            moved = True
        os.rename(staged, out)
    except OSError as err:
        if moved and not out.exists():
            with contextlib.suppress(OSError):
                os.rename(previous, out)
        raise _as_output_error(err, out) from None
    _record(out)


# --- atomic files ----------------------------------------------------------------------------


def temp_beside(out: Path) -> Path:
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    except OSError as err:
        raise _as_output_error(err, out) from None
    os.close(fd)
    return Path(tmp)


def finish_temp(tmp: Path, out: Path) -> None:
    """Give ``tmp`` the umask's mode and rename it onto ``out`` (a regular file or nothing)."""
    check_replaceable(out)
    try:
        os.chmod(tmp, file_mode())
        os.replace(tmp, out)
    except OSError as err:
        raise _as_output_error(err, out) from None
    _record(out)


_WRITE_ERRORS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG, errno.ENOTDIR}


@contextlib.contextmanager
def atomic_path(out: Path) -> Iterator[Path]:
    """A temporary path to write to; it replaces ``out`` only if the block finishes without error."""
    out = Path(out)
    tmp = temp_beside(out)
    try:
        try:
            yield tmp
        except OSError as err:
            if err.errno in _WRITE_ERRORS:  # a full disk, a read-only one: the output's problem, said in one line
                raise _as_output_error(err, out) from None
            raise
        finish_temp(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def arrow_table(columns: dict) -> Any:
    """``pa.table(columns)`` without importing pandas: pyarrow's ``pa.array`` imports it on its first
    call (0.2-0.5 s of a process) to ask whether each column is a pandas one. Numeric, boolean and
    string numpy columns are handed over as Arrow buffers, the same values and types ``pa.table``
    gives them; any other column (lists per row, None among objects) goes through ``pa.array``."""
    import numpy as np
    import pyarrow as pa

    def array(values: Any) -> Any:
        if not isinstance(values, np.ndarray) or values.ndim != 1:
            return pa.array(values)
        n, kind = len(values), values.dtype.kind
        if kind in "iuf" and values.dtype.isnative:
            data = np.ascontiguousarray(values)
            return pa.Array.from_buffers(pa.from_numpy_dtype(data.dtype), n, [None, pa.py_buffer(data)])
        if kind == "b":
            bits = np.packbits(values, bitorder="little")
            return pa.Array.from_buffers(pa.bool_(), n, [None, pa.py_buffer(bits)])
        if kind in "OU":
            items = values.tolist()
            constant = _one_text(items)  # one text in every row (a frame id): the buffers below, no loop
            if constant is not None and len(constant) * n < 2**31:
                offsets = np.arange(n + 1, dtype=np.int32) * np.int32(len(constant))
                buffers = [None, pa.py_buffer(offsets), pa.py_buffer(constant * n)]
                return pa.Array.from_buffers(pa.string(), n, buffers)
            if items and set(map(type, items)) == {str}:  # (an empty object column is pa.array's null type)
                try:
                    encoded = [s.encode() for s in items]
                except UnicodeEncodeError:  # a lone surrogate: pa.array says so
                    return pa.array(values)
                offsets = np.zeros(n + 1, np.int64)
                np.cumsum(np.fromiter(map(len, encoded), np.int64, n), out=offsets[1:])
                if offsets[-1] < 2**31:  # string's 32-bit offsets (pa.array would split larger ones)
                    buffers = [None, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(encoded))]
                    return pa.Array.from_buffers(pa.string(), n, buffers)
        return pa.array(values)

    return pa.Table.from_arrays([array(v) for v in columns.values()], names=list(columns))


def _one_text(items: list) -> bytes | None:
    """The UTF-8 of the one string every item equals (list.count compares by identity first: fast for a
    column filled with one object), else None."""
    first = items[0] if items else None
    if type(first) is not str:
        return None
    try:
        return first.encode() if items.count(first) == len(items) else None
    except (ValueError, TypeError, UnicodeEncodeError):  # an array among the items; a lone surrogate
        return None


def dictionary_columns(schema: Any) -> list[str]:
    """The columns worth Parquet's dictionary encoding: text (frame ids, names: a few values in many
    rows). Estimates and covariances are nearly all distinct: pyarrow would build a dictionary for each
    and drop it when it outgrows its page (a 10-minute run's fused.parquet: 0.11 s with, 0.04 s and 17 %
    smaller without)."""
    import pyarrow as pa

    text = (pa.types.is_string, pa.types.is_large_string, pa.types.is_binary, pa.types.is_dictionary)
    return [f.name for f in schema if any(is_(f.type) for is_ in text)]


class ParquetRows:
    """A Parquet file written batch by batch (``write`` a dict of columns), atomically: it appears at
    ``out`` on ``close`` only, and not at all when nothing was written or ``discard`` is called.
    The first batch fixes the schema."""

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self._writer: Any = None  # a pyarrow ParquetWriter once a batch came
        self._tmp: Path | None = None
        self.rows = 0

    def write(self, columns: dict) -> None:
        import pyarrow.parquet as pq

        table = arrow_table(columns)
        if self._writer is None:
            self._tmp = temp_beside(self.out)
            self._writer = pq.ParquetWriter(
                str(self._tmp), table.schema, use_dictionary=dictionary_columns(table.schema)
            )
        else:
            table = table.cast(self._writer.schema)
        self._writer.write_table(table)
        self.rows += table.num_rows

    def close(self) -> bool:
        """Moves the file into place; False when nothing was written."""
        if self._writer is None or self._tmp is None:  # (the two are set together)
            return False
        self._writer.close()
        self._writer = None
        try:
            finish_temp(self._tmp, self.out)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            raise
        return True

    def discard(self) -> None:
        if self._writer is not None:
            with contextlib.suppress(Exception):
                self._writer.close()
            self._writer = None
        if self._tmp is not None:  # (also when an interrupt came between the temporary and its writer)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            self._tmp = None


def write_parquet(columns: dict, out: Path) -> None:
    """One table of columns to ``out``, atomically (pyarrow directly: no pandas frame in between)."""
    import pyarrow.parquet as pq

    table = arrow_table(columns)
    with atomic_path(out) as tmp:
        pq.write_table(table, tmp, use_dictionary=dictionary_columns(table.schema))
