"""The fast engine against the filterpy reference, on a log that exercises every feature."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.robot_localization import load_robot_localization
from tests.estimation.synth import T0, config, factory, imu_stream, odom_stream, rl_yaml, write


@pytest.fixture(scope="module")
def everything(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("engines")
    rng = np.random.default_rng(4)
    t_odom = np.arange(0, 20.0, 0.05)
    t_imu = np.arange(0, 20.0, 0.01)
    t_vo = np.arange(0, 20.0, 1 / 15)
    yaw = 0.3 * t_vo
    vo_x = np.cumsum(np.r_[0, 0.2 / 15 * np.cos(yaw[:-1])]) + rng.normal(0, 0.01, t_vo.size)
    vo_y = np.cumsum(np.r_[0, 0.2 / 15 * np.sin(yaw[:-1])]) + rng.normal(0, 0.01, t_vo.size)
    vo_x[150] += 3.0  # an outlier for the gate
    f = factory()
    cmd = [
        (T0 + int(s * 1e9), f.twist((0.2, 0.0, 0.0), (0.0, 0.0, 0.3)), "geometry_msgs/msg/Twist")
        for s in np.arange(0, 12.0, 0.1)
    ]  # stops after 12 s: the control times out
    streams = {
        "/odom": odom_stream(
            t_odom, vx=0.2 + rng.normal(0, 0.01, t_odom.size), vyaw=0.3 + rng.normal(0, 0.01, t_odom.size)
        ),
        "/imu": imu_stream(
            t_imu, wz=0.3 + rng.normal(0, 0.01, t_imu.size), accel=(0.01, 0.06, 9.80665), orientation_var=-1.0
        ),  # REP 145: no orientation; gravity from the state
        "/vo": odom_stream(t_vo, x=vo_x, y=vo_y, yaw=yaw, frame="camera_odom", child="camera"),
        "/cmd_vel": cmd,
    }
    log = write(
        tmp / "log",
        streams,
        static_tf=[
            ("base_link", "imu_link", (0.1, 0.0, 0.05), (0.0, 0.0, 0.4)),
            ("odom", "camera_odom", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            ("base_link", "camera", (0.2, 0.0, 0.1), (0.0, 0.0, 0.0)),
        ],
    )
    body = "\n".join(
        [
            "frequency: 20.0",
            "sensor_timeout: 0.1",
            "two_d_mode: true",
            "dynamic_process_noise_covariance: true",
            "odom0: /odom",
            f"odom0_config: {config(['vx', 'vy', 'vyaw'])}",
            "odom0_twist_rejection_threshold: 8.0",
            "odom1: /vo",
            f"odom1_config: {config(['x', 'y', 'yaw'])}",
            "odom1_pose_rejection_threshold: 3.0",
            "imu0: /imu",
            f"imu0_config: {config(['vyaw', 'ax', 'ay'])}",
            "imu0_remove_gravitational_acceleration: true",
            "imu0_linear_acceleration_rejection_threshold: 5.0",
            "use_control: true",
            "control_timeout: 0.2",
            "control_config: [true, false, false, false, false, true]",
            "acceleration_limits: [1.3, 0.0, 0.0, 0.0, 0.0, 3.4]",
            "acceleration_gains: [0.8, 0.0, 0.0, 0.0, 0.0, 0.9]",
        ]
    )
    return log, load_robot_localization(rl_yaml(tmp / "ekf.yaml", body))


@pytest.mark.parametrize("variant", ["absolute", "differential", "relative", "timer"])
def test_fast_engine_equals_reference(everything, variant):
    log_path, cfg = everything
    if variant in ("differential", "relative"):
        vo = dataclasses.replace(cfg.sensors[1], **{variant: True})
        cfg = dataclasses.replace(cfg, sensors=(cfg.sensors[0], vo, cfg.sensors[2]))
    if variant == "timer":
        cfg = dataclasses.replace(cfg, emulate_timer=True, predict_to_current_time=True)
    with open_log(log_path) as log:
        fast = run_ekf(log, cfg, engine="fast")
        ref = run_ekf(log, cfg, engine="filterpy")
    assert len(fast.measurements) > 3000
    np.testing.assert_array_equal(fast.result.status, ref.result.status)
    assert (fast.result.status == 2).any() and (fast.result.status == 1).any()  # some gated, most used
    np.testing.assert_allclose(fast.result.x, ref.result.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.result.p_diag, ref.result.p_diag, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(fast.result.nis, ref.result.nis, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(fast.result.final_P, ref.result.final_P, rtol=1e-9, atol=1e-15)
    assert np.isfinite(fast.result.final_x).all()


def test_control_moves_the_prediction(everything):
    log_path, cfg = everything
    no_control = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, enabled=False))
    with open_log(log_path) as log:
        with_c = run_ekf(log, cfg)
        without = run_ekf(log, no_control)
    assert not np.allclose(with_c.result.final_x, without.result.final_x)
