"""Lidar odometry from raw scans: sensor_msgs/LaserScan in, nav_msgs/Odometry-shaped poses out.

A stage of its own, beside ``estimation``: it turns a raw sensor stream into a measurement that the EKF
(``estimation``), the metrics and the simulator can all take, and needs nothing of the filter.
``scan_odometry(scans, mount=...)`` runs over a record; ``ScanOdometry`` is the streaming core.
"""

from ddr_replay.scan_odometry.odometry import (
    ScanOdometry,
    ScanOdometryConfig,
    ScanOdometryResult,
    scan_odometry,
)

__all__ = ["ScanOdometry", "ScanOdometryConfig", "ScanOdometryResult", "scan_odometry"]
