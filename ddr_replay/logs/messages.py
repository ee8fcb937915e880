"""Build rosbags message objects from plain numbers (for writing logs: tests, sample logs, simulator).

Times are int nanoseconds; quaternions (x, y, z, w); covariances flat row-major sequences.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ddr_replay import geometry

Values = Sequence[float] | np.ndarray  # a vector or a flattened matrix: a tuple, a list or an array


class MessageFactory:
    def __init__(self, typestore) -> None:
        self.ts = typestore
        self.ros1 = "std_msgs/msg/Header" in typestore.fielddefs and any(
            name == "seq" for name, _ in typestore.fielddefs["std_msgs/msg/Header"][1]
        )

    def _t(self, name: str):
        return self.ts.types[name]

    def time(self, t_ns: int):
        return self._t("builtin_interfaces/msg/Time")(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))

    def header(self, stamp_ns: int, frame_id: str, seq: int = 0):
        H = self._t("std_msgs/msg/Header")  # noqa: N806 - a message class
        if self.ros1:
            return H(seq=seq, stamp=self.time(stamp_ns), frame_id=frame_id)
        return H(stamp=self.time(stamp_ns), frame_id=frame_id)

    def vector3(self, v: Values):
        return self._t("geometry_msgs/msg/Vector3")(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def point(self, v: Values):
        return self._t("geometry_msgs/msg/Point")(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quaternion(self, q: Values):
        return self._t("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(self, position: Values, orientation: Values):
        return self._t("geometry_msgs/msg/Pose")(
            position=self.point(position), orientation=self.quaternion(orientation)
        )

    def twist(self, linear: Values, angular: Values):
        return self._t("geometry_msgs/msg/Twist")(linear=self.vector3(linear), angular=self.vector3(angular))

    @staticmethod
    def _cov(values: Values | None, k: int) -> np.ndarray:
        return np.zeros(k * k) if values is None else np.asarray(values, dtype=float).reshape(k * k)

    def odometry(
        self,
        stamp_ns: int,
        *,
        frame_id: str = "odom",
        child_frame_id: str = "base_link",
        position: Values = (0, 0, 0),
        orientation: Values = (0, 0, 0, 1),
        linear: Values = (0, 0, 0),
        angular: Values = (0, 0, 0),
        pose_covariance: Values | None = None,
        twist_covariance: Values | None = None,
    ):
        return self._t("nav_msgs/msg/Odometry")(
            header=self.header(stamp_ns, frame_id),
            child_frame_id=child_frame_id,
            pose=self._t("geometry_msgs/msg/PoseWithCovariance")(
                pose=self.pose(position, orientation), covariance=self._cov(pose_covariance, 6)
            ),
            twist=self._t("geometry_msgs/msg/TwistWithCovariance")(
                twist=self.twist(linear, angular), covariance=self._cov(twist_covariance, 6)
            ),
        )

    def odometry_2d(self, stamp_ns: int, x: float, y: float, yaw: float, vx: float, wz: float, **kw):
        return self.odometry(
            stamp_ns,
            position=(x, y, 0.0),
            orientation=tuple(geometry.from_rpy(0.0, 0.0, yaw)),
            linear=(vx, 0.0, 0.0),
            angular=(0.0, 0.0, wz),
            **kw,
        )

    def imu(
        self,
        stamp_ns: int,
        *,
        frame_id: str = "imu_link",
        orientation: Values = (0, 0, 0, 1),
        angular_velocity: Values = (0, 0, 0),
        linear_acceleration: Values = (0, 0, 9.80665),
        orientation_covariance: Values | None = None,
        angular_velocity_covariance: Values | None = None,
        linear_acceleration_covariance: Values | None = None,
    ):
        return self._t("sensor_msgs/msg/Imu")(
            header=self.header(stamp_ns, frame_id),
            orientation=self.quaternion(orientation),
            orientation_covariance=self._cov(orientation_covariance, 3),
            angular_velocity=self.vector3(angular_velocity),
            angular_velocity_covariance=self._cov(angular_velocity_covariance, 3),
            linear_acceleration=self.vector3(linear_acceleration),
            linear_acceleration_covariance=self._cov(linear_acceleration_covariance, 3),
        )

    def twist_stamped(self, stamp_ns: int, linear, angular, frame_id: str = "base_link"):
        return self._t("geometry_msgs/msg/TwistStamped")(
            header=self.header(stamp_ns, frame_id), twist=self.twist(linear, angular)
        )

    def twist_with_covariance_stamped(
        self, stamp_ns: int, linear, angular, covariance=None, frame_id: str = "base_link"
    ):
        return self._t("geometry_msgs/msg/TwistWithCovarianceStamped")(
            header=self.header(stamp_ns, frame_id),
            twist=self._t("geometry_msgs/msg/TwistWithCovariance")(
                twist=self.twist(linear, angular), covariance=self._cov(covariance, 6)
            ),
        )

    def pose_stamped(self, stamp_ns: int, position, orientation, frame_id: str = "map"):
        return self._t("geometry_msgs/msg/PoseStamped")(
            header=self.header(stamp_ns, frame_id), pose=self.pose(position, orientation)
        )

    def pose_with_covariance_stamped(
        self, stamp_ns: int, position, orientation, covariance=None, frame_id: str = "map"
    ):
        return self._t("geometry_msgs/msg/PoseWithCovarianceStamped")(
            header=self.header(stamp_ns, frame_id),
            pose=self._t("geometry_msgs/msg/PoseWithCovariance")(
                pose=self.pose(position, orientation), covariance=self._cov(covariance, 6)
            ),
        )

    def transform_stamped(self, stamp_ns: int, parent: str, child: str, translation, rotation):
        return self._t("geometry_msgs/msg/TransformStamped")(
            header=self.header(stamp_ns, parent),
            child_frame_id=child,
            transform=self._t("geometry_msgs/msg/Transform")(
                translation=self.vector3(translation), rotation=self.quaternion(rotation)
            ),
        )

    def tf_message(self, transforms: list):
        return self._t("tf2_msgs/msg/TFMessage")(transforms=transforms)

    def wheel_vels(self, stamp_ns: int, left: float, right: float, frame_id: str = "base_link"):
        return self._t("irobot_create_msgs/msg/WheelVels")(
            header=self.header(stamp_ns, frame_id), velocity_left=float(left), velocity_right=float(right)
        )

    def wheel_ticks(self, stamp_ns: int, left: int, right: int, frame_id: str = "base_link"):
        return self._t("irobot_create_msgs/msg/WheelTicks")(
            header=self.header(stamp_ns, frame_id), ticks_left=int(left), ticks_right=int(right)
        )

    def mouse(self, stamp_ns: int, x: float, y: float, frame: int, squal: int, frame_id: str = "mouse"):
        return self._t("irobot_create_msgs/msg/Mouse")(
            header=self.header(stamp_ns, frame_id),
            integrated_x=float(x),
            integrated_y=float(y),
            frame_id=int(frame),
            last_squal=int(squal),
        )

    def laser_scan(
        self,
        stamp_ns: int,
        *,
        frame_id: str = "laser",
        angle_min: float = -np.pi,
        angle_max: float = np.pi,
        angle_increment: float = 0.0,
        time_increment: float = 0.0,
        scan_time: float = 0.0,
        range_min: float = 0.0,
        range_max: float = 0.0,
        ranges: Values = (),
        intensities: Values = (),
    ):
        return self._t("sensor_msgs/msg/LaserScan")(
            header=self.header(stamp_ns, frame_id),
            angle_min=float(angle_min),
            angle_max=float(angle_max),
            angle_increment=float(angle_increment),
            time_increment=float(time_increment),
            scan_time=float(scan_time),
            range_min=float(range_min),
            range_max=float(range_max),
            ranges=np.asarray(ranges, np.float32),
            intensities=np.asarray(intensities, np.float32),
        )

    def slip_status(self, stamp_ns: int, slipping: bool, frame_id: str = "base_link"):
        return self._t("irobot_create_msgs/msg/SlipStatus")(
            header=self.header(stamp_ns, frame_id), is_slipping=bool(slipping)
        )
