"""Bulk MCAP reads without a bytes object per message (logs.storage.packed), and a chunk's message
records found through its message index: the same messages, in the same order, as rosbags' reader."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from ddr_replay.logs import open_log
from ddr_replay.logs.storage.mcap_storage import McapStorage, _indexed_messages
from ddr_replay.logs.storage.packed import PackedBuilder, PackedData, concatenated, distinct

MCAPS = [  # zstd chunks, one file of a split bag, uncompressed chunks written by rosbag2's C++ plugin
    "rosbag2/mcap/talker/talker.mcap",
    "rosbag2/mcap/wbag/wbag_0.mcap",
    "abitobot/rosbag/rosbag2_2025_05_09-18_01_02_0.mcap",
]


def _rosbags_messages(path: Path) -> list[tuple[int, int, bytes]]:
    from rosbags.rosbag2.storage_mcap import McapReader

    reader = McapReader(path)
    reader.open()
    try:
        return [(c.id, t, bytes(d)) for c, t, d in reader.messages(reader.connections)]
    finally:
        reader.close()


def _read_all(path: Path):
    storage = McapStorage(path)
    try:
        return storage.read([c.key for c in storage.channels])
    finally:
        storage.close()


@pytest.mark.parametrize("name", MCAPS)
def test_bulk_read_gives_what_rosbags_reads(shared_data, name):
    raw = _read_all(shared_data / name)
    assert isinstance(raw.data, PackedData)
    assert list(zip(raw.keys.tolist(), raw.log_ns.tolist(), raw.data, strict=True)) == _rosbags_messages(
        shared_data / name
    )


def test_bulk_read_of_a_sample_log_gives_what_rosbags_reads():
    path = Path("sample_logs/create3_fbl_rugged/create3_fbl_rugged.mcap")  # schemas inside its first chunk
    raw = _read_all(path)
    assert list(zip(raw.keys.tolist(), raw.log_ns.tolist(), raw.data, strict=True)) == _rosbags_messages(path)


def test_a_sparse_topic_keeps_its_own_bytes_only():
    """A chunk is kept whole only where the wanted messages fill at least half of it: what a read
    holds is at most twice the messages' bytes, however many other topics share the chunks."""
    storage = McapStorage(Path("sample_logs/create3_fbl_rugged/create3_fbl_rugged.mcap"))
    try:
        for channel in storage.channels:
            data = storage.read([channel.key]).data
            assert isinstance(data, PackedData) and len(data) == channel.count, channel.topic
            assert sum(b.size for b in data.buffers) <= 2 * int(data.lengths.sum()), channel.topic
    finally:
        storage.close()


def test_windows_give_the_messages_a_whole_read_gives():
    topics = ["/odom", "/imu", "/tf"]
    with open_log("sample_logs/create3_fbl_rugged") as log:
        assert log.can_read_windows
        whole = {t: log.read(t, time="log") for t in topics}
        parts = list(log.windows(topics, seconds=7.0, time="log"))
    assert len(parts) > 5
    for t in topics:
        for name, column in whole[t].columns().items():
            joined = np.concatenate([p[t].columns()[name] for p in parts])
            np.testing.assert_array_equal(joined, column, err_msg=f"{t} {name}")


# -- a chunk's records located by its message index ----------------------------------------------


def _message(channel: int, log_time: int, data: bytes) -> bytes:
    return b"\x05" + struct.pack("<QHIQQ", 22 + len(data), channel, 7, log_time, log_time + 1) + data


def _chunk(records: list[bytes]) -> tuple[np.ndarray, list[int]]:
    offsets = np.cumsum([0] + [len(r) for r in records[:-1]]).tolist()
    return np.frombuffer(b"".join(records), np.uint8), offsets


SCHEMA = b"\x03" + struct.pack("<Q", 5) + b"abcde"  # a record that is not a message, 14 bytes


def test_index_locates_every_message_between_other_records():
    raw, at = _chunk([SCHEMA, _message(1, 50, b"odom!"), _message(2, 40, b"imu"), _message(1, 60, b"")])
    found = _indexed_messages(raw, [np.array([at[1], at[3]], np.uint64), np.array([at[2]], np.uint64)])
    assert found is not None
    keys, times, starts, lengths = found
    assert keys.tolist() == [1, 2, 1] and times.tolist() == [50, 40, 60] and lengths.tolist() == [5, 3, 0]
    assert [raw[s : s + n].tobytes() for s, n in zip(starts, lengths, strict=True)] == [b"odom!", b"imu", b""]


