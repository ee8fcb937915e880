"""ddr-replay control and simulate on the command line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay import records as rec
from ddr_replay.control import Circle
from ddr_replay.control.references import path_from_file
from ddr_replay.control.resim import command_error

runner = CliRunner()
SAMPLE = "sample_logs/create3_intelligent_rugged"


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_control_outputs(tmp_path):
    result = run("control", SAMPLE, "-o", tmp_path / "out", "--json")
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["ticks"] == 1501 and set(data["cmd_error"]) >= {"v_rmse", "omega_rmse", "v_max", "omega_max", "lag_s"}
    assert data["cmd_error"]["v_max"] < 1e-9
    assert len(data["final_weights"]["v"]) == 6 and data["parameters"]["eta_v"] == 0.8
    frame = pd.read_parquet(tmp_path / "out" / "control.parquet")
    assert len(frame) == 1501
    for col in (
        "t_ns",
        "x_r",
        "e_x",
        "v_c",
        "v_tilde_v",
        "d_hat_omega",
        "tau_right",
        "cmd_v",
        "logged_v",
        "w_v_0",
        "w_v_5",
        "w_omega_0",
        "phi_v_3",
    ):
        assert col in frame
    np.testing.assert_allclose(frame["w_v_0"].iloc[-1], data["final_weights"]["v"][0])
    assert len(pd.read_csv(tmp_path / "out" / "control.csv")) == 1501


def test_control_overrides_and_sweep():
    base = json.loads(run("control", SAMPLE, "--json").stdout)
    other = json.loads(run("control", SAMPLE, "--json", "--set", "k1=0.9", "--set", "lambda=2").stdout)
    assert other["parameters"]["k1"] == 0.9 and other["parameters"]["lambda_v"] == 2.0
    assert other["cmd_error"]["v_max"] > 1e-4 > base["cmd_error"]["v_max"]
    swept = json.loads(run("control", SAMPLE, "--json", "--eta", "0,0.8").stdout)
    assert [r["eta"] for r in swept["sweep"]] == [0.0, 0.8]
    bad = run("control", SAMPLE, "--set", "k4=1")
    assert bad.exit_code == 2 and "unknown parameter 'k4'" in bad.stderr


def test_control_config_file(tmp_path):
    cfg = tmp_path / "ctrl.toml"
    cfg.write_text('[controller]\nk2 = 1.2\nconversion = "integrate"\n')
    data = json.loads(run("control", SAMPLE, "--json", "--config", cfg).stdout)
    assert data["parameters"]["k2"] == 1.2 and data["parameters"]["conversion"] == "integrate"
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nconversion = "magic"\n')
    result = run("control", SAMPLE, "--config", bad)
    assert result.exit_code == 2 and "conversion 'magic': must be one of measured, integrate" in result.stderr


def test_lag_of_a_delayed_command():
    t = np.arange(0, 20, 0.05)
    cmd = np.column_stack([0.2 + 0.05 * np.sin(t), 0.5 + 0.1 * np.cos(0.7 * t)])
    delayed = np.column_stack([0.2 + 0.05 * np.sin(t - 0.15), 0.5 + 0.1 * np.cos(0.7 * (t - 0.15))])
    n = t.size
    z = np.zeros((n, 2))
    trace = rec.ControlTrace(
        t_ns=(t * 1e9).astype(np.int64),
        t_s=t,
        state=np.zeros((n, 5)),
        reference=np.zeros((n, 5)),
        errors=np.zeros((n, 3)),
        v_c=z,
        vr_dot=z,
        v_tilde=z,
        d_hat=z,
        tau=z,
        accel=z,
        cmd_raw=cmd,
        cmd=cmd,
        phi_v=np.zeros((n, 6)),
        phi_omega=np.zeros((n, 6)),
        w_v=np.zeros((n, 6)),
        w_omega=np.zeros((n, 6)),
        logged_cmd=delayed,
    )
    assert command_error(trace)["lag_s"] == pytest.approx(0.15, abs=1e-9)


def test_reference_from_a_tum_file(tmp_path):
    circle = Circle(0.0, 0.5, 0.5, 0.5, phase=-np.pi / 2)
    t = np.arange(0, 12, 0.02)
    r = circle.at(t)
    path = tmp_path / "ref.tum"
    np.savetxt(
        path, np.column_stack([t + 1000.0, r.x, r.y, 0 * t, 0 * t, 0 * t, np.sin(r.theta / 2), np.cos(r.theta / 2)])
    )
    ref = path_from_file(path)
    s = ref.at(np.array([3.0, 6.0]))
    np.testing.assert_allclose(s.x, circle.at(np.array([3.0, 6.0])).x, atol=1e-4)
    np.testing.assert_allclose(s.v, 0.25, atol=1e-3)
    np.testing.assert_allclose(s.omega, 0.5, atol=1e-2)


def test_simulate_command(tmp_path):
    out = tmp_path / "run.mcap"
    result = run(
        "simulate",
        "-o",
        out,
        "--controller",
        "fbl",
        "--floor",
        "soft",
        "--duration",
        "3",
        "--seed",
        "9",
        "--storage",
        "mcap-file",
    )
    assert result.exit_code == 0, result.stderr
    info = json.loads(run("info", out, "--json").stdout)
    assert info["scenario"]["controller"] == "fbl" and info["scenario"]["floor"] == "soft"
    again = run("simulate", "-o", out, "--duration", "3")
    assert again.exit_code == 2 and "--force" in again.stderr
    for args, message in [
        (["--floor", "ice"], "--floor 'ice'"),
        (["--controller", "pid"], "--controller 'pid'"),
        (["--controller", "fbl", "--eta", "0.5"], "fbl is eta = 0"),
        (["--vo-failure", "40-30"], "START-END"),
        (["--storage", "rosbag1"], "--storage"),
    ]:
        bad = run("simulate", "-o", tmp_path / "x", "--duration", "1", *args)
        assert bad.exit_code == 2 and message in bad.stderr, (args, bad.stderr)
