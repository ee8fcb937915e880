"""Which format a path holds, decided by content (magic bytes), not by name.

A rosbag2 folder named ``run.bag`` is still a rosbag2 folder (quirk 3); a ``.bag`` file is a ROS 1
bag only if it starts with the ROS 1 magic; a ``.mcap`` file is a rosbag2 storage file when it carries
rosbag2's metadata record, else a plain MCAP file.
"""

from __future__ import annotations

import errno
from pathlib import Path

from ddr_replay.errors import LogError

SQLITE_MAGIC = b"SQLite format 3\x00"
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
STORAGE_SUFFIXES = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")


def sniff(path: Path) -> str:
    """ "sqlite3", "mcap", "rosbag1", "zstd", "empty" or "unknown" for one file."""
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as err:
        raise LogError(f"cannot be read ({err.strerror or err})", path=path) from None
    if not head:
        return "empty"
    if head.startswith(SQLITE_MAGIC):
        return "sqlite3"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ROS1_MAGIC[:13]):
        return "rosbag1"
    if head.startswith(b"#ROSBAG V"):
        return "rosbag1-old"
    if head.startswith(ZSTD_MAGIC):
        return "zstd"
    return "unknown"


def storage_files_in(folder: Path) -> list[Path]:
    """Storage files of a rosbag2 folder, in split order (``name_0``, ``name_1``, ... ``name_10``)."""

    def split_index(p: Path) -> tuple[str, int, str]:
        stem = p.name.split(".")[0]
        head, _, tail = stem.rpartition("_")
        return (head, int(tail), p.name) if tail.isdigit() else (stem, -1, p.name)

    files = [p for p in folder.iterdir() if p.is_file() and p.name.endswith(STORAGE_SUFFIXES)]
    return sorted(files, key=split_index)


def _is_rosbag2_storage(path: Path) -> bool:
    """An MCAP file written by rosbag2 (it carries rosbag2's metadata record), not a plain MCAP log."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            return any(md.name == "rosbag2" for md in make_reader(f).iter_metadata())
    except Exception:  # a damaged file: let the reader say what is wrong
        return True


def classify(path: Path) -> str:
    """ "rosbag2-folder", "sqlite3", "mcap" or "rosbag1"; raises LogError for anything else."""
    if not path.exists():
        try:
            path.stat()
        except OSError as err:
            if err.errno == errno.ELOOP:
                raise LogError("is a loop of symbolic links", path=path) from None
        raise LogError("no such file or folder", path=path)
    if not (path.is_dir() or path.is_file()):  # a fifo would block the read, a device never ends
        raise LogError("is not a regular file or a folder (a fifo, a device or a socket); not a log", path=path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2-folder"
        entries = list(path.iterdir())
        if (
            any(p.is_dir() and (p / "metadata.yaml").is_file() for p in entries)
            or any(p.suffix == ".bag" for p in entries)
            or any(p.suffix == ".mcap" and not _is_rosbag2_storage(p) for p in entries if p.is_file())
        ):
            raise LogError("a folder of several logs, not one log", path=path)
        if storage_files_in(path):
            return "rosbag2-folder"  # its metadata.yaml is missing: the storage files are the log
        raise LogError("folder holds no metadata.yaml and no .db3 or .mcap storage file", path=path)
    if path.name == "metadata.yaml":
        return "rosbag2-folder"
    kind = sniff(path)
    if kind in ("sqlite3", "mcap", "rosbag1"):
        return kind
    if kind == "empty":
        raise LogError("file is empty (0 bytes)", path=path)
    if kind == "rosbag1-old":
        raise LogError("ROS 1 bag format older than 2.0; migrate it with `rosbag fix` first", path=path)
    if kind == "zstd":
        raise LogError("zstd-compressed file; open the rosbag2 folder that holds it", path=path)
    raise LogError("not a ROS log: unknown file signature (expected rosbag2, MCAP or ROS 1 bag)", path=path)


def recording_of(path: Path) -> Path:
    """The recording a log path names, resolved: the rosbag2 folder for its metadata.yaml or for a
    storage file in it, else the path itself (so that two spellings of one log compare equal)."""
    p = Path(path).resolve()
    if p.is_file() and (p.name == "metadata.yaml" or (p.parent / "metadata.yaml").is_file()):
        return p.parent
    return p


def expand_logs(paths: list[Path]) -> tuple[list[Path], list[str]]:
    """The logs named by ``paths``: a folder of logs stands for the logs in it; with several paths (a
    shell glob), files that are not logs are left out with a note. One path that is not a log is an
    error, as is a list with no log at all."""
    logs: list[Path] = []
    notes: list[str] = []
    missing = [str(p) for p in paths if not Path(p).exists()]
    if missing and len(paths) > 1:  # a name given that is not there is a mistake, not a glob's stray file
        raise LogError("no such file or folder: " + ", ".join(missing))
    for path in paths:
        path = Path(path)
        try:
            classify(path)
            logs.append(path)
            continue
        except LogError as err:
            inner = sorted(p for p in path.iterdir() if _is_log(p)) if path.is_dir() else []
            if inner:
                logs.extend(inner)
                continue
            if len(paths) == 1:
                raise
            notes.append(f"{path}: skipped, {err.message}")
    if not logs:
        raise LogError("none of these is a log: " + ", ".join(str(p) for p in paths))
    return logs, notes


def _is_log(path: Path) -> bool:
    try:
        classify(path)
    except (LogError, OSError):
        return False
    return True
