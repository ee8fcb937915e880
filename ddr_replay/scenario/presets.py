"""Built-in EKF configurations.

``paper``: the seed paper's fusion (docs/method.md section 8): wheel odometry's vx, vy, vyaw;
lidar and visual odometry as differential x, y, yaw (so a visual-odometry re-initialisation cannot
make the pose jump); the IMU's yaw rate; P0 = 1e-9, Q = 0.05 on the diagonal; 2-D mode. Sensors
the log has no topic for are skipped (with a note).
"""

from __future__ import annotations

from pathlib import Path

from ddr_replay.errors import ConfigError
from ddr_replay.scenario.ekf_config import EkfConfig
from ddr_replay.scenario.native import from_mapping

PAPER = {
    "ekf": {
        "frequency": 30.0,
        "two_d_mode": True,
        "process_noise": 0.05,
        "initial_covariance": 1e-9,
        "sensor": [
            {"name": "wheel", "role": "wheel_odom", "type": "odom", "fuse": ["vx", "vy", "vyaw"]},
            {"name": "lidar", "role": "lidar_odom", "fuse": ["x", "y", "yaw"], "differential": True},
            {"name": "vo", "role": "visual_odom", "fuse": ["x", "y", "yaw"], "differential": True},
            {"name": "imu", "role": "imu", "type": "imu", "fuse": ["vyaw"]},
        ],
    }
}
PRESETS = {"paper": PAPER}


def load_preset(name: str) -> EkfConfig:
    if name not in PRESETS:
        raise ConfigError(f"`ekf_preset` {name!r}: unknown EKF preset (presets: {', '.join(PRESETS)})")
    return from_mapping(PRESETS[name], Path(f"preset:{name}"), source=f"preset {name}")
