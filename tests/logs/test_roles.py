"""Sensor roles from profiles, guesses and the user."""

from __future__ import annotations

import pytest

from ddr_replay.errors import UsageError
from ddr_replay.logs.roles import detect_roles, parse_role_overrides

ODOM = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
TWIST = "geometry_msgs/msg/Twist"
POSE = "geometry_msgs/msg/PoseStamped"
WV = "irobot_create_msgs/msg/WheelVels"


def test_create3_profile():
    roles = detect_roles(
        {
            "/odom": ODOM,
            "/imu": IMU,
            "/cmd_vel": TWIST,
            "/wheel_vels": WV,
            "/odom_rf2o": ODOM,
            "/visual_odom": ODOM,
            "/ground_truth": ODOM,
        }
    )
    assert roles.topics == {
        "wheel_odom": "/odom",
        "imu": "/imu",
        "lidar_odom": "/odom_rf2o",
        "visual_odom": "/visual_odom",
        "cmd_vel": "/cmd_vel",
        "ground_truth": "/ground_truth",
        "wheel_vels": "/wheel_vels",
    }
    assert set(roles.how.values()) == {"profile create3"}


def test_turtlebot4_namespace():
    roles = detect_roles({"/tb4/odom": ODOM, "/tb4/imu": IMU, "/tb4/cmd_vel": TWIST})
    assert roles.topics == {"wheel_odom": "/tb4/odom", "imu": "/tb4/imu", "cmd_vel": "/tb4/cmd_vel"}


def test_guesses_from_names_and_types():
    roles = detect_roles(
        {
            "/jackal_velocity_controller/odom": ODOM,
            "/imu/data": IMU,
            "/imu/data_raw": IMU,
            "/odometry/filtered": ODOM,
            "/orb_slam3/camera_pose": POSE,
            "/laser_scan_matcher/pose": POSE,
            "/vicon/robot/pose": POSE,
            "/robot/cmd_vel": TWIST,
        }
    )
    assert roles.get("wheel_odom") == "/jackal_velocity_controller/odom"  # not the EKF output
    assert roles.get("imu") == "/imu/data"
    assert roles.get("visual_odom") == "/orb_slam3/camera_pose"
    assert roles.get("lidar_odom") == "/laser_scan_matcher/pose"
    assert roles.get("ground_truth") == "/vicon/robot/pose"
    assert roles.get("cmd_vel") == "/robot/cmd_vel"


def test_types_are_respected():
    roles = detect_roles({"/odom": "std_msgs/msg/String", "/imu": TWIST})
    assert roles.topics == {}


def test_user_overrides_win():
    roles = detect_roles({"/odom": ODOM, "/my_odom": ODOM}, overrides={"wheel_odom": "/my_odom"})
    assert roles.get("wheel_odom") == "/my_odom" and roles.how["wheel_odom"] == "user"


def test_override_errors():
    with pytest.raises(UsageError, match="did you mean wheel_odom"):
        parse_role_overrides(["wheel_odm=/odom"])
    with pytest.raises(UsageError, match="write ROLE=TOPIC"):
        parse_role_overrides(["wheel_odom"])
    with pytest.raises(UsageError, match="has no topic /nope"):
        detect_roles({"/odom": ODOM}, overrides={"wheel_odom": "/nope"})
    with pytest.raises(UsageError, match="the role takes nav_msgs/msg/Odometry"):
        detect_roles({"/imu": IMU}, overrides={"wheel_odom": "/imu"})
