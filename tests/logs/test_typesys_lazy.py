"""A log's stored definitions are checked without rosbags' code generation (15-25 ms a type): complete
and laying the first message out exactly; the (de)serializers are generated only when a message is
decoded one at a time."""

from __future__ import annotations

import pytest

from ddr_replay.logs.typesys import TypeResolver

HEADER = "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
SEP = "=" * 80 + "\n"
POINT = "Header header\nfloat64 x\nfloat64[2] y\n" + SEP + HEADER


def _point(frame: str = "map") -> bytes:
    import struct

    f = frame.encode()
    return struct.pack("<III", 7, 1, 2) + struct.pack("<I", len(f)) + f + struct.pack("<3d", 1.5, 2.5, 3.5)


def test_a_complete_definition_that_lays_out_the_sample_generates_no_code():
    decoder, note = TypeResolver(ros1=True, distro=None, msg_types={}).resolve("demo/msg/Point", POINT, "msg", _point())
    assert decoder is not None and decoder.source == "log" and note is None
    assert decoder.typestore.cache == {}  # rosbags' generated (de)serializers: none yet
    msg = decoder.deserialize(_point("odom"))  # one message at a time: generated now
    assert (msg.header.frame_id, msg.x, list(msg.y)) == ("odom", 1.5, [2.5, 3.5])


def test_a_definition_missing_a_type_is_incomplete():
    text = "Header header\nfoo/Bar bar\n" + SEP + HEADER
    decoder, note = TypeResolver(ros1=True, distro=None, msg_types={}).resolve("foo/msg/Thing", text, "msg", b"x" * 20)
    assert decoder is None
    assert note is not None and "foo/msg/Bar" in note
    assert note.startswith("stored definition of foo/msg/Thing is incomplete")


@pytest.mark.parametrize("cut", [1, 9])
def test_a_sample_the_definition_does_not_fit_is_wrong(cut):
    decoder, note = TypeResolver(ros1=True, distro=None, msg_types={}).resolve(
        "demo/msg/Point", POINT, "msg", _point()[:-cut]
    )
    assert decoder is None
    assert note is not None and "stored definition of demo/msg/Point is wrong" in note
