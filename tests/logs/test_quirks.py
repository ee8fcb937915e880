"""Quirks that real logs and their libraries show, each reproduced on a log written here."""

from __future__ import annotations

import logging
import shutil
import sqlite3

import numpy as np
import pytest
import yaml

from ddr_replay import pipeline
from ddr_replay.errors import TopicError
from ddr_replay.logs import open_log
from ddr_replay.logs.typesys import writer_typestore
from tests.helpers import DT, T0, odom_truth, write_create3_log


def db_of(folder):
    (db,) = folder.glob("*.db3")
    return db


def counts(result):
    return {t["name"]: t["count"] for t in result["topics"]}


def test_1_metadata_lists_topics_in_another_order(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=12)
    meta = folder / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"]["topics_with_message_count"].reverse()
    meta.write_text(yaml.safe_dump(doc))
    result = pipeline.info(folder)
    assert counts(result)["/odom"] == 12 and counts(result)["/imu"] == 24
    assert result["problems"] == []
    with open_log(folder) as log:
        assert len(log.read("/odom")) == 12


def test_1_metadata_counts_that_disagree_are_reported(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=12)
    meta = folder / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    for entry in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == "/odom":
            entry["message_count"] = 99
    meta.write_text(yaml.safe_dump(doc))
    result = pipeline.info(folder)
    assert counts(result)["/odom"] == 12
    assert "metadata.yaml counts 99 messages on /odom; the storage holds 12" in result["problems"]


def test_2_wrong_embedded_definition_falls_back_to_distro(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=8)
    good, _ = writer_typestore().generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)
    wrong = good.replace("geometry_msgs/TwistWithCovariance twist", "")  # drops the twist: a wrong layout
    assert wrong != good
    with sqlite3.connect(db_of(folder)) as db:
        db.execute(
            "UPDATE message_definitions SET encoded_message_definition = ? WHERE topic_type = ?",
            (wrong, "nav_msgs/msg/Odometry"),
        )
    topic = {t["name"]: t for t in pipeline.info(folder)["topics"]}["/odom"]
    assert topic["decodable"] and topic["definition"] == "humble typestore"
    assert "stored definition of nav_msgs/msg/Odometry is wrong" in topic["problem"]
    with open_log(folder) as log:
        odom = log.read("/odom")
    np.testing.assert_allclose(odom.linear_velocity[:, 0], odom_truth(np.arange(8))["vx"])


def test_3_rosbag2_folder_named_dot_bag(tmp_path):
    folder = write_create3_log(tmp_path / "session.bag", "mcap", n=6)
    result = pipeline.info(folder)
    assert result["format"] == "rosbag2" and counts(result)["/odom"] == 6


def test_4_metadata_names_missing_storage_files(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=6)
    db = db_of(folder)
    db.rename(folder / "renamed_0.db3")
    result = pipeline.info(folder)
    assert counts(result)["/odom"] == 6
    assert any(f"names storage file {db.name}, which does not exist" in p for p in result["problems"])


