"""Real logs recorded by others (../shared/data), checked against the facts in its README."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.errors import TopicError
from ddr_replay.logs import open_log
from tests.helpers import tree_digest


def topics_of(result: dict) -> dict[str, dict]:
    return {t["name"]: t for t in result["topics"]}


def test_sqlite3_talker_reordered_metadata_and_wrong_definition(shared_data):
    # metadata.yaml lists the topics in another order than the storage (quirk 1), and the stored
    # definition of rcl_interfaces/msg/Log is wrong (quirk 2): the humble typestore decodes it.
    result = pipeline.info(shared_data / "rosbag2/sqlite3/talker")
    topics = topics_of(result)
    assert result["format"] == "rosbag2" and result["storage"] == "sqlite3"
    assert {k: v["count"] for k, v in topics.items()} == {"/topic": 10, "/rosout": 10, "/parameter_events": 0}
    assert topics["/topic"]["type"] == "std_msgs/msg/String"
    assert topics["/rosout"]["type"] == "rcl_interfaces/msg/Log"
    assert topics["/rosout"]["decodable"] is True
    assert topics["/rosout"]["definition"] == "humble typestore"
    assert "stored definition of rcl_interfaces/msg/Log is wrong" in topics["/rosout"]["problem"]
    assert result["duration_s"] == pytest.approx(4.531, abs=5e-4)
    assert result["message_count"] == 20


def test_rosout_messages_decode_with_distro_definition(shared_data):
    with open_log(shared_data / "rosbag2/sqlite3/talker") as log:
        messages = [m for _t, m in log.messages("/rosout")]
        strings = [m for _t, m in log.messages("/topic")]
    assert len(messages) == 10
    assert messages[0].name == "minimal_publisher"
    assert messages[0].msg == "Publishing: 'Hello, world! 0'"
    assert [s.data for s in strings][:2] == ["Hello, world! 0", "Hello, world! 1"]


def test_mcap_talker(shared_data):
    result = pipeline.info(shared_data / "rosbag2/mcap/talker")
    topics = topics_of(result)
    assert result["format"] == "rosbag2" and result["storage"] == "mcap"
    assert {k: v["count"] for k, v in topics.items()} == {"/topic": 10, "/rosout": 10, "/parameter_events": 0}
    assert all(t["decodable"] for t in topics.values())


def test_split_mcap_bag_counts(shared_data):
    result = pipeline.info(shared_data / "rosbag2/mcap/wbag")
    counts = {t["name"]: t["count"] for t in result["topics"]}
    assert counts == {"AAA": 804, "BBB": 742, "CCC": 742, "DDD": 753, "EEE": 804, "FFF": 772, "GGG": 731, "HHH": 726}
    assert result["message_count"] == 6074
    assert len(result["files"]) == 5
    with open_log(shared_data / "rosbag2/mcap/wbag") as log:
        raw = log.read_raw("AAA")
    assert len(raw.data) == 804
    assert np.all(np.diff(raw.log_ns) >= 0)  # merged across the five files in time order


def test_empty_bag_duration_is_zero(shared_data):
    result = pipeline.info(shared_data / "rosbag2/empty_bag")
    assert result["message_count"] == 0
    assert result["duration_s"] == 0  # not the -9.2e9 s sentinel (quirk 8)
    assert result["start_ns"] is None and result["end_ns"] is None
    assert all(t["count"] == 0 for t in result["topics"])


def test_empty_bag_is_not_modified(shared_data):
    # The folder is read-only and carries -shm/-wal files: the reader must not touch them.
    before = tree_digest(shared_data / "rosbag2/empty_bag")
    pipeline.info(shared_data / "rosbag2/empty_bag")
    assert tree_digest(shared_data / "rosbag2/empty_bag") == before


def test_comprobo_custom_types_reported_not_fatal(shared_data):
    result = pipeline.info(shared_data / "comprobo24/drive_square")
    topics = topics_of(result)
    counts = {k: v["count"] for k, v in topics.items()}
    assert counts["/odom"] == 194 and counts["/cmd_vel"] == 365 and counts["/scan"] == 185
    assert counts["/tf"] == 585 and counts["/tf_static"] == 2
    assert result["duration_s"] == pytest.approx(41.3, abs=0.05)
    for name in ("/accel", "/bump"):
        assert topics[name]["decodable"] is False
        assert topics[name]["type"] in topics[name]["problem"]
        assert "--msg-path" in topics[name]["problem"]
    for name in ("/odom", "/cmd_vel", "/scan", "/tf", "/tf_static"):
        assert topics[name]["decodable"] is True
    assert result["roles"]["wheel_odom"] == "/odom"
    assert result["roles"]["cmd_vel"] == "/cmd_vel"
    # a rate only where there is one: the two latched /tf_static messages, 0.1 ms apart, read 9958 Hz
    assert topics["/tf_static"]["rate_hz"] is None
    assert topics["/odom"]["rate_hz"] == pytest.approx(193 / 41.3, rel=0.02)


def test_comprobo_standard_topics_read_and_custom_topic_errors(shared_data):
    with open_log(shared_data / "comprobo24/drive_square") as log:
        odom = log.read("/odom")
        cmd = log.read("/cmd_vel")
        assert len(odom) == 194 and len(cmd) == 365
        assert cmd.time_source == "log"  # Twist has no header
        with pytest.raises(TopicError, match=r"neato2_interfaces/msg/Accel.*--msg-path"):
            log.read("/accel")


def test_comprobo_custom_types_decode_with_msg_path(shared_data, tmp_path):
    # neato2_interfaces: Accel is three float32 (in g), Bump four uint8 switches; no header.
    pkg = tmp_path / "neato2_interfaces" / "msg"
    pkg.mkdir(parents=True)
    (pkg / "Accel.msg").write_text("float32 accel_x\nfloat32 accel_y\nfloat32 accel_z\n")
    (pkg / "Bump.msg").write_text("uint8 left_front\nuint8 left_side\nuint8 right_front\nuint8 right_side\n")
    from ddr_replay.logs import ReadOptions

    with open_log(shared_data / "comprobo24/drive_square", ReadOptions(msg_paths=(tmp_path,))) as log:
        topics = log.topics()
        accel = log.read("/accel")
    assert topics["/accel"].decodable and topics["/bump"].decodable
    assert topics["/accel"].definition_source == f"--msg-path {tmp_path}"
    assert len(accel) == 194
    # A robot standing on a floor measures about 1 g upwards.
    assert np.median(accel.fields["accel_z"]) == pytest.approx(1.0, abs=0.05)


def test_abitobot_sim_clock(shared_data):
    result = pipeline.info(shared_data / "abitobot/rosbag")
    topics = topics_of(result)
    assert topics["/imu/data"]["count"] == 4712
    assert topics["/imu/data"]["rate_hz"] == pytest.approx(49.5, abs=0.1)
    assert topics["/joint_states"]["count"] == 1866
    assert result["duration_s"] == pytest.approx(95.2, abs=0.05)
    # Gazebo stamps in sim time while rosbag2 logs wall time (quirk 7): reported, not fatal.
    assert "another clock" in topics["/imu/data"]["problem"]
    assert result["roles"]["imu"] == "/imu/data"


def test_abitobot_imu_ordered_by_sim_time(shared_data):
    with open_log(shared_data / "abitobot/rosbag") as log:
        imu = log.read("/imu/data")
    assert imu.time_source == "header"
    assert imu.t_ns[0] == 100_600_000_000  # the first stamp is 100.6 s of sim time
    assert np.all(np.diff(imu.t_ns) >= 0)
    assert imu.frame_id[0] == "abitobot/base_footprint/imu_sensor"


def test_ros1_bag_robot_localization(shared_data):
    result = pipeline.info(shared_data / "robot_localization/test2.bag")
    topics = topics_of(result)
    assert result["format"] == "rosbag1"
    assert topics["/jackal_velocity_controller/odom"]["count"] == 3060
    assert topics["/imu/data"]["count"] == 3061
    assert topics["/jackal_velocity_controller/odom"]["rate_hz"] == pytest.approx(50, abs=0.1)
    assert result["duration_s"] == pytest.approx(61.2, abs=0.01)
    with open_log(shared_data / "robot_localization/test2.bag") as log:
        odom = log.read("/jackal_velocity_controller/odom")
        imu = log.read("/imu/data")
    assert set(odom.frame_id) == {"odom"} and set(odom.child_frame_id) == {"base_link"}
    assert set(imu.frame_id) == {"base_link"}


BULK_CASES = [
    ("robot_localization/test2.bag", "/jackal_velocity_controller/odom"),
    ("robot_localization/test2.bag", "/imu/data"),
    ("abitobot/rosbag", "/imu/data"),
    ("comprobo24/drive_square", "/odom"),
    ("comprobo24/drive_square", "/cmd_vel"),
    ("comprobo24/drive_square", "/tf"),
    ("comprobo24/drive_square", "/scan"),
    ("abitobot/rosbag", "/joint_states"),
]


@pytest.mark.parametrize(("log_path", "topic"), BULK_CASES)
def test_bulk_decoding_equals_rosbags(shared_data, log_path, topic):
    """The bulk CDR / ROS 1 decoder gives exactly rosbags' values on real logs."""
    with open_log(shared_data / log_path) as log:
        fast = log.read(topic)
        reference = log.read(topic, bulk=False)
    a, b = fast.columns(), reference.columns()
    assert list(a) == list(b)
    for key in a:
        if a[key].dtype == object:
            assert list(a[key]) == list(b[key]), key
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_point_clouds_of_changing_size_read_as_ragged_columns(shared_data, tmp_path):
    # /projected_stable_scan: PointCloud2 whose width changes from message to message.
    with open_log(shared_data / "comprobo24/drive_square") as log:
        cloud = log.read("/projected_stable_scan")
    assert len(cloud) == 186 and len(set(cloud.fields["width"].tolist())) > 1
    sizes = np.array([len(d) for d in cloud.fields["data"]])
    np.testing.assert_array_equal(sizes, cloud.fields["width"] * cloud.fields["height"] * cloud.fields["point_step"])
    assert "header.frame_id" not in cloud.fields  # the header is in frame_id / header_ns
    frame = cloud.to_dataframe()
    assert len(frame["data"][0]) == sizes[0]
