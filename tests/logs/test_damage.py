"""Damaged and truncated files: a clear LogDamagedError without --salvage, the messages before the
damage with it, and nothing written into the input either way."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.errors import LogDamagedError, LogError
from ddr_replay.logs import ReadOptions, open_log
from tests.helpers import odom_truth, tree_digest, write_create3_log

N = 300
TOTAL = {"sqlite3": 9 * N + 1, "mcap": 9 * N + 1, "mcap-file": 9 * N + 1, "rosbag1": 5 * N + 1}
CASES = [("sqlite3", ""), ("mcap", ""), ("mcap-file", ".mcap"), ("rosbag1", ".bag")]


def storage_file(path):
    return path if path.is_file() else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))


def truncate(path, fraction: float) -> None:
    """Cut the storage file at ``fraction`` of its messages (for MCAP: inside the chunk holding them)."""
    f = storage_file(path)
    data = f.read_bytes()
    cut = int(len(data) * fraction)
    if data.startswith(b"\x89MCAP0\r\n"):
        from mcap.reader import make_reader

        with f.open("rb") as fh:
            chunks = make_reader(fh).get_summary().chunk_indexes
        position = fraction * len(chunks)
        chunk = chunks[min(int(position), len(chunks) - 1)]
        cut = chunk.chunk_start_offset + int(chunk.chunk_length * (position - int(position) or fraction))
    f.write_bytes(data[:cut])


@pytest.mark.parametrize(("storage", "suffix"), CASES)
def test_truncated_file_is_a_clear_error(tmp_path, storage, suffix):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=N)
    truncate(path, 0.6)
    with pytest.raises(LogDamagedError, match=r"damaged or truncated.*`salvage`") as err:
        pipeline.info(path)
    assert storage_file(path).name in str(err.value)


@pytest.mark.parametrize(("storage", "suffix"), CASES)
def test_salvage_recovers_the_messages_before_the_cut(tmp_path, storage, suffix):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=N)
    truncate(path, 0.6)
    before = tree_digest(path)
    result = pipeline.info(path, ReadOptions(salvage=True))
    recovered = result["message_count"]
    assert 0.3 * TOTAL[storage] < recovered < TOTAL[storage]
    assert f"recovered {recovered} messages around the damage" in result["salvage"][0]
    with open_log(path, ReadOptions(salvage=True)) as log:
        odom = log.read("/odom")
    # What is recovered is the start of the log, exactly.
    k = len(odom)
    assert 0 < k < N
    np.testing.assert_allclose(odom.position[:, 0], odom_truth(np.arange(k))["x"])
    assert tree_digest(path) == before


@pytest.mark.parametrize(("storage", "suffix"), CASES)
def test_salvage_of_an_intact_file_changes_nothing(tmp_path, storage, suffix):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=20)
    result = pipeline.info(path, ReadOptions(salvage=True))
    assert "salvage" not in result
    assert result == pipeline.info(path)


def test_flipped_bytes_in_a_checksummed_chunk_are_detected(tmp_path):
    # mcap's writer checksums chunks (rosbags' MCAP writer writes CRC 0, so damage there is invisible).
    from mcap.reader import make_reader

    path = write_create3_log(tmp_path / "run.mcap", "mcap-file", n=N)
    with path.open("rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) == 1  # one zstd chunk holds every message
    chunk = chunks[0]
    data = bytearray(path.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 16] = bytes(b ^ 0xFF for b in data[middle : middle + 16])
    path.write_bytes(bytes(data))
    with pytest.raises(LogDamagedError, match="damaged"), open_log(path) as log:
        log.read("/odom")
    # A chunk that fails its checksum is dropped whole: here that is every message.
    with (
        open_log(path, ReadOptions(salvage=True)) as log,
        pytest.raises(LogDamagedError, match=r"beyond salvage.*checksum"),
    ):
        log.read("/odom")


def test_sqlite3_cut_at_the_very_end_is_not_silently_short(tmp_path):
    path = write_create3_log(tmp_path / "run", "sqlite3", n=N)
    truncate(path, 0.999)
    with pytest.raises(LogDamagedError, match="truncated: the header declares"):
        pipeline.info(path)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("garbage.bag", b"this is not a bag at all\n" * 10, "unknown file signature"),
        ("garbage.mcap", b"\x00\x01\x02" * 50, "unknown file signature"),
        ("empty.db3", b"", "file is empty"),
        ("old.bag", b"#ROSBAG V1.2\n" + bytes(64), "older than 2.0"),
    ],
)
def test_files_that_are_not_logs(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(LogError, match=message):
        pipeline.info(path)


def test_mcap_with_only_a_header_is_damaged(tmp_path):
    path = tmp_path / "cut.mcap"
    path.write_bytes(b"\x89MCAP0\r\n\x01\x10\x00\x00\x00\x00\x00\x00\x00")
    with pytest.raises(LogDamagedError):
        pipeline.info(path)


def test_missing_path(tmp_path):
    with pytest.raises(LogError, match="no such file or folder"):
        pipeline.info(tmp_path / "nope")


def test_folder_without_storage(tmp_path):
    (tmp_path / "empty_folder").mkdir()
    with pytest.raises(LogError, match=r"no metadata\.yaml"):
        pipeline.info(tmp_path / "empty_folder")


def test_bad_metadata_yaml_is_reported_and_storage_read(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=5)
    (folder / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    result = pipeline.info(folder)
    assert {t["name"]: t["count"] for t in result["topics"]}["/odom"] == 5
    assert any("metadata.yaml is not valid YAML" in p for p in result["problems"])
