"""ekf and run: lidar odometry derived from a LaserScan topic when the log has none (issue 17 item 3)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from cli.main import app
from tests.scan_odometry.test_scan_odometry import _write_scan_log

runner = CliRunner()


def test_ekf_fuses_lidar_odometry_derived_from_scans(tmp_path):
    _write_scan_log(tmp_path / "log")
    r = runner.invoke(app, ["ekf", str(tmp_path / "log"), "--preset", "paper", "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["scan_odom"]["fused"] and s["scan_odom"]["from"] == "/scan"
    assert s["sensors"]["lidar"]["topic"] == "/odom_scan" and s["sensors"]["lidar"]["used"] > 50
    assert any("derived from the scans" in n for n in s["notes"])
    off = json.loads(
        runner.invoke(app, ["ekf", str(tmp_path / "log"), "--preset", "paper", "--json", "--no-scan-odom"]).stdout
    )
    assert "scan_odom" not in off and "lidar" not in {k for k, v in off["sensors"].items() if v["topic"]}


def test_run_reports_and_repeats_the_derived_lidar_odometry(tmp_path):
    _write_scan_log(tmp_path / "log")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(tmp_path / "log"), "-o", str(out), "--no-recording", "--no-figures"])
    assert r.exit_code == 0, r.output
    assert "derived from the scans of /scan" in (out / "report.md").read_text()
    cfg = json.loads((out / "config.json").read_text())
    assert "/odom_scan" not in json.dumps(cfg["ekf"])  # the lidar input stays a role: the repeat derives it again
    again = runner.invoke(
        app,
        [
            "run",
            str(tmp_path / "log"),
            "-o",
            str(tmp_path / "again"),
            "--config",
            str(out / "config.json"),
            "--no-recording",
            "--no-figures",
        ],
    )
    assert again.exit_code == 0, again.output