def test_5_service_event_topics_are_skipped(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "srv"
    ts = writer_typestore()
    f_odom = None
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        from ddr_replay.logs.messages import MessageFactory

        f_odom = MessageFactory(ts)
        c1 = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        c2 = w.add_connection(
            "/add_two_ints/_service_event",
            "example_interfaces/srv/AddTwoInts_Event",
            msgdef="int64 a\nint64 b\n---\nint64 sum\n",
            rihs01="RIHS01_" + "0" * 64,
        )
        for i in range(5):
            w.write(
                c1,
                T0 + i * DT,
                ts.serialize_cdr(f_odom.odometry_2d(T0 + i * DT, i, 0, 0, 0, 0), "nav_msgs/msg/Odometry"),
            )
            w.write(c2, T0 + i * DT + 1, b"\x00\x01\x00\x00" + bytes(24))
    # The peer refuses the whole log because of the service-event connection ...
    with pytest.raises(Exception), AnyReader([path]) as reader:  # noqa: B017 - whichever rosbags raises
        list(reader.messages())
    # ... this reader reports the topic and reads the rest.
    topics = {t["name"]: t for t in pipeline.info(path)["topics"]}
    assert topics["/add_two_ints/_service_event"]["decodable"] is False
    assert "service event" in topics["/add_two_ints/_service_event"]["problem"]
    assert topics["/add_two_ints/_service_event"]["count"] == 5
    with open_log(path) as log:
        assert len(log.read("/odom")) == 5
        with pytest.raises(TopicError, match="service event"):
            log.read("/add_two_ints/_service_event")


def test_6_and_9_no_stored_definitions_create3_types_decode(tmp_path):
    # A Humble sqlite3 bag: no message_definitions table at all. Create3 types come from the
    # bundled irobot_create_msgs, the standard ones from the humble typestore.
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=7)
    with sqlite3.connect(db_of(folder)) as db:
        db.execute("DROP TABLE message_definitions")
    topics = {t["name"]: t for t in pipeline.info(folder)["topics"]}
    assert topics["/wheel_vels"]["definition"] == "irobot_create_msgs (bundled)"
    assert topics["/odom"]["definition"] == "humble typestore"
    assert all(t["decodable"] for t in topics.values())
    with open_log(folder) as log:
        wv = log.read("/wheel_vels")
        ticks = log.read("/wheel_ticks")
        mouse = log.read("/mouse")
        slip = log.read("/slip_status")
    np.testing.assert_allclose(wv.velocity_left, 8.0 + np.arange(7))
    np.testing.assert_allclose(wv.velocity_right, 9.0 + np.arange(7))
    np.testing.assert_array_equal(ticks.ticks_right, -10 * np.arange(7))
    np.testing.assert_allclose(mouse.integrated_y, np.float32(-0.002 * np.arange(7)))
    np.testing.assert_array_equal(mouse.last_squal, 100 + np.arange(7) % 50)
    np.testing.assert_array_equal(slip.is_slipping, np.arange(7) % 3 == 0)


def test_7_zero_header_stamps_fall_back_to_log_time(tmp_path, caplog):
    folder = write_create3_log(tmp_path / "run", "mcap", n=10, zero_stamps=("/odom",))
    topics = {t["name"]: t for t in pipeline.info(folder)["topics"]}
    assert "header stamps are zero" in topics["/odom"]["problem"]
    with caplog.at_level(logging.WARNING, logger="ddr_replay"), open_log(folder) as log:
        odom = log.read("/odom")
    assert odom.time_source == "log"
    np.testing.assert_array_equal(odom.t_ns, T0 + np.arange(10) * DT)
    assert "header stamps are zero; ordered by log time" in caplog.text


def test_7_header_stamps_that_never_advance_fall_back_to_log_time(tmp_path, caplog):
    # a driver that set the stamp once: every message at one time gave the EKF no time between them
    import dataclasses

    from ddr_replay.timebase import order_by

    folder = write_create3_log(tmp_path / "run", "mcap", n=10)
    with open_log(folder) as log:
        odom = log.read("/odom")
    stuck = dataclasses.replace(odom, header_ns=np.full(len(odom), odom.header_ns[3]))
    with caplog.at_level(logging.WARNING, logger="ddr_replay"):
        ordered = order_by(stuck, "header", has_header=True)
    assert ordered.time_source == "log"
    np.testing.assert_array_equal(ordered.t_ns, odom.log_ns)
    assert "/odom: its header stamps are all equal" in caplog.text
    assert order_by(odom, "header", has_header=True).time_source == "header"  # stamps that advance: kept


def test_7_header_stamps_in_another_clock_domain(tmp_path):
    # The IMU stamps in boot time (about 3 hours since power-on); the rest in wall time.
    boot = -(T0 - 3 * 3600 * 10**9)
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=10, imu_stamp_offset_ns=boot)
    topics = {t["name"]: t for t in pipeline.info(folder)["topics"]}
    assert "another clock" in topics["/imu"]["problem"]
    assert topics["/odom"]["problem"] is None
    with open_log(folder) as log:
        alone = log.read("/imu")
        fused = log.read_many(["/odom", "/imu", "/cmd_vel"])
    assert alone.time_source == "header" and alone.t_ns[0] < 10**14  # boot time, as stamped
    imu = fused["/imu"]
    assert imu.time_source == "log+offset"
    # Moved onto the majority clock (wall time) through log time: odom's offset is -1 ms.
    np.testing.assert_array_equal(imu.t_ns, imu.log_ns - 1_000_000)
    assert fused["/odom"].time_source == "header"
    assert fused["/cmd_vel"].time_source == "log"


