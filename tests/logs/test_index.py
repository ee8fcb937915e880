"""Answers taken from a log's index alone (no pass over the messages), and the read cache, must
agree with what a full pass over the messages says."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay.logs import open_log

REAL = [
    "robot_localization/test2.bag",
    "rosbag2/sqlite3/talker",
    "rosbag2/mcap/talker",
    "rosbag2/mcap/wbag",
    "rosbag2/empty_bag",
    "comprobo24/drive_square",
    "abitobot/rosbag",
]


@pytest.mark.parametrize("name", REAL)
def test_quick_summary_matches_the_full_pass(shared_data, name):
    with open_log(shared_data / name) as quick, open_log(shared_data / name) as full:
        messages, first, last, duration = quick.quick_summary()
        assert quick.topic_types() == {n: t.msgtype for n, t in full.topics().items()}
        assert messages == full.message_count
        assert (first, last) == (full.start_ns, full.end_ns)
        assert duration == pytest.approx(full.duration_s, abs=1e-9)


def test_quick_summary_of_sample_logs():
    # A sample log's content: its topics at their rates over the 1 s lead-in and 75 s of control (the
    # last /odom_rf2o arrives 150 ms after its scan), as the full pass counts them
    with (
        open_log("sample_logs/create3_intelligent_rugged") as log,
        open_log("sample_logs/create3_intelligent_rugged") as full,
    ):
        messages, _first, _last, duration = log.quick_summary()
        counts = {name: t.count for name, t in full.topics().items()}
    assert messages == sum(counts.values()) == full.message_count
    assert counts["/imu"] == 7601 and counts["/odom"] == 1521 and counts["/scan"] == 586
    assert 76.0 <= duration <= 76.16


def test_prefetch_and_cache_give_what_a_plain_read_gives():
    topics = ["/odom", "/imu", "/visual_odom"]
    with open_log("sample_logs/create3_intelligent_rugged") as one_by_one:
        plain = {t: one_by_one.read(t) for t in topics}
    with open_log("sample_logs/create3_intelligent_rugged") as log:
        log.prefetch(topics)
        fetched = log.read_many(topics)
        for topic in topics:
            a, b = plain[topic], fetched[topic]
            np.testing.assert_array_equal(a.t_ns, b.t_ns)
            for key, value in vars(a).items():
                if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
                    np.testing.assert_array_equal(value, getattr(b, key), err_msg=f"{topic} {key}")
        again = log.read("/odom")
        assert again is fetched["/odom"]  # cached: read once, shared
        with pytest.raises(ValueError):
            again.t_ns[0] = 0  # shared records are read-only


def test_message_frames_with_and_without_their_content_size():
    """Per-message compressed bags: rosbag2 writes each frame with its size; a streaming writer does
    not, and such a frame still decompresses (through the general reader)."""
    import zstandard

    from ddr_replay.logs.compression import decompress_message

    payload = bytes(range(256)) * 7
    sized = zstandard.ZstdCompressor().compress(payload)
    stream = zstandard.ZstdCompressor(write_content_size=False).compressobj()
    unsized = stream.compress(payload) + stream.flush()
    assert zstandard.get_frame_parameters(unsized).content_size == zstandard.CONTENTSIZE_UNKNOWN
    assert decompress_message(sized) == payload
    assert decompress_message(unsized) == payload
