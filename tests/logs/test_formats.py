"""Every format and storage the reader opens, on logs written here with known content."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from ddr_replay import geometry, pipeline
from ddr_replay.logs import open_log
from tests.helpers import DT, T0, odom_truth, tree_digest, write_create3_log

STORAGES = [("sqlite3", ""), ("mcap", ""), ("mcap-file", ".mcap"), ("rosbag1", ".bag")]
SCENARIO = {
    "preset": "create3",
    "reference": {"kind": "circle", "cx": 0.0, "cy": 0.0, "r": 0.5, "omega": 0.5, "t0_ns": T0},
}


@pytest.mark.parametrize(("storage", "suffix"), STORAGES)
def test_roundtrip_values(tmp_path, storage, suffix):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=40)
    with open_log(path) as log:
        odom = log.read("/odom")
        imu = log.read("/imu")
        cmd = log.read("/cmd_vel")
    i = np.arange(40)
    truth = odom_truth(i)
    np.testing.assert_allclose(odom.position[:, 0], truth["x"])
    np.testing.assert_allclose(odom.position[:, 1], truth["y"])
    np.testing.assert_allclose(odom.yaw_rad, truth["yaw"], atol=1e-12)
    np.testing.assert_allclose(odom.linear_velocity[:, 0], truth["vx"])
    np.testing.assert_allclose(odom.angular_velocity[:, 2], truth["wz"])
    assert odom.pose_covariance.shape == (40, 6, 6)
    np.testing.assert_allclose(np.diagonal(odom.pose_covariance[0]), [0.01, 0.02, 1e6, 1e6, 1e6, 0.03])
    np.testing.assert_allclose(np.diagonal(odom.twist_covariance[0]), 2 * np.array([0.01, 0.02, 1e6, 1e6, 1e6, 0.03]))
    assert odom.time_source == "header"
    np.testing.assert_array_equal(odom.header_ns, T0 + i * DT - 1_000_000)
    np.testing.assert_array_equal(odom.log_ns, T0 + i * DT)
    assert set(odom.frame_id) == {"odom"} and set(odom.child_frame_id) == {"base_link"}
    assert len(imu) == 80
    np.testing.assert_allclose(imu.angular_velocity[:, 2], 0.5 + 0.01 * np.arange(80))
    np.testing.assert_allclose(cmd.angular[:, 2], 0.5 + 0.01 * i)
    assert cmd.time_source == "log" and np.all(np.isnan(cmd.covariance))


@pytest.mark.parametrize(
    ("storage", "suffix", "fmt", "kind"),
    [
        ("sqlite3", "", "rosbag2", "sqlite3"),
        ("mcap", "", "rosbag2", "mcap"),
        ("mcap-file", ".mcap", "mcap", "mcap"),
        ("rosbag1", ".bag", "rosbag1", "rosbag1"),
    ],
)
def test_info_json_fields(tmp_path, storage, suffix, fmt, kind):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=40, scenario=SCENARIO)
    result = pipeline.info(path)
    assert result["format"] == fmt and result["storage"] == kind
    topics = {t["name"]: t for t in result["topics"]}
    assert topics["/odom"]["count"] == 40 and topics["/imu"]["count"] == 80
    assert topics["/odom"]["rate_hz"] == pytest.approx(20.0)
    assert topics["/imu"]["rate_hz"] == pytest.approx(40.0, rel=1e-3)
    assert topics["/odom"]["type"] == "nav_msgs/msg/Odometry"
    assert all(t["decodable"] and t["problem"] is None for t in topics.values())
    assert result["start_ns"] == T0
    last_ns = T0 + 39 * DT + DT // 2 + 10  # the second /imu message of the last step
    assert result["end_ns"] == last_ns
    assert result["duration_s"] == pytest.approx((last_ns - T0) / 1e9, abs=1e-9)
    assert result["roles"]["wheel_odom"] == "/odom" and result["roles"]["imu"] == "/imu"
    assert result["roles"]["cmd_vel"] == "/cmd_vel"
    if storage == "rosbag1":
        assert "scenario" not in result  # ROS 1 bags have nowhere to keep one
    else:
        assert result["scenario"] == SCENARIO
        assert result["roles"]["wheel_vels"] == "/wheel_vels"


def test_plain_mcap_from_mcap_ros2_writer(tmp_path):
    """A plain MCAP written by mcap_ros2 (an independent writer) with ros2msg schemas."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    path = tmp_path / "plain.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        msgdef, _ = ts.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)
        schema = writer.register_msgdef("nav_msgs/msg/Odometry", msgdef)
        for i in range(25):
            t = T0 + i * DT
            q = geometry.from_rpy(0, 0, 0.02 * i)
            writer.write_message(
                "/odom",
                schema,
                {
                    "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "odom"},
                    "child_frame_id": "base_link",
                    "pose": {
                        "pose": {
                            "position": {"x": 0.5 * i, "y": -1.0, "z": 0.0},
                            "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
                        },
                        "covariance": [0.0] * 36,
                    },
                    "twist": {
                        "twist": {"linear": {"x": 0.25, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}},
                        "covariance": [0.0] * 36,
                    },
                },
                log_time=t + 5,
                publish_time=t + 5,
            )
        writer.finish()
    result = pipeline.info(path)
    assert result["format"] == "mcap" and result["topics"][0]["count"] == 25
    with open_log(path) as log:
        odom = log.read("/odom")
    np.testing.assert_allclose(odom.position[:, 0], 0.5 * np.arange(25))
    np.testing.assert_allclose(odom.yaw_rad, 0.02 * np.arange(25), atol=1e-12)
    np.testing.assert_array_equal(odom.header_ns, T0 + np.arange(25) * DT)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bare_storage_file(tmp_path, storage):
    folder = write_create3_log(tmp_path / "run", storage, n=20, scenario=SCENARIO)
    (bare,) = [p for p in folder.iterdir() if p.suffix in (".db3", ".mcap")]
    result = pipeline.info(bare)
    assert result["format"] == "rosbag2"
    assert {t["name"]: t["count"] for t in result["topics"]}["/odom"] == 20
    # The scenario also lives inside the storage file (sqlite metadata table / rosbag2 MCAP record).
    assert result["scenario"] == SCENARIO


