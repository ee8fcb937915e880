"""The ROS 1 reader's own index (connections, chunk infos and chunk headers, without rosbags' pass over
every message's index record) against rosbags' Reader: the same channels, counts, time range and
messages, in rosbags' order, for rosbags' and ROS's record layouts and every chunk compression."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ddr_replay.logs.storage.rosbag1_storage import Rosbag1Storage

TYPES = {"/a": "std_msgs/msg/String", "/b": "std_msgs/msg/UInt32"}


def _write(path: Path, compression: str | None) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    String, UInt32 = store.types["std_msgs/msg/String"], store.types["std_msgs/msg/UInt32"]
    writer = Writer(path)
    if compression:
        writer.set_compression(Writer.CompressionFormat[compression])
    writer.chunk_threshold = 64 * 1024  # several chunks
    with writer:
        a = writer.add_connection("/a", "std_msgs/msg/String", typestore=store)
        b = writer.add_connection("/b", "std_msgs/msg/UInt32", typestore=store)
        for i in range(3000):  # equal stamps across the topics
            t = 1_000_000_000 + (i // 2) * 10_000_000
            if i % 3:
                writer.write(a, t, store.serialize_ros1(String(data="x" * (i % 400)), String.__msgtype__))
            else:
                writer.write(b, t, store.serialize_ros1(UInt32(data=i), UInt32.__msgtype__))
    return path


def _rosbags_view(path: Path):
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        channels = [(c.id, c.topic, c.msgtype, c.msgdef.data, c.msgcount) for c in reader.connections]
        messages = [(c.id, t, bytes(d)) for c, t, d in reader.messages()]
        span = (reader.message_count, reader.start_time, reader.end_time - 1)
    return channels, messages, span


def _ours(path: Path):
    storage = Rosbag1Storage(path)
    try:
        assert storage._reader is None  # the quick index, not rosbags' reader
        assert len(storage._chunks) > 3
        channels = [(c.key, c.topic, c.msgtype, c.definition, c.count) for c in storage.channels]
        raw = storage.read([c.key for c in storage.channels])
        messages = list(zip(raw.keys.tolist(), raw.log_ns.tolist(), list(raw.data), strict=True))
        return channels, messages, storage.quick_stats()
    finally:
        storage.close()


@pytest.mark.parametrize("compression", [None, "BZ2", "LZ4"])
def test_quick_index_reads_what_rosbags_reads(tmp_path, compression):
    path = _write(tmp_path / "two.bag", compression)
    assert _ours(path) == _rosbags_view(path)


def test_quick_index_on_a_recorded_bag(shared_data):
    """robot_localization's test2.bag: written by ROS's recorder (other header field order, bz2)."""
    path = shared_data / "robot_localization" / "test2.bag"
    ours, theirs = _ours(path), _rosbags_view(path)
    assert ours == theirs
    assert len(ours[1]) == 6121


def test_a_bag_the_quick_index_does_not_take_goes_to_rosbags(tmp_path):
    """A bag that is not indexed: rosbags' reader opens it and words the error."""
    from ddr_replay.errors import LogDamagedError

    path = _write(tmp_path / "two.bag", None)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = bytes(8)  # index_pos = 0: "not indexed"
    path.write_bytes(bytes(data))
    with pytest.raises(LogDamagedError, match="not indexed"):
        Rosbag1Storage(path)


def test_read_keeps_rosbags_order_for_a_subset(tmp_path):
    path = _write(tmp_path / "two.bag", "LZ4")
    storage = Rosbag1Storage(path)
    raw = storage.read([1])
    storage.close()
    _channels, messages, _span = _rosbags_view(path)
    expected = [m for m in messages if m[0] == 1]
    assert raw.keys.tolist() == [m[0] for m in expected] and raw.log_ns.tolist() == [m[1] for m in expected]
    assert list(raw.data) == [m[2] for m in expected]
    assert np.all(np.diff(raw.log_ns) >= 0)
