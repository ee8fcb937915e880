"""ddr-replay's native EKF configuration and the paper preset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ddr_replay.errors import ConfigError
from ddr_replay.records import STATE_NAMES
from ddr_replay.scenario.native import load_native
from ddr_replay.scenario.presets import load_preset


def test_toml_and_yaml_give_the_same_config(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text("""
[ekf]
frequency = 20.0
two_d_mode = true
process_noise = 0.05
initial_covariance = 1e-9

[[ekf.sensor]]
name = "wheel"
role = "wheel_odom"
fuse = ["vx", "vy", "vyaw"]
rejection_threshold = 5.0
covariance = { scale = 4.0 }

[[ekf.sensor]]
name = "vo"
topic = "/vo"
type = "pose"
fuse = ["x", "y", "yaw"]
differential = true
covariance = { fixed = { x = 0.01, y = 0.01, yaw = 0.02 } }
""")
    yaml = tmp_path / "c.yaml"
    yaml.write_text("""
ekf:
  frequency: 20.0
  two_d_mode: true
  process_noise: 0.05
  initial_covariance: 1e-9
  sensor:
    - {name: wheel, role: wheel_odom, fuse: [vx, vy, vyaw], rejection_threshold: 5.0, covariance: {scale: 4.0}}
    - {name: vo, topic: /vo, type: pose, fuse: [x, y, yaw], differential: true,
       covariance: {fixed: {x: 0.01, y: 0.01, yaw: 0.02}}}
""")
    a, b = load_native(toml), load_native(yaml)
    assert a.sensors == b.sensors
    np.testing.assert_array_equal(a.process_noise_covariance, 0.05 * np.eye(15))
    np.testing.assert_array_equal(b.initial_estimate_covariance, 1e-9 * np.eye(15))
    wheel, vo = a.sensors
    assert wheel.kind == "odom" and wheel.topic == "role:wheel_odom" and wheel.label == "wheel"
    assert wheel.pose_rejection_threshold == 5.0 == wheel.twist_rejection_threshold
    assert wheel.covariance.mode == "scale" and wheel.covariance.scale == 4.0
    assert vo.covariance.mode == "fixed" and vo.covariance.diagonal[5] == 0.02
    assert vo.update_vector[:6] == (True, True, False, False, False, True)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[ekf]\n[[ekf.sensor]]\nrole = "wheel_odom"\nfuse = ["vxx"]\n', "unknown state 'vxx'; did you mean vx"),
        (
            '[ekf]\nfrequncy = 2.0\n[[ekf.sensor]]\nrole = "imu"\nfuse = ["vyaw"]\n',
            "unknown key 'frequncy'; did you mean frequency",
        ),
        ('[ekf]\n[[ekf.sensor]]\nrole = "wheel"\nfuse = ["vx"]\n', "unknown role 'wheel'"),
        ('[ekf]\n[[ekf.sensor]]\nfuse = ["vx"]\n', "give either role or topic"),
        ("[ekf]\n", "at least one"),
        ('[ekf]\nprocess_noise = [1, 2]\n[[ekf.sensor]]\nrole = "imu"\nfuse = ["vyaw"]\n', "15 values or 225"),
    ],
)
def test_errors_name_the_key(tmp_path, body, message):
    path = tmp_path / "c.toml"
    path.write_text(body)
    with pytest.raises(ConfigError, match=message):
        load_native(path)


def test_paper_preset_is_the_papers_configuration():
    cfg = load_preset("paper")
    names = {s.label: s for s in cfg.sensors}
    fused = {k: [n for n, on in zip(STATE_NAMES, s.update_vector, strict=True) if on] for k, s in names.items()}
    assert fused == {
        "wheel": ["vx", "vy", "vyaw"],
        "lidar": ["x", "y", "yaw"],
        "vo": ["x", "y", "yaw"],
        "imu": ["vyaw"],
    }
    assert names["lidar"].differential and names["vo"].differential and not names["wheel"].differential
    assert cfg.two_d_mode
    np.testing.assert_array_equal(cfg.initial_estimate_covariance, 1e-9 * np.eye(15))
    np.testing.assert_array_equal(cfg.process_noise_covariance, 0.05 * np.eye(15))


def test_to_native_reads_back_to_the_same_filter(shared_data):
    """A run saves its resolved EKF configuration with to_native; read back, it must give the very
    same replay: robot_localization's own test (differential off, IMU with gravity removal, 2-D off)."""
    from ddr_replay.logs import open_log
    from ddr_replay.pipeline.estimating import run_ekf
    from ddr_replay.scenario.native import from_mapping, to_native
    from ddr_replay.scenario.robot_localization import load_robot_localization

    rl = load_robot_localization(shared_data / "robot_localization/test_ekf_localization_node_bag2.yaml")
    doc = to_native(rl)
    again = from_mapping(doc, Path("saved.json"))
    assert to_native(again) == doc
    with open_log(shared_data / "robot_localization/test2.bag") as log:
        first, second = run_ekf(log, rl), run_ekf(log, again)
    np.testing.assert_array_equal(first.result.x, second.result.x)
    np.testing.assert_array_equal(first.result.p_diag, second.result.p_diag)


def test_to_native_of_the_paper_preset():
    from ddr_replay.scenario.native import from_mapping, to_native

    paper = load_preset("paper")
    doc = to_native(paper)
    assert [s["name"] for s in doc["ekf"]["sensor"]] == ["wheel", "lidar", "vo", "imu"]
    again = from_mapping(doc, Path("saved.json"))
    assert [s.update_vector for s in again.sensors] == [s.update_vector for s in paper.sensors]
    assert [s.topic for s in again.sensors] == [s.topic for s in paper.sensors]
    np.testing.assert_array_equal(again.process_noise_covariance, paper.process_noise_covariance)
