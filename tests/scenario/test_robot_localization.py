"""robot_localization parameter files: node selection, covariance lists, notes and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddr_replay.errors import ConfigError
from ddr_replay.scenario.loader import load_ekf_config
from ddr_replay.scenario.robot_localization import load_robot_localization
from tests.estimation.synth import config, rl_yaml


def test_example_of_the_spec_loads(tmp_path):
    body = f"""
frequency: 30.0
sensor_timeout: 0.1
two_d_mode: false
print_diagnostics: true
publish_tf: true
map_frame: map
odom_frame: odom
base_link_frame: base_link
world_frame: odom
odom0: example/odom
odom0_config: {config(["x", "y", "vyaw"])}
odom0_queue_size: 2
odom0_differential: false
odom0_relative: false
odom0_pose_rejection_threshold: 5.0
odom0_twist_rejection_threshold: 1.0
pose0: example/pose
pose0_config: {config(["x", "y"])}
pose0_differential: true
pose0_rejection_threshold: 2.0
twist0: example/twist
twist0_config: {config(["vx", "vy", "vz"])}
twist0_rejection_threshold: 2.0
imu0: example/imu
imu0_config: {config(["roll", "pitch", "yaw", "vroll", "vpitch", "vyaw", "ax", "ay", "az"])}
imu0_relative: true
imu0_pose_rejection_threshold: 0.8
imu0_twist_rejection_threshold: 0.8
imu0_linear_acceleration_rejection_threshold: 0.8
imu0_remove_gravitational_acceleration: true
use_control: true
control_timeout: 0.2
control_config: [true, false, false, false, false, true]
acceleration_limits: [1.3, 0.0, 0.0, 0.0, 0.0, 3.4]
deceleration_limits: [1.3, 0.0, 0.0, 0.0, 0.0, 4.5]
acceleration_gains: [0.8, 0.0, 0.0, 0.0, 0.0, 0.9]
deceleration_gains: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
process_noise_covariance: [0.05, 0.05, 0.06, 0.03, 0.03, 0.06, 0.025, 0.025, 0.04, 0.01, 0.01, 0.02, 0.01, 0.01, 0.015]
initial_estimate_covariance: [1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9, 1e-9]
"""
    cfg = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    assert [s.name for s in cfg.sensors] == ["odom0", "pose0", "twist0", "imu0"]
    odom, pose, twist, imu = cfg.sensors
    assert odom.pose_rejection_threshold == 5.0 and odom.twist_rejection_threshold == 1.0
    assert pose.differential and pose.pose_rejection_threshold == 2.0
    assert twist.twist_rejection_threshold == 2.0 and math.isinf(twist.pose_rejection_threshold)
    assert imu.relative and imu.remove_gravitational_acceleration
    assert imu.linear_acceleration_rejection_threshold == 0.8
    assert cfg.control.enabled and cfg.control.config == (True, False, False, False, False, True)
    assert cfg.control.deceleration_limits[5] == 4.5
    np.testing.assert_array_equal(np.diag(cfg.process_noise_covariance)[:3], [0.05, 0.05, 0.06])
    assert cfg.process_noise_covariance[0, 1] == 0.0
    notes = " ".join(cfg.notes)
    assert "print_diagnostics" in notes and "publish_tf" in notes and "odom0_queue_size" in notes


def test_225_values_are_read_column_major(tmp_path):
    values = np.zeros((15, 15))
    values[0, 1] = 7.0  # row-major position (0, 1) ...
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}\nprocess_noise_covariance: {values.reshape(-1).tolist()}"
    cfg = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    assert cfg.process_noise_covariance[1, 0] == 7.0  # ... lands at (1, 0), as Eigen maps a list


def test_unknown_key_names_the_closest(tmp_path):
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}\nodom0_twist_rejection_treshold: 2.0"
    with pytest.raises(
        ConfigError,
        match="unknown parameter 'odom0_twist_rejection_treshold'; did you mean odom0_twist_rejection_threshold",
    ):
        load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    with pytest.raises(ConfigError, match="did you mean two_d_mode"):
        load_robot_localization(
            rl_yaml(tmp_path / "ekf2.yaml", f"odom0: /odom\nodom0_config: {config(['vx'])}\ntwo_d_mod: true")
        )


def test_bad_values(tmp_path):
    with pytest.raises(ConfigError, match="odom0_config must be a list of 15"):
        load_robot_localization(rl_yaml(tmp_path / "a.yaml", "odom0: /odom\nodom0_config: [true, false]"))
    with pytest.raises(ConfigError, match="give 15 \\(diagonal\\) or 225"):
        load_robot_localization(
            rl_yaml(
                tmp_path / "b.yaml",
                f"odom0: /odom\nodom0_config: {config(['vx'])}\nprocess_noise_covariance: [1.0, 2.0]",
            )
        )
    with pytest.raises(ConfigError, match="configures no input"):
        load_robot_localization(rl_yaml(tmp_path / "c.yaml", "frequency: 30.0"))


@pytest.mark.parametrize(
    "line, words",
    [
        ("odom0_queue_size: -5", "odom0_queue_size must be an integer >= 1"),
        ("odom0_queue_size: 2.5", "odom0_queue_size must be an integer >= 1"),
        ("transform_time_offset: .nan", "transform_time_offset must be a finite number"),
        ("transform_timeout: -1.0", "transform_timeout must be >= 0"),
        ("publish_tf: 'yes'", "publish_tf must be true or false"),
        ("print_diagnostics: 1", "print_diagnostics must be true or false"),
        ("tf_prefix: 5", "tf_prefix must be a string"),
        ("odom0_nodelay: 3", "odom0_nodelay must be true or false"),
    ],
)
def test_values_without_offline_meaning_are_still_checked(tmp_path, line, words):
    """robot_localization declares these typed and would refuse such values: so does the reader."""
    with pytest.raises(ConfigError, match=words):
        load_robot_localization(rl_yaml(tmp_path / "a.yaml", f"odom0: /odom\nodom0_config: {config(['vx'])}\n{line}"))


def test_enumeration_stops_at_the_first_gap(tmp_path):
    body = f"odom0: /odom\nodom0_config: {config(['vx'])}\nodom2: /other\nodom2_config: {config(['vx'])}"
    cfg = load_robot_localization(rl_yaml(tmp_path / "ekf.yaml", body))
    assert [s.name for s in cfg.sensors] == ["odom0"]
    assert any("odom2: ignored, because odom1 is missing" in n for n in cfg.notes)


def test_node_selection(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text(
        "ekf_local:\n  ros__parameters:\n    odom0: /odom\n    odom0_config: " + config(["vx"]) + "\n"
        "ekf_global:\n  ros__parameters:\n    odom0: /gps\n    odom0_config: " + config(["x"]) + "\n"
        "tester:\n  ros__parameters:\n    final_x: 1.0\n"
    )
    with pytest.raises(ConfigError, match=r"several nodes hold filter parameters.*`node`"):
        load_robot_localization(path)
    assert load_robot_localization(path, node="ekf_global").sensors[0].topic == "/gps"
    with pytest.raises(ConfigError, match="did you mean ekf_local"):
        load_robot_localization(path, node="ekf_locl")


def test_loader_dispatch(tmp_path):
    rl = rl_yaml(tmp_path / "rl.yaml", f"odom0: /odom\nodom0_config: {config(['vx'])}")
    assert load_ekf_config(rl).sensors[0].name == "odom0"
    native = tmp_path / "native.toml"
    native.write_text('[ekf]\n[[ekf.sensor]]\nrole = "wheel_odom"\nfuse = ["vx"]\n')
    assert load_ekf_config(native).sensors[0].topic == "role:wheel_odom"
    assert load_ekf_config(preset="paper").two_d_mode is True
    with pytest.raises(ConfigError, match="unknown EKF preset"):
        load_ekf_config(preset="nope")
