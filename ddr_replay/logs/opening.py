"""Opening a log's files: which storage reads each (sqlite3, ROS 2 MCAP, plain MCAP, ROS 1 bag), a
rosbag2 folder's metadata and file compression, and what the files say about themselves."""

from __future__ import annotations

import contextlib
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ddr_replay.errors import ConfigError, LogDamagedError, LogError
from ddr_replay.logs.compression import decompress_files
from ddr_replay.logs.detect import classify, sniff
from ddr_replay.logs.rosbag2 import FolderInfo, make_tmpdir, read_folder
from ddr_replay.logs.storage import Storage

SCENARIO_KEY = "ddr_replay.scenario"  # custom_data key (rosbag2) / metadata record (MCAP) of a scenario


@dataclass(frozen=True)
class ReadOptions:
    """How to open a log: type sources and damage handling."""

    distro: str | None = None  # ROS distribution typestore; None: the log's own, else humble / noetic
    msg_paths: tuple[Path, ...] = ()  # folders with <package>/msg/<Type>.msg
    salvage: bool = False  # read what precedes damage instead of failing
    time_offsets: tuple[tuple[str, float], ...] = ()  # (topic, s): its stamps are s late; moved by -s on reading


@dataclass(frozen=True)
class OpenedFiles:
    """The storages of one log, open, with what the files and a rosbag2 folder's metadata say."""

    path: Path  # the folder of a rosbag2 folder, else the file
    format: str  # "rosbag2", "rosbag1" or "mcap"
    storage: str  # "sqlite3", "mcap" or "rosbag1" ("+"-joined when split files differ)
    files: tuple[Path, ...]  # the storage files read (decompressed copies for file-compressed bags)
    storages: tuple[Storage, ...]
    problems: tuple[str, ...]
    custom_data: dict[str, str]
    folder: FolderInfo | None  # a rosbag2 folder's metadata.yaml, as read
    tmp: tempfile.TemporaryDirectory[str] | None  # holds the decompressed files; removed on close
    compressed_messages: bool  # every message is one zstd frame (rosbag2 compression mode "message")

    @property
    def ros_distro(self) -> str | None:
        return self.folder.ros_distro if self.folder else None


def open_files(path: Path, salvage: bool) -> OpenedFiles:
    """Open the storages at ``path``: a rosbag2 folder (or its metadata.yaml), a bare ``.db3`` /
    ``.mcap`` storage file, a plain MCAP file or a ROS 1 ``.bag``. Nothing is written into or beside
    the input (a file-compressed bag is decompressed into a temporary folder)."""
    kind = classify(path)
    problems: list[str] = []
    folder_info = None
    tmp = None
    if kind == "rosbag2-folder":
        folder = path if path.is_dir() else path.parent
        folder_info = read_folder(folder)
        problems += folder_info.problems
        files = folder_info.files
        if not files:
            why = [p for p in folder_info.problems if p.startswith("metadata.yaml names storage file")]
            raise LogError(
                "rosbag2 folder holds no storage file (.db3 or .mcap)" + "".join(f"; {w}" for w in why), path=folder
            )
        if folder_info.compression_mode == "file":
            tmp = make_tmpdir()
            files = decompress_files(files, Path(tmp.name))
        path = folder
    else:
        files = [path]

    storages: list[Storage] = []
    try:
        for f in files:
            storages.append(open_storage(f, salvage))
    except BaseException:
        for s in storages:
            s.close()
        if tmp is not None:
            tmp.cleanup()
        raise

    kinds = sorted({s.kind for s in storages})
    storage_kind = kinds[0] if len(kinds) == 1 else "+".join(kinds)
    if kind == "rosbag1":
        fmt = "rosbag1"
    elif kind == "mcap":
        fmt = "rosbag2" if "rosbag2" in set(getattr(storages[0], "metadata_records", ()) or ()) else "mcap"
    else:
        fmt = "rosbag2"
    custom: dict[str, str] = {}
    for s in storages:
        custom.update(s.custom_data)
    if folder_info is not None:
        custom.update(folder_info.custom_data)
        if folder_info.storage_identifier and folder_info.storage_identifier != storage_kind:
            problems.append(
                f"metadata.yaml says storage {folder_info.storage_identifier}; the files are {storage_kind}"
            )
    return OpenedFiles(
        path=path,
        format=fmt,
        storage=storage_kind,
        files=tuple(files),
        storages=tuple(storages),
        problems=tuple(problems),
        custom_data=custom,
        folder=folder_info,
        tmp=tmp,
        compressed_messages=bool(folder_info and folder_info.compression_mode == "message"),
    )


def close_files(storages: list[Storage], tmp: tempfile.TemporaryDirectory[str] | None) -> None:
    for s in storages:
        with contextlib.suppress(Exception):  # closing must not hide the real error
            s.close()
    if tmp is not None:
        tmp.cleanup()


def open_storage(path: Path, salvage: bool) -> Storage:
    """The storage that reads the file ``path``, by its signature; with ``salvage``, a damaged file
    is read up to its damage."""
    kind = sniff(path)
    try:  # (each reader imported only for its own kind of file)
        if kind == "sqlite3":
            from ddr_replay.logs.storage.sqlite_storage import Sqlite3Storage

            return Sqlite3Storage(path)
        if kind == "mcap":
            from ddr_replay.logs.storage.mcap_storage import McapStorage, is_ros2_profile, load_mcap_generic

            if not is_ros2_profile(path):
                return load_mcap_generic(path, salvage=salvage)
            try:
                return McapStorage(path)
            except LogDamagedError:
                # rosbags refuses files with schemas it does not know (protobuf, jsonschema): the record
                # reader says whether the file is really damaged; if not, those topics are reported
                return load_mcap_generic(path, salvage=False)
        if kind == "rosbag1":
            from ddr_replay.logs.storage.rosbag1_storage import Rosbag1Storage

            return Rosbag1Storage(path)
    except LogDamagedError:
        if not salvage:
            raise
        return salvage_storage(path)
    if kind == "empty":
        raise LogDamagedError("storage file is empty (0 bytes)", path=path)
    raise LogError(f"not a storage file this reader knows (signature: {kind})", path=path)


def salvage_storage(path: Path) -> Storage:
    """The messages of the damaged file ``path`` that precede its damage, as a storage."""
    from ddr_replay.logs.storage.mcap_storage import load_mcap_generic
    from ddr_replay.logs.storage.rosbag1_storage import salvage_rosbag1
    from ddr_replay.logs.storage.sqlite_storage import salvage_sqlite3

    kind = sniff(path)
    if kind == "sqlite3":
        return salvage_sqlite3(path)
    if kind == "mcap":
        return load_mcap_generic(path, salvage=True)
    if kind == "rosbag1":
        return salvage_rosbag1(path)
    raise LogDamagedError(f"nothing to salvage: not a known storage (signature: {kind})", path=path)


def read_scenario(custom_data: dict[str, str]) -> tuple[dict | None, str | None]:
    """The scenario a generated log carries and, where its text is not a JSON object, the problem."""
    from ddr_replay.jsonio import loads

    text = custom_data.get(SCENARIO_KEY)
    if not text:
        return None, None
    try:
        value = loads(text, "scenario in the log")
    except ConfigError as err:
        return None, f"{err.message}; ignored"
    return (value if isinstance(value, dict) else None), None
