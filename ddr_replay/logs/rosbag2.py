"""rosbag2 folders: metadata.yaml read as advice, the storage files as the truth.

metadata.yaml is often wrong in real folders: topics listed in another order than the storage
(quirk 1), files renamed after recording (quirk 4), sentinel times in empty bags (quirk 8). The reader
takes topics, counts and times from the storage files and reports where metadata.yaml disagrees.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path, PurePath

from ddr_replay.errors import ConfigError
from ddr_replay.logs.detect import storage_files_in
from ddr_replay.yamlio import load_yaml, read_text

SUPPORTED_VERSIONS = range(1, 10)


@dataclass
class FolderInfo:
    folder: Path
    files: list[Path]
    storage_identifier: str | None = None
    version: int | None = None
    ros_distro: str | None = None
    compression_mode: str | None = None  # None, "file" or "message" (zstd)
    topic_counts: dict[str, int] = field(default_factory=dict)  # what metadata.yaml claims
    custom_data: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def custom_data_of(value) -> dict[str, str]:
    """rosbag2's custom_data (a map of string to string): scalar entries as strings; anything else
    (a list or map, which rosbag2 never writes) is left out rather than expanded into text."""
    if not isinstance(value, dict):
        return {}
    return {str(k): str(v) for k, v in value.items() if isinstance(v, str | int | float | bool)}


def read_folder(folder: Path) -> FolderInfo:
    meta_path = folder / "metadata.yaml"
    info = FolderInfo(folder=folder, files=[])
    meta: dict = {}
    if meta_path.is_file():
        try:
            doc = load_yaml(read_text(meta_path), where="metadata.yaml", path=meta_path)
            meta = doc.get("rosbag2_bagfile_information", {}) if isinstance(doc, dict) else {}
            if not isinstance(meta, dict) or not meta:
                info.problems.append(
                    "metadata.yaml has no rosbag2_bagfile_information; reading the storage files directly"
                )
                meta = {}
        except ConfigError as err:  # not YAML, or beyond the loader's bounds (an alias bomb, deep nesting)
            what = f"is {err.message}" if err.message.startswith("not valid") else f"unusable ({err.message})"
            info.problems.append(f"metadata.yaml {what}; reading the storage files directly")
    else:
        info.problems.append("no metadata.yaml; reading the storage files directly")

    version = meta.get("version")
    if isinstance(version, int):
        info.version = version
        if version not in SUPPORTED_VERSIONS:
            info.problems.append(
                f"metadata.yaml version {version} is newer than the known 1-9; reading the storage directly"
            )
    if isinstance(meta.get("storage_identifier"), str):
        info.storage_identifier = meta["storage_identifier"]
    if isinstance(meta.get("ros_distro"), str) and meta["ros_distro"]:
        info.ros_distro = meta["ros_distro"]
    mode = str(meta.get("compression_mode") or "").lower()
    if mode in ("file", "message"):
        fmt = str(meta.get("compression_format") or "")
        if fmt and fmt != "zstd":
            info.problems.append(f"compression format {fmt!r} is not supported (only zstd)")
        info.compression_mode = mode
    info.custom_data = custom_data_of(meta.get("custom_data"))
    counts = meta.get("topics_with_message_count") or []
    if not isinstance(counts, list):
        info.problems.append(f"metadata.yaml topics_with_message_count is not a list ({type(counts).__name__})")
        counts = []
    for entry in counts:
        try:
            info.topic_counts[entry["topic_metadata"]["name"]] = int(entry["message_count"])
        except (KeyError, TypeError, ValueError):
            continue

    paths = meta.get("relative_file_paths") or []
    if not isinstance(paths, list):
        info.problems.append(f"metadata.yaml relative_file_paths is not a list ({type(paths).__name__})")
        paths = []
    listed: list[Path] = []
    for p in (folder / PurePath(str(p)).name for p in paths):
        if p in listed:  # read once: a file named twice held its messages twice
            info.problems.append(f"metadata.yaml names storage file {p.name} more than once; reading it once")
        else:
            listed.append(p)
    missing = [p for p in listed if not p.is_file()]
    for p in missing:
        what = (
            "a folder, not a file"
            if p.is_dir()
            else "a broken symbolic link"
            if p.is_symlink()
            else "not a regular file"
            if p.exists()
            else "does not exist"
        )
        info.problems.append(
            f"metadata.yaml names storage file {p.name}, which " + ("is " if what[0] != "d" else "") + what
        )
    if listed and not missing:
        info.files = listed
    else:
        found = storage_files_in(folder)
        if missing and found:
            names = ", ".join(p.name for p in found)
            info.problems.append(f"reading the storage files found in the folder instead: {names}")
        info.files = found
    return info


def make_tmpdir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="ddr-replay-")