@pytest.mark.parametrize("case", ["one not listed", "one listed twice", "inside a record", "past the end", "none"])
def test_an_index_that_does_not_describe_the_chunk_is_not_used(case):
    raw, at = _chunk([SCHEMA, _message(1, 50, b"x" * 14), _message(2, 40, b""), _message(1, 60, b"z")])
    index = {
        "one not listed": [at[1], at[3]],  # the walk would meet the message at[2]
        "one listed twice": [at[1], at[2], at[2], at[3]],
        "inside a record": [at[1], at[2] + 1, at[3]],
        "past the end": [at[1], at[2], at[3], raw.size + 40],
        "none": [],
    }[case]
    assert _indexed_messages(raw, [np.array(index, np.uint64)]) is None


# -- the packed messages ------------------------------------------------------------------------------


def _packed() -> tuple[PackedData, list[bytes]]:
    buffers = [np.frombuffer(b"abcdef", np.uint8), np.frombuffer(b"0123456789", np.uint8)]
    data = PackedData(buffers, np.array([1, 0, 1, 0], np.int32), np.array([2, 1, 5, 0]), np.array([3, 2, 4, 6]))
    return data, [b"234", b"bc", b"5678", b"abcdef"]


def test_packed_messages_read_as_bytes():
    data, expected = _packed()
    assert len(data) == 4 and data[0] == expected[0] and data[-1] == expected[-1]
    assert list(data) == expected and all(type(d) is bytes for d in data)
    assert list(data[1:3]) == expected[1:3]
    assert list(data.take(np.array([3, 0]))) == [expected[3], expected[0]]
    assert list(concatenated([data, data.take(np.array([1]))])) == [*expected, expected[1]]
    assert concatenated([data, [b"q"]]) == [*expected, b"q"]


def test_gather_takes_the_same_bytes_from_each_message_in_any_buffer_order():
    data, expected = _packed()
    rows = np.array([0, 1, 2])  # buffers 1, 0, 1: not in buffer order
    block = data.gather(rows, 0, 2)  # (each message at least as long)
    assert [r.tobytes() for r in block] == [expected[i][:2] for i in rows]
    assert data.gather(np.array([0, 2]), 1, 2).tobytes() == b"3467"
    assert data.gather(np.array([2, 0]), 0, 3).tobytes() == b"567234"
    assert data.gather(rows, 0, 0).shape == (3, 0)


def test_builder_orders_by_log_time_and_keeps_storage_order_for_ties():
    out = PackedBuilder()
    first = np.frombuffer(b"AABB", np.uint8)
    second = np.frombuffer(b"CC", np.uint8)
    out.add(first, np.array([1, 2]), np.array([10, 30]), np.array([0, 2]), np.array([2, 2]))
    out.add(second, np.array([1]), np.array([10]), np.array([0]), np.array([2]))
    keys, log_ns, data = out.result()
    assert log_ns.tolist() == [10, 10, 30] and keys.tolist() == [1, 1, 2] and list(data) == [b"AA", b"CC", b"BB"]


def test_distinct_is_numpys_unique():
    values = np.random.default_rng(3).integers(-5, 40, 1000)
    np.testing.assert_array_equal(distinct(values), np.unique(values))
    assert distinct(np.zeros(0, np.int64)).size == 0


def test_a_log_time_past_int64_is_damage(shared_data, tmp_path):
    """A uint64 log time past 2^63 - 1 ns cannot be an int64 time: the file is damaged there (it was
    an OverflowError traceback); salvage keeps the messages before it."""
    from rosbags.rosbag2.storage_mcap import McapReader

    from ddr_replay.errors import LogDamagedError
    from ddr_replay.logs import ReadOptions

    src = shared_data / "abitobot/rosbag/rosbag2_2025_05_09-18_01_02_0.mcap"  # uncompressed chunks
    reader = McapReader(src)
    reader.open()
    chunk = list(reader.chunks)[1]
    reader.close()
    data = bytearray(src.read_bytes())
    first = chunk.chunk_start_offset + 9 + 40 + len(chunk.compression)  # the chunk's first record
    assert data[first] == 0x05
    struct.pack_into("<Q", data, first + 15, 2**63 + 5)  # its log time
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with open_log(bad) as log, pytest.raises(LogDamagedError, match=r"log time 9223372036854775813 ns is past"):
        log.read("/imu/data")
    with open_log(bad, ReadOptions(salvage=True)) as log:
        kept = log.read("/imu/data", time="log")
        assert log.salvage_notes and "log time" in log.salvage_notes[0]
    assert len(kept) > 0 and int(kept.log_ns.max()) < chunk.message_start_time  # only what precedes it
