"""The bundled sample logs: regenerated bit for bit, and holding what their README says."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.logs import open_log

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def load_generator():
    spec = importlib.util.spec_from_file_location("sample_generate", SAMPLES / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regenerates_bit_for_bit(tmp_path):
    generator = load_generator()
    fresh = generator.write_kinematic_circle(tmp_path / "create3_circle_kinematic.mcap")
    assert fresh.read_bytes() == (SAMPLES / "create3_circle_kinematic.mcap").read_bytes()


def test_kinematic_circle_content():
    result = pipeline.info(SAMPLES / "create3_circle_kinematic.mcap")
    rates = {t["name"]: t["rate_hz"] for t in result["topics"]}
    assert rates["/odom"] == pytest.approx(20.0, rel=1e-3)
    assert rates["/imu"] == pytest.approx(100.0, rel=1e-3)
    assert rates["/wheel_vels"] == pytest.approx(62.5, rel=1e-3)
    assert result["scenario"]["reference"] == {"kind": "circle", "cx": 0.0, "cy": 0.0, "r": 0.5, "omega": 0.5,
                                               "t0_ns": result["scenario"]["controller_start_ns"]}
    assert result["roles"] == {"wheel_odom": "/odom", "imu": "/imu", "cmd_vel": "/cmd_vel", "wheel_vels": "/wheel_vels"}
    with open_log(SAMPLES / "create3_circle_kinematic.mcap") as log:
        odom = log.read("/odom")
        wheels = log.read("/wheel_vels")
    # On the circle of radius 0.5 m (odometry noise is 2 mm).
    radius = np.hypot(odom.position[:, 0], odom.position[:, 1])
    assert np.abs(radius - 0.5).max() < 0.01
    # Differential drive: (right - left) * R / wheel_base is the yaw rate, 0.5 rad/s.
    np.testing.assert_allclose((wheels.velocity_right - wheels.velocity_left) * 0.03575 / 0.233, 0.5, rtol=1e-5)
