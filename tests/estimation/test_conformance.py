"""robot_localization's own bag regression test, replayed offline with its unmodified parameter file."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.logs import open_log
from ddr_replay.pipeline.estimating import run_ekf
from ddr_replay.scenario.robot_localization import load_robot_localization

EXPECTED = np.array([1.0206, 3.4292, 0.7419])  # test_ekf_localization_node_bag2: mean of 30 live runs
TOLERANCE = 0.1383  # its 4-sigma bound, as a 3-D norm


@pytest.fixture(scope="module")
def bag2(shared_data):
    return (
        shared_data / "robot_localization/test2.bag",
        shared_data / "robot_localization/test_ekf_localization_node_bag2.yaml",
    )


@pytest.mark.parametrize("timer", [False, True], ids=["stamp-order", "timer"])
@pytest.mark.parametrize("engine", ["fast", "filterpy"])
def test_bag2_final_position_within_tolerance(bag2, engine, timer):
    log_path, yaml_path = bag2
    summary = pipeline.ekf(log_path, config=yaml_path, engine=engine, timer=timer)
    final = np.array([summary["final"][k] for k in ("x", "y", "z")])
    assert np.linalg.norm(final - EXPECTED) < TOLERANCE
    sensors = summary["sensors"]
    assert sensors["odom0"]["used"] == 3060 and sensors["odom0"]["rejected"] == 0
    # One IMU message gives three measurements (orientation, angular velocity, acceleration); the
    # very first one initialises the filter.
    assert sensors["imu0"]["used"] == 3 * 3061 and sensors["imu0"]["rejected"] == 0


@pytest.mark.parametrize("timer", [False, True], ids=["stamp-order", "timer"])
def test_engines_agree_on_bag2(bag2, timer):
    log_path, yaml_path = bag2
    cfg = load_robot_localization(yaml_path)
    import dataclasses

    cfg = dataclasses.replace(cfg, emulate_timer=timer)
    with open_log(log_path) as log:
        fast = run_ekf(log, cfg, engine="fast")
        ref = run_ekf(log, cfg, engine="filterpy")
    np.testing.assert_array_equal(fast.result.status, ref.result.status)
    np.testing.assert_allclose(fast.result.x, ref.result.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.result.p_diag, ref.result.p_diag, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(fast.result.nis, ref.result.nis, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.result.pose_cov, ref.result.pose_cov, rtol=1e-9, atol=1e-15)


def test_bag2_parameter_notes(bag2):
    cfg = load_robot_localization(bag2[1])
    assert [s.name for s in cfg.sensors] == ["odom0", "imu0"]
    assert cfg.frequency == 50.0 and cfg.timeout_s == 0.1
    assert cfg.process_noise_covariance[11, 11] == 0.004
    assert cfg.initial_estimate_covariance[0, 0] == 1e-9  # written "1e-9": a double for ROS, a string for YAML 1.1
    notes = " ".join(cfg.notes)
    for key in ("use_sim_time", "clear_params", "filter_type", "odom0_queue_size"):
        assert key in notes


def test_bag2_in_windows_is_the_whole_replay(bag2, tmp_path):
    """The regression bag, copied to MCAP storage (which reads by time range), replayed window by
    window with its unmodified YAML: the states of the whole-log replay, bit for bit, and so the
    same final position inside robot_localization's tolerance."""
    from ddr_replay.logs.writer import copy_with_topics
    from ddr_replay.pipeline import log_roles
    from ddr_replay.pipeline.estimating import run_ekf_windowed

    log_path, yaml_path = bag2
    cfg = load_robot_localization(yaml_path)
    with open_log(log_path) as log:
        copy_with_topics(log, tmp_path / "bag2", {})
    with open_log(tmp_path / "bag2") as log:
        assert log.can_read_windows
        roles = log_roles(log)
        whole = run_ekf(log, cfg, roles=roles)
        windowed = run_ekf_windowed(log, cfg, roles=roles, seconds=2.0)
    a, b = whole.states(), windowed.states()
    for name in ("t_ns", "x", "y", "theta", "v", "omega", "z"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    np.testing.assert_array_equal(windowed.published_rows(), whole.published_rows())
    final = np.array([windowed.final()[k] for k in ("x", "y", "z")])
    assert np.linalg.norm(final - EXPECTED) < TOLERANCE
