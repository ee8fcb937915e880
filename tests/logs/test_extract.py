"""Typed extraction and the bulk decoder, against the values written and against rosbags."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import records
from ddr_replay.logs import open_log
from ddr_replay.logs.columns import decode_bulk, decode_columns, merge_groups, plan_layout
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.typesys import Decoder, writer_typestore
from ddr_replay.logs.writer import LogWriter
from tests.helpers import DT, T0

TS = writer_typestore()
F = MessageFactory(TS)


def decoder(msgtype: str, ros1: bool = False) -> Decoder:
    return Decoder(msgtype, writer_typestore("noetic") if ros1 else TS, ros1, "test")


def serialize(msg, msgtype):
    return bytes(TS.serialize_cdr(msg, msgtype))


def test_layout_offsets_match_rosbags_serializer():
    # Odometry after "odom" / "base_link": the floats start 8-aligned after the second string.
    msg = F.odometry(0, frame_id="odom", child_frame_id="base_link")
    layout = plan_layout(decoder("nav_msgs/msg/Odometry"), serialize(msg, "nav_msgs/msg/Odometry"))
    offsets = {p: o for p, o, _c, _s in layout.numbers}
    # 4 header + sec(4) + nanosec(4) + len(4) "odom\0"(5) -> 21; len at 24, "base_link\0" -> 38; align 8 -> 40
    assert offsets["header.stamp.sec"] == 4 and offsets["header.stamp.nanosec"] == 8
    assert offsets["pose.pose.position.x"] == 44
    assert layout.size == len(serialize(msg, "nav_msgs/msg/Odometry"))


@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "abcd", "abcdefg"])
def test_string_lengths_change_alignment(frame):
    msg = F.imu(123, frame_id=frame, angular_velocity=(1.0, 2.0, 3.0))
    raw = serialize(msg, "sensor_msgs/msg/Imu")
    (group,), rest = decode_bulk(decoder("sensor_msgs/msg/Imu"), [raw])
    assert rest.size == 0
    assert group.columns["header.frame_id"][0] == frame
    np.testing.assert_array_equal(group.columns["angular_velocity.z"], [3.0])


def test_rows_with_other_frame_ids_form_their_own_groups():
    msgs = [
        F.odometry(i, frame_id="odom" if i % 3 else "map", child_frame_id="base_link", position=(i, 0, 0))
        for i in range(9)
    ]
    data = [serialize(m, "nav_msgs/msg/Odometry") for m in msgs]
    groups = decode_columns(decoder("nav_msgs/msg/Odometry"), data)
    cols = merge_groups(groups, 9)
    assert list(cols["header.frame_id"]) == ["map" if i % 3 == 0 else "odom" for i in range(9)]
    np.testing.assert_array_equal(cols["pose.pose.position.x"], np.arange(9))


def test_same_length_but_different_strings_are_split_by_content():
    msgs = [F.odometry(0, frame_id=name, position=(k, 0, 0)) for k, name in enumerate(["odom", "map1", "odom"])]
    data = [serialize(m, "nav_msgs/msg/Odometry") for m in msgs]
    (group,), _rest = decode_bulk(decoder("nav_msgs/msg/Odometry"), data)
    assert list(group.columns["header.frame_id"]) == ["odom", "map1", "odom"]


def test_variable_length_sequences_tf():
    msgs = [
        F.tf_message([F.transform_stamped(10, "odom", "base_link", (1, 2, 3), (0, 0, 0, 1))]),
        F.tf_message(
            [
                F.transform_stamped(20, "odom", "base_link", (4, 5, 6), (0, 0, 0, 1)),
                F.transform_stamped(20, "base_link", "laser", (7, 8, 9), (0, 0, 0, 1)),
            ]
        ),
        F.tf_message([]),
    ]
    data = [serialize(m, "tf2_msgs/msg/TFMessage") for m in msgs]
    groups = decode_columns(decoder("tf2_msgs/msg/TFMessage"), data)
    assert sorted(g.rows.tolist() for g in groups) == [[0], [1], [2]]
    reference = decode_columns(decoder("tf2_msgs/msg/TFMessage"), data, bulk=False)
    for g in groups:
        (r,) = [r for r in reference if r.rows.tolist() == g.rows.tolist()]
        assert list(g.columns) == list(r.columns)
        for key in g.columns:
            np.testing.assert_array_equal(g.columns[key], r.columns[key])


def test_big_endian_cdr_decodes_through_rosbags():
    from rosbags.serde import SerdeError  # noqa: F401 - rosbags must be able to read it too

    msg = F.odometry(5, position=(1.5, -2.5, 0.0))
    little = serialize(msg, "nav_msgs/msg/Odometry")
    big = bytes(TS.serialize_cdr(msg, "nav_msgs/msg/Odometry", little_endian=False))
    assert big[1] == 0 and little[1] == 1
    groups = decode_columns(decoder("nav_msgs/msg/Odometry"), [little, big])
    cols = merge_groups(groups, 2)
    np.testing.assert_array_equal(cols["pose.pose.position.y"], [-2.5, -2.5])
    np.testing.assert_array_equal(cols["header.stamp.nanosec"], [5, 5])


def test_ros1_layout():
    ts1 = writer_typestore("noetic")
    f1 = MessageFactory(ts1)
    msgs = [f1.odometry(i * 1000, frame_id="odom", position=(i, 0.5, 0)) for i in range(4)]
    data = [bytes(ts1.serialize_ros1(m, "nav_msgs/msg/Odometry")) for m in msgs]
    (group,), rest = decode_bulk(decoder("nav_msgs/msg/Odometry", ros1=True), data)
    assert rest.size == 0
    np.testing.assert_array_equal(group.columns["pose.pose.position.x"], np.arange(4))
    np.testing.assert_array_equal(group.columns["header.stamp.nanosec"], np.arange(4) * 1000)


@pytest.mark.parametrize(
    ("msgtype", "make", "cls", "check"),
    [
        (
            "geometry_msgs/msg/TwistStamped",
            lambda i, t: F.twist_stamped(t, (0.1 * i, 0, 0), (0, 0, -0.2 * i)),
            records.TwistSamples,
            lambda s, i: (
                np.allclose(s.linear[:, 0], 0.1 * i)
                and np.allclose(s.angular[:, 2], -0.2 * i)
                and np.all(np.isnan(s.covariance))
            ),
        ),
        (
            "geometry_msgs/msg/TwistWithCovarianceStamped",
            lambda i, t: F.twist_with_covariance_stamped(
                t, (0.1 * i, 0, 0), (0, 0, 0.3), covariance=np.eye(6).reshape(-1) * i
            ),
            records.TwistSamples,
            lambda s, i: np.allclose(s.covariance[:, 5, 5], i) and np.allclose(s.linear[:, 0], 0.1 * i),
        ),
        (
            "geometry_msgs/msg/PoseStamped",
            lambda i, t: F.pose_stamped(t, (i, 2 * i, 0), (0, 0, 0, 1)),
            records.PoseSamples,
            lambda s, i: np.allclose(s.position[:, 1], 2 * i) and np.all(np.isnan(s.covariance)),
        ),
        (
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            lambda i, t: F.pose_with_covariance_stamped(
                t, (i, 0, 0), (0, 0, np.sin(0.05 * i), np.cos(0.05 * i)), covariance=np.eye(6).reshape(-1) * 0.1
            ),
            records.PoseSamples,
            lambda s, i: np.allclose(s.yaw_rad, 0.1 * i) and np.allclose(s.covariance[:, 0, 0], 0.1),
        ),
    ],
)
def test_typed_extraction_per_type(tmp_path, msgtype, make, cls, check):
    path = tmp_path / "log"
    i = np.arange(15)
    with LogWriter(path, storage="sqlite3") as w:
        for k in i:
            t = T0 + int(k) * DT
            w.write("/topic", t + 7, make(int(k), t), msgtype)
    with open_log(path) as log:
        series = log.read("/topic")
        reference = log.read("/topic", bulk=False)
    assert isinstance(series, cls) and len(series) == 15
    assert check(series, i)
    np.testing.assert_array_equal(series.header_ns, T0 + i * DT)
    for key, value in series.columns().items():
        if value.dtype != object:
            np.testing.assert_array_equal(value, reference.columns()[key], err_msg=key)


def test_header_time_orders_out_of_order_arrivals(tmp_path):
    # Messages logged in arrival order whose stamps are not: header ordering sorts them, log keeps them.
    path = tmp_path / "log"
    stamps = [5, 1, 3, 2, 4]
    with LogWriter(path, storage="mcap") as w:
        for k, s in enumerate(stamps):
            w.write("/odom", T0 + k * DT, F.odometry(T0 + s * DT, position=(s, 0, 0)))
    with open_log(path) as log:
        by_header = log.read("/odom")
        by_log = log.read("/odom", time="log")
    np.testing.assert_array_equal(by_header.position[:, 0], [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(by_log.position[:, 0], stamps)
    assert by_header.time_source == "header" and by_log.time_source == "log"
    np.testing.assert_array_equal(by_header.t_ns, T0 + np.arange(1, 6) * DT)


def test_generic_type_and_dataframe(tmp_path):
    path = tmp_path / "log"
    with LogWriter(path, storage="sqlite3") as w:
        JointState = w.ts.types["sensor_msgs/msg/JointState"]
        for k in range(6):
            msg = JointState(
                header=F.header(T0 + k * DT, "base"),
                name=["l", "r"],
                position=np.array([k, -k], float),
                velocity=np.array([0.5, 0.25]),
                effort=np.zeros(2),
            )
            w.write("/joint_states", T0 + k * DT, msg, "sensor_msgs/msg/JointState")
    with open_log(path) as log:
        js = log.read("/joint_states")
    assert isinstance(js, records.GenericSamples) and js.time_source == "header"
    np.testing.assert_array_equal(js.fields["position"][:, 1], -np.arange(6))
    frame = js.to_dataframe()
    assert list(frame["position.0"]) == list(range(6))
    assert list(frame["name[1]"]) == ["r"] * 6


def test_select_and_columns_of_records(tmp_path):
    from tests.helpers import write_create3_log

    path = write_create3_log(tmp_path / "run", "sqlite3", n=10)
    with open_log(path) as log:
        odom = log.read("/odom")
    part = odom.select(odom.position[:, 0] > 0.45)
    assert len(part) == 5 and part.pose_covariance.shape == (5, 6, 6)
    cols = odom.columns()
    assert {"t_ns", "x", "y", "z", "qx", "qw", "vx", "wz", "pose_cov_0", "twist_cov_35", "child_frame_id"} <= set(cols)
    assert len(odom) == 10  # select made a new record
