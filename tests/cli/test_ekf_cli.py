"""ddr-replay ekf: outputs, the new log, and errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay.logs import open_log
from tests.estimation.synth import config, odom_stream, rl_yaml, write
from tests.helpers import tree_digest

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def case(tmp_path):
    t = np.arange(0, 5.0001, 0.02)
    log = write(tmp_path / "log", {"/odom": odom_stream(t, vx=0.4, vyaw=0.1)})
    cfg = rl_yaml(tmp_path / "ekf.yaml", f"frequency: 10.0\nodom0: /odom\nodom0_config: {config(['vx', 'vy', 'vyaw'])}")
    return tmp_path, log, cfg, t


def test_json_summary(case):
    _tmp, log, cfg, t = case
    result = run("ekf", log, "--config", cfg, "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert {"t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vyaw"} <= set(data["final"])
    assert data["final"]["vx"] == pytest.approx(0.4)
    assert data["sensors"]["odom0"]["used"] == t.size and data["sensors"]["odom0"]["rejected"] == 0
    assert data["elapsed_s"] > 0 and data["engine"] == "fast"


def test_outputs_and_filtered_log(case):
    tmp, log, cfg, t = case
    out = tmp / "out"
    before = tree_digest(log)
    result = run("ekf", log, "--config", cfg, "-o", out, "--write-log", "--engine", "filterpy")
    assert result.exit_code == 0, result.stderr
    assert tree_digest(log) == before  # the input is never written
    fused = pd.read_parquet(out / "fused.parquet")
    assert len(fused) == t.size and list(fused.columns[:4]) == ["t_ns", "x", "y", "z"]
    assert (fused["var_x"] >= 0).all()
    assert len(pd.read_csv(out / "fused.csv")) == t.size
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["x"] == pytest.approx(fused["x"].iloc[-1])
    assert json.loads((out / "config.json").read_text())["sensors"][0]["fuse"] == ["vx", "vy", "vyaw"]
    with open_log(out / "log_filtered") as filtered:
        assert set(filtered.topic_names) == {"/odom", "/odometry/filtered"}
        odom = filtered.read("/odometry/filtered")
    # Published at the configured 10 Hz over 5 s.
    assert len(odom) == summary["published"] == 51
    np.testing.assert_allclose(odom.position[-1, 0], summary["final"]["x"])
    assert set(odom.frame_id) == {"odom"} and set(odom.child_frame_id) == {"base_link"}
    assert odom.pose_covariance[-1, 0, 0] > 0
    # A non-empty output folder is not overwritten without --force.
    again = run("ekf", log, "--config", cfg, "-o", out)
    assert again.exit_code == 2 and "--force" in again.stderr
    assert run("ekf", log, "--config", cfg, "-o", out, "--force").exit_code == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give either --config FILE or --preset NAME"),
        (["--preset", "papr"], "--preset 'papr': unknown EKF preset"),
        (["--config", "{cfg}", "--engine", "gpu"], "--engine 'gpu'"),
        (["--config", "{cfg}", "--static-tf", "a b 1 2"], "PARENT CHILD X Y Z ROLL PITCH YAW"),
        (["--config", "{cfg}", "--fault", "odom0:melt:1"], "KIND one of"),
        (["--config", "{cfg}", "--write-log"], "--write-log needs -o DIR"),
        (["--config", "{bad}"], "unknown parameter 'odom0_confg'; did you mean odom0_config"),
    ],
)
def test_errors(case, args, message):
    tmp, log, cfg, _t = case
    bad = rl_yaml(tmp / "bad.yaml", f"odom0: /odom\nodom0_confg: {config(['vx'])}")
    result = run("ekf", log, *[a.format(cfg=cfg, bad=bad) for a in args])
    assert result.exit_code == 2, result.stdout
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr


def test_preset_on_a_sample_log():
    from pathlib import Path

    sample = Path(__file__).resolve().parents[2] / "sample_logs" / "create3_intelligent_rugged"
    result = run("ekf", sample, "--preset", "paper", "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert set(data["sensors"]) == {"wheel", "lidar", "vo", "imu"}
    assert data["sensors"]["lidar"]["topic"] == "/odom_rf2o" and data["sensors"]["vo"]["topic"] == "/visual_odom"
    with open_log(sample) as log:
        truth = log.read("/ground_truth")
    # The robot drives the paper's circle (0.25 m/s at 0.5 rad/s, a little slower on the rugged
    # floor): the fused velocities at the end are the true ones of the last half second
    t, p = truth.t_ns[-11:] / 1e9, truth.position[-11:]
    speed = np.hypot(*(p[-1, :2] - p[0, :2])) / (t[-1] - t[0])
    yaw = np.unwrap(truth.yaw_rad[-11:])
    assert 0.2 < speed < 0.25 and data["final"]["vx"] == pytest.approx(speed, abs=0.03)
    assert data["final"]["vyaw"] == pytest.approx((yaw[-1] - yaw[0]) / (t[-1] - t[0]), abs=0.05)
    assert np.hypot(data["final"]["x"] - truth.position[-1, 0], data["final"]["y"] - truth.position[-1, 1]) < 0.1
