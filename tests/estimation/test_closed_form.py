"""The EKF against closed-form expectations (docs/robot_localization.md sections 1-3), end to end
from a log and a robot_localization parameter file."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.estimation.state import normalize_angle
from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.robot_localization import load_robot_localization
from tests.estimation.synth import config, imu_stream, odom_stream, rl_yaml, write

ENGINES = ["fast", "filterpy"]


def replay(tmp_path, streams, body, *, engine="fast", static_tf=()):
    log = write(tmp_path / "log", streams, static_tf=static_tf)
    cfg = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    with open_log(log) as opened:
        return run_ekf(opened, cfg, engine=engine)


def final(run, name):
    from ddr_replay.estimation.state import STATE_NAMES

    return run.result.final_x[STATE_NAMES.index(name)]


@pytest.mark.parametrize("engine", ENGINES)
def test_constant_velocity_odometry_integrates_to_position(tmp_path, engine):
    t = np.arange(0, 10.0001, 0.05)
    run = replay(
        tmp_path,
        {"/odom": odom_stream(t, vx=0.5)},
        f"odom0: /odom\nodom0_config: {config(['vx', 'vy', 'vyaw'])}",
        engine=engine,
    )
    assert final(run, "x") == pytest.approx(0.5 * 10.0, abs=1e-6)
    assert final(run, "vx") == pytest.approx(0.5, abs=1e-9)
    assert final(run, "y") == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_turning_robot_follows_the_circle(tmp_path, engine):
    # v = 0.25 m/s, w = 0.5 rad/s from the origin facing +x: a circle of radius 0.5 about (0, 0.5).
    t = np.arange(0, 6.0001, 0.01)
    run = replay(
        tmp_path,
        {"/odom": odom_stream(t, vx=0.25, vyaw=0.5)},
        f"odom0: /odom\nodom0_config: {config(['vx', 'vy', 'vyaw'])}\ntwo_d_mode: true",
        engine=engine,
    )
    w, v, T, dt = 0.5, 0.25, 6.0, 0.01
    # The motion model is explicit Euler on the previous state: x_N = v dt sum(cos(k w dt)), exactly.
    k = np.arange(t.size - 1)
    assert final(run, "x") == pytest.approx(v * dt * np.cos(k * w * dt).sum(), abs=1e-9)
    assert final(run, "y") == pytest.approx(v * dt * np.sin(k * w * dt).sum(), abs=1e-9)
    # ... which is the circle of radius v / w = 0.5 m about (0, 0.5) to first order in dt.
    assert final(run, "x") == pytest.approx(v / w * np.sin(w * T), abs=5e-3)
    assert final(run, "y") == pytest.approx(v / w * (1 - np.cos(w * T)), abs=5e-3)
    assert final(run, "yaw") == pytest.approx(normalize_angle(w * T), abs=1e-9)


def test_differential_pose_becomes_velocity(tmp_path):
    # Poses advancing 0.1 m every 0.1 s (and turning 0.05 rad) in differential mode: vx = 1, vyaw = 0.5,
    # and the fused pose starts at 0, not at the sensor's (5, 5).
    t = np.arange(0, 4.0001, 0.1)
    yaw = 0.05 * np.arange(t.size)
    step = np.cumsum(np.concatenate([[0], 0.1 * np.cos(yaw[:-1] + 0.0)]))
    x = 5 + step
    y = 5 + np.cumsum(np.concatenate([[0], 0.1 * np.sin(yaw[:-1])]))
    run = replay(
        tmp_path,
        {"/vo": odom_stream(t, x=x, y=y, yaw=yaw)},
        f"odom0: /vo\nodom0_config: {config(['x', 'y', 'yaw'])}\nodom0_differential: true",
    )
    m = run.measurements
    assert len(m) == t.size - 1  # the first message is only remembered
    np.testing.assert_allclose(m.z[:, 6], 1.0, atol=1e-9)
    np.testing.assert_allclose(m.z[:, 11], 0.5, atol=1e-9)
    assert m.mask[0, 6] and m.mask[0, 11] and not m.mask[0, 0]  # pose flags moved to velocities
    # Twist covariance of differential data is (C_prev + C_cur) * dt (robot_localization's quirk).
    np.testing.assert_allclose(m.block[0, 0, 0], (1e-4 + 1e-4) * 0.1, rtol=1e-9)
    assert abs(final(run, "x")) < 4.1 and final(run, "vx") == pytest.approx(1.0, abs=1e-6)


def test_relative_pose_starts_at_zero(tmp_path):
    t = np.arange(0, 1.0001, 0.1)
    run = replay(
        tmp_path,
        {"/odom": odom_stream(t, x=3.0 + t, y=-2.0, yaw=1.0)},
        f"odom0: /odom\nodom0_config: {config(['x', 'y', 'yaw'])}\nodom0_relative: true",
    )
    m = run.measurements
    np.testing.assert_allclose(m.z[0, [0, 1, 5]], [0.0, 0.0, 0.0], atol=1e-12)
    # Later poses are expressed in the first pose's frame (yawed by 1 rad).
    np.testing.assert_allclose(m.z[-1, 0], np.cos(-1.0) * 1.0, atol=1e-9)
    np.testing.assert_allclose(m.z[-1, 1], np.sin(-1.0) * 1.0, atol=1e-9)


@pytest.mark.parametrize("engine", ENGINES)
def test_imu_acceleration_integration(tmp_path, engine):
    # From rest, a = 0.5 m/s^2 forward (gravity removed from a level IMU): v = a t, x = a t^2 / 2.
    t = np.arange(0, 4.0001, 0.01)
    run = replay(
        tmp_path,
        {"/imu": imu_stream(t, accel=(0.5, 0.0, 9.80665), frame="base_link")},
        f"imu0: /imu\nimu0_config: {config(['ax', 'ay', 'az'])}\nimu0_remove_gravitational_acceleration: true",
        engine=engine,
    )
    assert final(run, "ax") == pytest.approx(0.5, abs=1e-6)
    assert final(run, "vx") == pytest.approx(0.5 * 4.0, abs=1e-6)
    assert final(run, "x") == pytest.approx(0.5 * 0.5 * 16.0, abs=1e-3)
    assert final(run, "az") == pytest.approx(0.0, abs=1e-6)


def test_masks_select_exactly_the_configured_states(tmp_path):
    t = np.arange(0, 2.0001, 0.1)
    run = replay(
        tmp_path,
        {"/odom": odom_stream(t, x=7.0, y=8.0, yaw=0.3, vx=1.0, vyaw=0.2)},
        f"odom0: /odom\nodom0_config: {config(['vyaw'])}",
    )
    m = run.measurements
    assert np.all(m.mask.sum(axis=1) == 1) and np.all(m.mask[:, 11])
    x = run.result.final_x
    assert final(run, "vyaw") == pytest.approx(0.2, abs=1e-9)
    assert final(run, "yaw") == pytest.approx(0.2 * 2.0, abs=1e-6)  # integrated, not the sensor's 0.3
    assert x[0] == 0.0 and x[1] == 0.0 and x[6] == 0.0  # never measured, never moved


def test_rejection_threshold_gates_an_outlier(tmp_path):
    t = np.arange(0, 3.0001, 0.05)
    vx = np.full(t.size, 1.0)
    vx[30] = 20.0  # one wild velocity
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}\nodom0_twist_rejection_threshold: 3.0"
    (tmp_path / "a").mkdir()
    gated = replay(tmp_path / "a", {"/odom": odom_stream(t, vx=vx)}, body)
    stats = gated.sensor_stats()["odom0"]
    assert stats["rejected"] == 1 and stats["used"] == t.size - 1
    assert gated.result.status[np.argmax(gated.measurements.z[:, 6])] == 2
    (tmp_path / "b").mkdir()
    open_gate = replay(
        tmp_path / "b", {"/odom": odom_stream(t, vx=vx)}, f"odom0: /odom\nodom0_config: {config(['vx'])}"
    )
    assert open_gate.sensor_stats()["odom0"]["rejected"] == 0
    assert abs(final(open_gate, "x") - final(gated, "x")) > 0.5  # the outlier moved the ungated estimate


def test_two_d_mode_pins_z_roll_pitch(tmp_path):
    t = np.arange(0, 2.0001, 0.1)
    body = f"odom0: /odom\nodom0_config: {config(['x', 'y', 'z', 'roll', 'pitch', 'yaw'])}\ntwo_d_mode: true"
    f_odom = odom_stream(t, x=t, y=0.0, yaw=0.0)
    run = replay(tmp_path, {"/odom": f_odom}, body)
    m = run.measurements
    from ddr_replay.estimation.state import TWO_D_INDICES

    for i in TWO_D_INDICES:
        assert m.mask[:, i].all() and np.all(m.z[:, i] == 0.0)
    x = run.result.final_x
    assert abs(x[2]) < 1e-12 and abs(x[3]) < 1e-12 and abs(x[4]) < 1e-12


def test_first_measurement_initialises_only_what_it_measures(tmp_path):
    t = np.arange(0, 0.5001, 0.1)
    run = replay(
        tmp_path,
        {"/odom": odom_stream(t, x=2.0, y=3.0, yaw=0.5)},
        f"odom0: /odom\nodom0_config: {config(['x', 'y', 'yaw'])}\ninitial_state: [0.0, 0.0, 9.0, 0.0, 0.0, 0.0, "
        "0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
    )
    first = run.result.x[0]
    np.testing.assert_allclose(first[[0, 1, 5]], [2.0, 3.0, 0.5])
    assert first[2] == 9.0  # not measured: keeps initial_state
    assert run.result.status[run.schedule.index[0]] == 3


def test_rotated_imu_mounting_rotates_masks_and_values(tmp_path):
    # An IMU mounted yawed by +90 deg: its x axis is base_link's y. An acceleration along the IMU's x
    # is the robot accelerating sideways.
    t = np.arange(0, 1.0001, 0.01)
    run = replay(
        tmp_path,
        {"/imu": imu_stream(t, accel=(0.4, 0.0, 9.80665), wz=0.3, frame="imu_link")},
        f"imu0: /imu\nimu0_config: {config(['vyaw', 'ax', 'ay'])}\nimu0_remove_gravitational_acceleration: true",
        static_tf=[("base_link", "imu_link", (0.0, 0.0, 0.1), (0.0, 0.0, np.pi / 2))],
    )
    assert final(run, "ay") == pytest.approx(0.4, abs=1e-6)
    assert final(run, "ax") == pytest.approx(0.0, abs=1e-6)
    assert final(run, "vyaw") == pytest.approx(0.3, abs=1e-6)


def test_lever_arm_of_an_offset_twist_sensor(tmp_path):
    # A velocity sensor 0.5 m ahead of base_link on a robot spinning in place at 1 rad/s measures
    # 0.5 m/s sideways; base_link itself does not move.
    from tests.estimation.synth import factory

    f = factory()
    t = np.arange(0, 2.0001, 0.02)
    twist = [
        (
            1_700_000_000_000_000_000 + int(s * 1e9) + 1000,
            f.twist_with_covariance_stamped(
                1_700_000_000_000_000_000 + int(s * 1e9),
                (0.0, 0.5, 0.0),
                (0.0, 0.0, 1.0),
                covariance=np.eye(6).reshape(-1) * 1e-4,
                frame_id="flow_sensor",
            ),
            "geometry_msgs/msg/TwistWithCovarianceStamped",
        )
        for s in t
    ]
    run = replay(
        tmp_path,
        {"/flow": twist},
        f"twist0: /flow\ntwist0_config: {config(['vx', 'vy', 'vyaw'])}",
        static_tf=[("base_link", "flow_sensor", (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))],
    )
    assert final(run, "vyaw") == pytest.approx(1.0, abs=1e-6)
    assert final(run, "vy") == pytest.approx(0.0, abs=1e-3)


def test_missing_sensor_transform_is_a_clear_error(tmp_path):
    from ddr_replay.errors import EstimationError

    t = np.arange(0, 0.5, 0.1)
    with pytest.raises(EstimationError, match='`static_tfs` "base_link imu_link'):
        replay(
            tmp_path, {"/imu": imu_stream(t, wz=0.1, frame="imu_link")}, f"imu0: /imu\nimu0_config: {config(['vyaw'])}"
        )


def test_dynamic_process_noise_is_zero_at_rest(tmp_path):
    # x is never measured, so its variance only accumulates; the x-x process noise (0.05 per second by
    # default) is added in full without dynamic noise and not at all at rest with it: the two runs
    # differ by exactly 0.05 * 2 s.
    t = np.arange(0, 2.0001, 0.1)
    body = f"odom0: /odom\nodom0_config: {config(['vx', 'vyaw'])}"
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    static = replay(tmp_path / "a", {"/odom": odom_stream(t, vx=0.0)}, body)
    dynamic = replay(
        tmp_path / "b", {"/odom": odom_stream(t, vx=0.0)}, body + "\ndynamic_process_noise_covariance: true"
    )
    assert static.result.final_P[0, 0] - dynamic.result.final_P[0, 0] == pytest.approx(0.05 * 2.0, abs=1e-9)
    # Velocity noise is not scaled: the twist block does not change.
    assert static.result.final_P[6, 6] == pytest.approx(dynamic.result.final_P[6, 6], rel=1e-12)


def test_out_of_order_message_is_dropped(tmp_path):
    t = np.arange(0, 1.0001, 0.1)
    stream = odom_stream(t, vx=1.0)
    # The message stamped 0.5 s arrives last (after 1.0 s): older than its predecessor, so dropped.
    late = stream.pop(5)
    stream.append((stream[-1][0] + 1000, late[1], late[2]))
    run = replay(tmp_path, {"/odom": stream}, f"odom0: /odom\nodom0_config: {config(['vx'])}")
    assert len(run.measurements) == t.size - 1


def test_ekf_pipeline_json_summary(tmp_path):
    t = np.arange(0, 1.0001, 0.05)
    log = write(tmp_path / "log", {"/odom": odom_stream(t, vx=0.5)})
    cfg = rl_yaml(tmp_path / "ekf.yaml", f"odom0: /odom\nodom0_config: {config(['vx'])}")
    summary = pipeline.ekf(log, config=cfg)
    assert set(summary["final"]) >= {"t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vyaw"}
    assert summary["sensors"]["odom0"]["used"] == t.size and summary["sensors"]["odom0"]["rejected"] == 0
    assert summary["elapsed_s"] > 0