def test_metadata_yaml_path_opens_folder(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=5)
    assert pipeline.info(folder / "metadata.yaml")["path"] == str(folder)


@pytest.mark.parametrize("version", [4, 5, 6, 7, 8, 9])
def test_metadata_versions(tmp_path, version):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=10, version=8 if version < 9 else 9)
    meta_path = folder / "metadata.yaml"
    doc = yaml.safe_load(meta_path.read_text())
    info = doc["rosbag2_bagfile_information"]
    info["version"] = version
    if version < 5:
        info.pop("files", None)
    if version < 6:
        info.pop("custom_data", None)
    if version < 7:
        for entry in info["topics_with_message_count"]:
            entry["topic_metadata"].pop("type_description_hash", None)
    if version < 8:
        info.pop("ros_distro", None)
    meta_path.write_text(yaml.safe_dump(doc))
    result = pipeline.info(folder)
    assert {t["name"]: t["count"] for t in result["topics"]}["/odom"] == 10
    assert result["problems"] == []


@pytest.mark.parametrize(("storage", "suffix"), STORAGES)
def test_reading_never_writes_into_the_log(tmp_path, storage, suffix):
    path = write_create3_log(tmp_path / f"run{suffix}", storage, n=10)
    before = tree_digest(path)
    listing = sorted(p.name for p in tmp_path.rglob("*"))
    pipeline.info(path)
    with open_log(path) as log:
        log.read("/odom")
        log.read_many(["/odom", "/imu", "/cmd_vel"])
    assert tree_digest(path) == before
    assert sorted(p.name for p in tmp_path.rglob("*")) == listing  # not even a -shm or -journal file


def test_transforms_and_lookup(tmp_path):
    path = write_create3_log(tmp_path / "run", "mcap", n=20)
    from ddr_replay.logs import TransformBuffer

    with open_log(path) as log:
        tf = log.transforms()
    assert tf is not None
    assert set(tf.child_frame_id) == {"base_link", "imu_link"}
    assert tf.is_static[list(tf.child_frame_id).index("imu_link")]
    buf = TransformBuffer(tf)
    stamp = T0 + 5 * DT - 1_000_000
    t, q = buf.lookup("odom", "base_link", stamp)
    np.testing.assert_allclose(t, [0.5, 1.0, 0.0], atol=1e-12)
    assert geometry.yaw(q) == pytest.approx(0.05)
    # Halfway between samples 5 and 6: interpolated.
    t, q = buf.lookup("odom", "base_link", stamp + DT // 2)
    np.testing.assert_allclose(t, [0.55, 1.0, 0.0], atol=1e-12)
    assert geometry.yaw(q) == pytest.approx(0.055)
    # The IMU sits 5 cm ahead of base_link, turned by +90 degrees.
    t, q = buf.lookup("base_link", "imu_link")
    np.testing.assert_allclose(t, [0.05, 0.0, 0.1], atol=1e-12)
    assert geometry.yaw(q) == pytest.approx(np.pi / 2)


def test_mcap_without_message_indexes(tmp_path):
    # Writers may skip message and chunk indexes; every message must still be found.
    from mcap.writer import IndexType, Writer

    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.typesys import writer_typestore

    ts = writer_typestore()
    f = MessageFactory(ts)
    path = tmp_path / "noindex.mcap"
    msgdef, _ = ts.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)
    with path.open("wb") as fh:
        w = Writer(fh, index_types=IndexType.NONE)
        w.start(profile="ros2", library="test")
        channel = w.register_channel(
            "/odom", "cdr", w.register_schema("nav_msgs/msg/Odometry", "ros2msg", msgdef.encode())
        )
        for i in range(12):
            t = T0 + i * DT
            w.add_message(
                channel,
                log_time=t,
                publish_time=t,
                data=bytes(ts.serialize_cdr(f.odometry(t, position=(i, 0, 0)), "nav_msgs/msg/Odometry")),
            )
        w.finish()
    with open_log(path) as log:
        assert log.topics()["/odom"].count == 12
        np.testing.assert_array_equal(log.read("/odom").position[:, 0], np.arange(12))