def test_7_sim_time_log_moves_unstamped_commands_onto_sim_clock(tmp_path):
    # Gazebo: every header in sim time (seconds since start), the recorder on wall time.
    sim = -(T0 - 100 * 10**9)
    folder = write_create3_log(tmp_path / "run", "mcap", n=10, stamp_offset_ns=sim)
    with open_log(folder) as log:
        fused = log.read_many(["/odom", "/imu", "/cmd_vel"])
    assert fused["/odom"].t_ns[0] == 100 * 10**9 - 1_000_000
    cmd = fused["/cmd_vel"]
    assert cmd.time_source == "log+offset"
    # /cmd_vel was logged 20 ns after /odom: on the sim clock it lands 20 ns after it, up to the
    # spread of the stamped topics' latencies (10 ns here).
    assert np.all(np.abs(cmd.t_ns - fused["/odom"].t_ns - 20) <= 10)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_8_empty_bag(tmp_path, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "empty"
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=9, storage_plugin=plugin) as w:
        w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=writer_typestore())
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["starting_time"]["nanoseconds_since_epoch"] > 9e18  # the sentinel
    result = pipeline.info(path)
    assert result["duration_s"] == 0 and result["message_count"] == 0
    assert result["start_ns"] is None
    assert result["topics"][0]["count"] == 0 and result["topics"][0]["rate_hz"] is None
    with open_log(path) as log:
        assert len(log.read("/odom")) == 0


def test_9_split_bag_merges_files_in_time_order(tmp_path):
    a = write_create3_log(tmp_path / "a", "sqlite3", n=10)
    b = tmp_path / "b"
    # The second file continues the first: same topics, later times.
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    with LogWriter(b, storage="sqlite3") as w:
        f = MessageFactory(w.ts)
        for i in range(10, 25):
            w.write("/odom", T0 + i * DT, f.odometry_2d(T0 + i * DT - 1_000_000, 0.1 * i, 1.0, 0.01 * i, 0.3, 0.5))
    split = tmp_path / "split"
    split.mkdir()
    shutil.copy(db_of(a), split / "split_0.db3")
    shutil.copy(db_of(b), split / "split_1.db3")
    doc = yaml.safe_load((a / "metadata.yaml").read_text())
    doc["rosbag2_bagfile_information"]["relative_file_paths"] = ["split_0.db3", "split_1.db3"]
    doc["rosbag2_bagfile_information"].pop("files", None)
    for entry in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == "/odom":
            entry["message_count"] = 25
    (split / "metadata.yaml").write_text(yaml.safe_dump(doc))
    result = pipeline.info(split)
    assert counts(result)["/odom"] == 25 and len(result["files"]) == 2
    assert result["problems"] == []
    with open_log(split) as log:
        odom = log.read("/odom")
    np.testing.assert_allclose(odom.position[:, 0], 0.1 * np.arange(25))


def test_9_type_name_without_msg(tmp_path):
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=5)
    with sqlite3.connect(db_of(folder)) as db:
        db.execute("UPDATE topics SET type = 'nav_msgs/Odometry' WHERE name = '/odom'")
        db.execute("DROP TABLE message_definitions")
    topics = {t["name"]: t for t in pipeline.info(folder)["topics"]}
    assert topics["/odom"]["type"] == "nav_msgs/msg/Odometry" and topics["/odom"]["decodable"]


def test_uncheckpointed_wal_is_read_without_touching_the_input(tmp_path):
    # A recorder killed before checkpointing leaves its last rows in the -wal file only: copy the
    # files while the writer still holds them open, as a crash would leave them.
    folder = write_create3_log(tmp_path / "run", "sqlite3", n=5)
    db_path = db_of(folder)
    db = sqlite3.connect(db_path)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA wal_autocheckpoint=0")
    raw = db.execute(
        "SELECT topic_id, timestamp, data FROM messages WHERE topic_id = "
        "(SELECT id FROM topics WHERE name = '/odom') ORDER BY timestamp DESC LIMIT 1"
    ).fetchone()
    db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)", (raw[0], raw[1] + DT, raw[2]))
    db.commit()
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    for name in ("metadata.yaml", db_path.name, db_path.name + "-wal"):
        shutil.copy(folder / name, crashed / name)
    db.close()
    assert (crashed / (db_path.name + "-wal")).stat().st_size > 0
    before = {p.name: p.read_bytes() for p in crashed.iterdir()}
    assert counts(pipeline.info(crashed))["/odom"] == 6
    assert {p.name: p.read_bytes() for p in crashed.iterdir()} == before
