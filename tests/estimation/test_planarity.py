"""two_d_mode on inputs that leave the plane: said, on the console and in the outputs, never silent."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app, global_flags_first
from ddr_replay import geometry
from ddr_replay.estimation.planarity import TILT_DEG, tilt_deg
from tests.helpers import write_create3_log

runner = CliRunner()


def run(*args):
    return runner.invoke(app, global_flags_first([str(a) for a in args]))


def test_tilt_is_the_angle_of_the_body_z_axis():
    """For roll r and pitch p (any yaw) the body's z axis makes arccos(cos r cos p) with the world's."""
    roll = np.array([0.0, 0.2, 0.0, -0.1, 0.3])
    pitch = np.array([0.0, 0.0, -0.15, 0.25, 0.3])
    q = geometry.from_rpy(roll, pitch, np.array([0.0, 1.0, -2.0, 3.0, 0.5]))
    expected = np.degrees(np.arccos(np.cos(roll) * np.cos(pitch)))
    np.testing.assert_allclose(tilt_deg(q), expected, atol=1e-9)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_tilted_imu_under_two_d_mode_is_said(tmp_path, storage):
    """An IMU rolled by 0.2 rad (11.5 deg) all the time: ekf and run (MCAP: the windowed replay) warn
    on stderr, in --json and in report.md; rolled by 0.05 rad (2.9 deg, a floor's unevenness), not."""
    tilted = write_create3_log(tmp_path / "tilted", storage, imu_roll_rad=0.2)
    e = run("ekf", tilted, "--preset", "paper", "--json")
    assert e.exit_code == 0, e.stderr
    (warning,) = json.loads(e.stdout)["warnings"]
    assert "two_d_mode" in warning and "/imu tilts more than 5 deg in 100% of its samples (up to 11.5 deg)" in warning
    assert "drift" not in warning  # an IMU's tilt is measured against gravity
    assert f"ddr-replay: warning: {warning}" in e.stderr.splitlines()
    r = run("-q", "run", tilted, "-o", tmp_path / "r", "--no-recording", "--no-figures")
    assert r.exit_code == 0, r.stderr
    assert r.stderr.splitlines() == [f"ddr-replay: warning: {warning}"]
    assert warning in (tmp_path / "r" / "report.md").read_text()
    m = run("-q", "metrics", tilted, "--json")  # Table I over the flattened path: said there too
    assert m.exit_code == 0, m.stderr
    assert json.loads(m.stdout)["warnings"] == [f"EKF: {warning}"]
    assert m.stderr.splitlines() == [f"ddr-replay: warning: EKF: {warning}"]
    flat = write_create3_log(tmp_path / "flat", storage, imu_roll_rad=0.05)
    assert np.degrees(0.05) < TILT_DEG
    e = run("ekf", flat, "--preset", "paper", "--json")
    assert e.exit_code == 0 and json.loads(e.stdout)["warnings"] == [] and "warning" not in e.stderr


def test_the_jackal_on_its_slope(shared_data):
    """robot_localization's test2.bag: the Jackal climbs 0.74 m (the test's expected z); its IMU tilts
    beyond 5 deg in about half the samples. The paper preset (two_d_mode) says so; the test's own
    3-D configuration does not."""
    bag = shared_data / "robot_localization" / "test2.bag"
    paper = run("ekf", bag, "--preset", "paper", "--json")
    assert paper.exit_code == 0, paper.stderr
    (warning,) = json.loads(paper.stdout)["warnings"]
    assert "/imu/data tilts more than 5 deg" in warning
    three_d = run("ekf", bag, "--config", shared_data / "robot_localization" / "test_ekf_localization_node_bag2.yaml")
    assert three_d.exit_code == 0 and "warning" not in three_d.stderr


def test_several_logs_say_which_one_left_the_plane(tmp_path):
    """run on a folder: the warning names its log, on stderr (-q too) and in summary.md and
    summary.json; the flat log has none."""
    logs = tmp_path / "logs"
    logs.mkdir()
    write_create3_log(logs / "tilted.mcap", "mcap", imu_roll_rad=0.2)
    write_create3_log(logs / "flat.mcap", "mcap")
    r = run("-q", "run", logs, "-o", tmp_path / "out", "--no-recording", "--no-figures", "--workers", 1)
    assert r.exit_code == 0, r.stderr
    (line,) = r.stderr.splitlines()
    assert line.startswith("ddr-replay: warning: tilted.mcap: two_d_mode keeps the fused state on a plane")
    rows = {
        row["log"].rsplit("/", 1)[-1]: row
        for row in json.loads((tmp_path / "out" / "summary.json").read_text())["runs"]
    }
    assert rows["flat.mcap"]["warnings"] == [] and len(rows["tilted.mcap"]["warnings"]) == 1
    assert "- `tilted.mcap`: two_d_mode" in (tmp_path / "out" / "summary.md").read_text()


def _odometry(z: np.ndarray, roll: np.ndarray):
    from ddr_replay import records as rec

    n = len(z)
    t = np.arange(n, dtype=np.int64) * 50_000_000
    return rec.OdometrySamples(
        topic="/visual_odom",
        msgtype="nav_msgs/msg/Odometry",
        time_source="header",
        t_ns=t,
        header_ns=t,
        log_ns=t,
        frame_id=np.full(n, "odom", object),
        child_frame_id=np.full(n, "base_link", object),
        position=np.column_stack([np.zeros(n), np.zeros(n), z]),
        orientation=geometry.from_rpy(roll, np.zeros(n), np.zeros(n)),
        pose_covariance=np.zeros((n, 6, 6)),
        linear_velocity=np.zeros((n, 3)),
        angular_velocity=np.zeros((n, 3)),
        twist_covariance=np.zeros((n, 6, 6)),
    )


def test_an_odometry_that_climbs_is_said_with_its_caveat():
    """A pose source's height range beyond 0.1 m, or its tilt, is reported as what that input says, with
    the caveat that an odometry's height may be its drift (an IMU's tilt is against gravity: no caveat);
    0.08 m and 3 deg are not reported."""
    from ddr_replay.estimation.planarity import Tilt

    n = 100
    climbing = Tilt()
    climbing.add("/visual_odom", _odometry(np.linspace(0, 0.35, n), np.zeros(n)))
    note = climbing.note()
    assert note is not None and "/visual_odom changes height by 0.35 m" in note and "may also be its drift" in note
    level = Tilt()
    level.add("/visual_odom", _odometry(np.linspace(0, 0.08, n), np.full(n, np.radians(3.0))))
    assert level.note() is None


def test_the_mounting_is_taken_off():
    """An IMU mounted upside down (roll pi) on a body rolled by 0.1 rad reports its own frame's
    orientation, about 174 deg from the vertical; the body's tilt is 0.1 rad."""
    body = geometry.from_rpy(np.array([0.1]), np.array([0.0]), np.array([0.7]))
    mount = geometry.from_rpy(np.pi, 0.0, 0.3)
    sensor = geometry.multiply(body, mount[None])
    from ddr_replay.estimation.state import matrix_from_quaternion

    R_mount = matrix_from_quaternion(mount[None])[0]
    assert tilt_deg(sensor, R_mount)[0] == pytest.approx(np.degrees(0.1), abs=1e-9)
    assert tilt_deg(sensor)[0] == pytest.approx(180 - np.degrees(0.1), abs=1e-9)


def test_an_upside_down_imu_on_a_flat_floor_is_not_warned(tmp_path):
    """A log whose /tf_static mounts the IMU upside down (roll pi): level, no warning; on a body rolled
    by 0.2 rad, warned with the body's 11.5 deg, not the frame's 168.5."""
    level = write_create3_log(tmp_path / "level.mcap", "mcap", imu_mount_rpy=(np.pi, 0.0, np.pi / 2))
    e = run("ekf", level, "--preset", "paper", "--json")
    assert e.exit_code == 0 and json.loads(e.stdout)["warnings"] == [], e.stderr
    rolled = write_create3_log(tmp_path / "rolled.mcap", "mcap", imu_roll_rad=0.2, imu_mount_rpy=(np.pi, 0.0, 0.0))
    (warning,) = json.loads(run("ekf", rolled, "--preset", "paper", "--json").stdout)["warnings"]
    assert "(up to 11.5 deg)" in warning
