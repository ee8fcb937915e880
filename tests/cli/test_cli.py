"""The ddr-replay command line: outputs, exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay import __version__, geometry
from tests.helpers import DT, T0, odom_truth, tree_digest, write_create3_log

runner = CliRunner()


def run(*args: str):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def log_path(tmp_path):
    return write_create3_log(tmp_path / "run", "mcap", n=30, scenario={"preset": "create3", "seed": 3})


def test_version_and_help():
    result = run("--version")
    assert result.exit_code == 0 and result.stdout.strip() == f"ddr-replay {__version__}"
    result = run("--help")
    assert result.exit_code == 0 and "info" in result.stdout and "export" in result.stdout


def test_info_json_single_and_several(log_path, tmp_path):
    result = run("info", log_path, "--json")
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert isinstance(data, dict)
    for key in ("path", "format", "storage", "start_ns", "end_ns", "duration_s", "message_count", "topics", "roles"):
        assert key in data
    assert data["scenario"] == {"preset": "create3", "seed": 3}
    topic = next(t for t in data["topics"] if t["name"] == "/odom")
    assert set(topic) >= {"name", "type", "count", "rate_hz", "decodable", "problem"}
    other = write_create3_log(tmp_path / "other.bag", "rosbag1", n=5)
    result = run("info", log_path, other, "--json")
    assert result.exit_code == 0
    data = json.loads(result.stdout)
    assert isinstance(data, list) and [d["format"] for d in data] == ["rosbag2", "rosbag1"]


def test_info_table(log_path):
    result = run("info", log_path)
    assert result.exit_code == 0
    assert "/odom" in result.stdout and "nav_msgs/msg/Odometry" in result.stdout
    assert "roles: wheel_odom=/odom" in result.stdout


def test_info_role_override(log_path):
    result = run("info", log_path, "--json", "--role", "cmd_vel=/cmd_vel", "--role", "ground_truth=/odom")
    assert result.exit_code == 0
    roles = json.loads(result.stdout)["roles"]
    assert roles["ground_truth"] == "/odom" and "wheel_odom" not in roles


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["info", "/no/such/log"], "/no/such/log: no such file or folder"),
        (["info", "{log}", "--distro", "rolling2"], "--distro 'rolling2' is not a ROS distribution"),
        (["info", "{log}", "--role", "wheel=/odom"], "--role 'wheel': unknown role"),
        (["info", "{log}", "--msg-path", "/no/such/dir"], "--msg-path /no/such/dir: not a directory"),
        (["export", "{log}", "--topic", "/nope", "-o", "{tmp}/x.csv"], "no topic /nope in this log"),
        (["export", "{log}", "--topic", "/cmd_vel", "-o", "{tmp}/x.tum"], "TUM needs poses"),
        (["export", "{log}", "--topic", "/odom", "-o", "{tmp}/x.csv", "--time", "sim"], "--time 'sim'"),
        (["export", "{log}", "--topic", "/odom", "-o", "{log}/inside.csv"], "into the input log"),
        (["export", "{log}", "--topic", "/odom", "-o", "{tmp}/missing_dir/x.csv"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(log_path, tmp_path, args, message):
    args = [a.format(log=log_path, tmp=tmp_path) for a in args]
    result = run(*args)
    assert result.exit_code == 2, result.stdout + result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("ddr-replay: error: ")
    assert message in lines[0]
    assert "Traceback" not in result.stderr


def test_undecodable_topic_names_type_and_fix(shared_data, tmp_path):
    result = run("export", shared_data / "comprobo24/drive_square", "--topic", "/accel", "-o", tmp_path / "a.csv")
    assert result.exit_code == 2
    assert "neato2_interfaces/msg/Accel" in result.stderr and "--msg-path" in result.stderr


def test_truncated_log_suggests_salvage(tmp_path):
    path = write_create3_log(tmp_path / "cut.bag", "rosbag1", n=50)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    result = run("info", path)
    assert result.exit_code == 2 and "--salvage" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    result = run("info", path, "--salvage", "--json")
    assert result.exit_code == 0
    assert json.loads(result.stdout)["salvage"][0].startswith("cut.bag: recovered")


def test_export_csv_values(log_path, tmp_path):
    out = tmp_path / "odom.csv"
    result = run("export", log_path, "--topic", "/odom", "-o", out)
    assert result.exit_code == 0, result.stderr
    frame = pd.read_csv(out)
    truth = odom_truth(np.arange(30))
    np.testing.assert_allclose(frame["x"], truth["x"])
    np.testing.assert_allclose(frame["vx"], truth["vx"])
    np.testing.assert_array_equal(frame["t_ns"], T0 + np.arange(30) * DT - 1_000_000)
    assert (frame["frame_id"] == "odom").all()


def test_export_parquet_and_force(log_path, tmp_path):
    out = tmp_path / "imu.parquet"
    assert run("export", log_path, "--topic", "/imu", "-o", out).exit_code == 0
    frame = pd.read_parquet(out)
    np.testing.assert_allclose(frame["wz"], 0.5 + 0.01 * np.arange(60))
    before = out.read_bytes()
    result = run("export", log_path, "--topic", "/odom", "-o", out)
    assert result.exit_code == 2 and "--force" in result.stderr
    assert out.read_bytes() == before
    assert run("export", log_path, "--topic", "/odom", "-o", out, "--force").exit_code == 0
    assert len(pd.read_parquet(out)) == 30


def test_export_tum_is_what_evo_reads(log_path, tmp_path):
    out = tmp_path / "odom.tum"
    assert run("export", log_path, "--topic", "/odom", "-o", out, "--format", "tum").exit_code == 0
    table = np.loadtxt(out)
    assert table.shape == (30, 8)  # timestamp tx ty tz qx qy qz qw
    np.testing.assert_allclose(table[:, 0], (T0 + np.arange(30) * DT - 1_000_000) / 1e9, rtol=0, atol=1e-6)
    np.testing.assert_allclose(table[:, 1], odom_truth(np.arange(30))["x"])
    np.testing.assert_allclose(geometry.yaw(table[:, 4:8]), odom_truth(np.arange(30))["yaw"], atol=1e-8)
    first = out.read_text().splitlines()[0].split()
    assert first[0] == f"{(T0 - 1_000_000) // 10**9}.{(T0 - 1_000_000) % 10**9:09d}"  # exact nanoseconds


def test_export_log_time(log_path, tmp_path):
    out = tmp_path / "odom.csv"
    assert run("export", log_path, "--topic", "/odom", "-o", out, "--time", "log").exit_code == 0
    np.testing.assert_array_equal(pd.read_csv(out)["t_ns"], T0 + np.arange(30) * DT)


def test_export_never_touches_the_input(log_path, tmp_path):
    before = tree_digest(log_path)
    run("export", log_path, "--topic", "/odom", "-o", tmp_path / "o.csv")
    assert tree_digest(log_path) == before


def test_quiet_silences_warnings(tmp_path):
    path = write_create3_log(tmp_path / "z", "sqlite3", n=5, zero_stamps=("/odom",))
    loud = run("export", path, "--topic", "/odom", "-o", tmp_path / "a.csv")
    assert "header stamps are zero" in loud.stderr
    quiet = run("-q", "export", path, "--topic", "/odom", "-o", tmp_path / "b.csv")
    assert quiet.exit_code == 0 and quiet.stderr.strip() == ""


def test_each_warning_once_though_stages_read_the_log_again(tmp_path):
    # run reads /odom for the EKF and again for the tracks: the same warning was printed twice
    path = write_create3_log(tmp_path / "z", "sqlite3", n=40, zero_stamps=("/odom",))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cli.main",
            "run",
            str(path),
            "-o",
            str(tmp_path / "r"),
            "--no-recording",
            "--no-figures",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("/odom: 40 of 40 header stamps are zero") == 1


def test_console_script_exit_code_without_traceback(tmp_path):
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(b"not sqlite" * 20)
    proc = subprocess.run([sys.executable, "-m", "cli.main", "info", str(garbage)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        == f"ddr-replay: error: {garbage}: not a ROS log: unknown file signature (expected rosbag2, MCAP or ROS 1 bag)"
    )


def test_usage_error_exit_2():
    assert run("export").exit_code == 2
    assert run("frobnicate").exit_code == 2


def test_quiet_after_the_command(tmp_path):
    """Users write `ddr-replay run LOG -q`: the console script accepts the global flags anywhere."""
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(b"not sqlite" * 20)
    proc = subprocess.run(
        [sys.executable, "-m", "cli.main", "info", str(garbage), "-q"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "not a ROS log" in proc.stderr and "No such option" not in proc.stderr
