"""Sensor models at the Create3's rates (create3.md), with seeded noise and realistic covariances.

Each sensor turns the plant's true state into what the robot would have logged. Values are kept
twice: as ROS messages (for the log) and as rows of the reader's records (for the EKF in the loop),
built from the very same float64 numbers so that the replay of the log sees what the loop saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ddr_replay import geometry
from ddr_replay.simulation.plant import PlantState
from ddr_replay.simulation.robots import RobotParams

BIG = 1e6  # variance of what a message does not measure (REP 105 style)


def quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


@dataclass(frozen=True)
class VoFailure:
    """A visual-odometry failure episode: no messages from ``start_s`` to ``end_s`` (feature loss),
    then the map re-initialises: poses jump by ``jump`` and come with inflated covariance for
    ``inflated_s``."""

    start_s: float
    end_s: float
    jump: tuple[float, float, float] = (0.35, -0.25, 0.3)
    inflated_s: float = 1.5
    inflation: float = 1000.0


@dataclass
class Sample:
    topic: str
    msgtype: str
    stamp_ns: int
    log_ns: int
    values: dict = field(default_factory=dict)
    late_ns: int = 0  # an injected delay: the message's header stamp is this much after stamp_ns


class Sensors:
    """All sensors of one run; ``integrate`` every physics step, ``due`` samples at their rates."""

    # topic -> (rate Hz, latency ms)
    RATES = {"/odom": (20.0, 2.0), "/imu": (100.0, 1.0), "/wheel_vels": (62.5, 1.0), "/wheel_ticks": (62.5, 1.0),
             "/odom_rf2o": (10.0, 25.0), "/visual_odom": (15.0, 35.0), "/ground_truth": (20.0, 0.5)}

    def __init__(self, robot: RobotParams, seed: int, start_ns: int, vo_failures: tuple[VoFailure, ...] = (),
                 delays: tuple[tuple[str, float], ...] = ()) -> None:
        self.robot = robot
        # injected delays (simulate --delay): a late-stamping driver stamps (and so publishes) late
        self.late_ns = {topic: int(round(seconds * 1e9)) for topic, seconds in delays}
        self.start_ns = start_ns
        seeds = np.random.SeedSequence(seed).spawn(len(self.RATES))
        self.rng = {topic: np.random.default_rng(s) for topic, s in zip(self.RATES, seeds, strict=True)}
        self.next_ms = dict.fromkeys(self.RATES, 0.0)
        self.vo_failures = vo_failures
        # on-board dead reckoning (Create3 /odom): wheel encoders for distance, gyro for heading
        self.odo_x = self.odo_y = self.odo_yaw = 0.0
        self._prev: tuple[float, float] | None = None  # encoder speed and gyro rate at the last step's end
        self.gyro_bias = 0.002
        # scan matcher and visual odometry drift (random walks)
        self.lidar_drift = np.zeros(3)
        self.vo_drift = np.zeros(3)
        self.vo_offset = np.zeros(3)
        self.vo_jumped: set[int] = set()

    def integrate(self, s: PlantState, dt: float) -> None:
        """One step of the on-board dead reckoning, ``s`` the state at the step's end: trapezoidal,
        from the encoder speed and gyro rate at both ends of the step (a pose at t is then the integral
        of the rates up to t, not half a step early or late against the twist and the gyro)."""
        v_enc = 0.5 * (s.wheel_left + s.wheel_right)
        gyro = s.omega + self.gyro_bias
        v_prev, gyro_prev = (v_enc, gyro) if self._prev is None else self._prev
        self._prev = (v_enc, gyro)
        turn = 0.5 * (gyro_prev + gyro) * dt
        mid = self.odo_yaw + 0.5 * turn
        v_avg = 0.5 * (v_prev + v_enc)
        self.odo_x += v_avg * math.cos(mid) * dt
        self.odo_y += v_avg * math.sin(mid) * dt
        self.odo_yaw = math.atan2(math.sin(self.odo_yaw + turn), math.cos(self.odo_yaw + turn))

    def due(self, t_ms: float, s: PlantState) -> list[Sample]:
        out = []
        for topic, (rate, latency) in self.RATES.items():
            if t_ms + 1e-9 >= self.next_ms[topic]:
                self.next_ms[topic] += 1000.0 / rate
                stamp = self.start_ns + int(round(t_ms * 1e6))
                sample = getattr(self, "_" + topic.strip("/").replace("/", "_"))(stamp, s, t_ms / 1000.0)
                if sample is not None:
                    sample.late_ns = self.late_ns.get(topic, 0)
                    sample.log_ns = stamp + sample.late_ns + int(round(latency * 1e6))
                    out.append(sample)
        return out

    # -- one method per topic ---------------------------------------------------------------------
    def _odom(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/odom"]
        half = 0.5 * self.robot.wheel_base
        v = 0.5 * (s.wheel_left + s.wheel_right) + rng.normal(0, 0.005)
        w = (s.wheel_right - s.wheel_left) / (2 * half) + rng.normal(0, 0.01)
        pose_cov = np.diag([1e-3, 1e-3, BIG, BIG, BIG, 3e-3])
        twist_cov = np.diag([2.5e-5, 1e-6, BIG, BIG, BIG, 1e-4])
        return Sample("/odom", "nav_msgs/msg/Odometry", stamp, 0, {
            "frame_id": "odom", "child_frame_id": "base_link", "position": (self.odo_x, self.odo_y, 0.0),
            "orientation": quat_yaw(self.odo_yaw), "pose_covariance": pose_cov, "linear": (v, 0.0, 0.0),
            "angular": (0.0, 0.0, w), "twist_covariance": twist_cov,
        })

    def _imu(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/imu"]
        self.gyro_bias += rng.normal(0, 2e-6)
        return Sample("/imu", "sensor_msgs/msg/Imu", stamp, 0, {
            "frame_id": "imu_link", "orientation": quat_yaw(self.odo_yaw),
            "orientation_covariance": np.diag([1e-3, 1e-3, 1e-3]),
            "angular_velocity": (rng.normal(0, 0.001), rng.normal(0, 0.001), s.omega + self.gyro_bias + rng.normal(0, 0.003)),
            "angular_velocity_covariance": np.diag([9e-6, 9e-6, 9e-6]),
            "linear_acceleration": (s.v_dot + rng.normal(0, 0.02), s.v * s.omega + rng.normal(0, 0.02),
                                    9.80665 + rng.normal(0, 0.02)),
            "linear_acceleration_covariance": np.diag([4e-4, 4e-4, 4e-4]),
        })

    def _wheel_vels(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/wheel_vels"]
        R = self.robot.wheel_radius
        return Sample("/wheel_vels", "irobot_create_msgs/msg/WheelVels", stamp, 0, {
            "frame_id": "base_link", "left": s.wheel_left / R + rng.normal(0, 0.02),
            "right": s.wheel_right / R + rng.normal(0, 0.02),
        })

    def _wheel_ticks(self, stamp: int, s: PlantState, t: float) -> Sample:
        k = self.robot.ticks_per_rev / (2 * math.pi)
        return Sample("/wheel_ticks", "irobot_create_msgs/msg/WheelTicks", stamp, 0, {
            "frame_id": "base_link", "left": int(math.floor(s.angle_left * k)), "right": int(math.floor(s.angle_right * k)),
        })

    def _pose_sensor(self, topic: str, stamp: int, s: PlantState, drift: np.ndarray, sigma: float, drift_sigma: float,
                     extra: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0), inflation: float = 1.0) -> Sample:
        rng = self.rng[topic]
        drift += rng.normal(0, drift_sigma, 3)
        drift[2] *= 0.5
        noise = rng.normal(0, sigma, 3)
        x = s.x + drift[0] + extra[0] + noise[0]
        y = s.y + drift[1] + extra[1] + noise[1]
        yaw = s.theta + drift[2] + extra[2] + noise[2] * 0.5
        var = sigma * sigma * inflation
        return Sample(topic, "nav_msgs/msg/Odometry", stamp, 0, {
            "frame_id": "odom", "child_frame_id": "base_link", "position": (x, y, 0.0),
            "orientation": quat_yaw(math.atan2(math.sin(yaw), math.cos(yaw))),
            "pose_covariance": np.diag([var, var, BIG, BIG, BIG, var * 0.25]), "linear": (0.0, 0.0, 0.0),
            "angular": (0.0, 0.0, 0.0), "twist_covariance": np.diag([BIG] * 6),
        })

    def _odom_rf2o(self, stamp: int, s: PlantState, t: float) -> Sample:
        # Scans degrade (fewer features) where x > 0.35: noisier, and the covariance says so.
        degraded = 3.0 if s.x > 0.35 else 1.0
        return self._pose_sensor("/odom_rf2o", stamp, s, self.lidar_drift, 0.001 * degraded, 2e-4, inflation=1.0)

    def _visual_odom(self, stamp: int, s: PlantState, t: float) -> Sample | None:
        inflation = 1.0
        for k, f in enumerate(self.vo_failures):
            if f.start_s <= t < f.end_s:
                return None  # feature loss: no pose at all
            if t >= f.end_s:
                if k not in self.vo_jumped:
                    self.vo_jumped.add(k)
                    self.vo_offset = self.vo_offset + np.asarray(f.jump)  # the map re-initialised elsewhere
                if t < f.end_s + f.inflated_s:
                    inflation = f.inflation
        return self._pose_sensor("/visual_odom", stamp, s, self.vo_drift, 0.0015, 3e-4, extra=self.vo_offset,
                                 inflation=inflation)

    def _ground_truth(self, stamp: int, s: PlantState, t: float) -> Sample:
        return Sample("/ground_truth", "nav_msgs/msg/Odometry", stamp, 0, {
            "frame_id": "odom", "child_frame_id": "base_link", "position": (s.x, s.y, 0.0),
            "orientation": quat_yaw(s.theta), "pose_covariance": np.zeros((6, 6)), "linear": (s.v, 0.0, 0.0),
            "angular": (0.0, 0.0, s.omega), "twist_covariance": np.zeros((6, 6)),
        })


def message_of(sample: Sample, f) -> object:
    """The ROS message of a sample (``f``: a MessageFactory)."""
    v = sample.values
    stamp = sample.stamp_ns + sample.late_ns
    if sample.msgtype == "nav_msgs/msg/Odometry":
        return f.odometry(stamp, frame_id=v["frame_id"], child_frame_id=v["child_frame_id"],
                          position=v["position"], orientation=v["orientation"], linear=v["linear"], angular=v["angular"],
                          pose_covariance=v["pose_covariance"].reshape(-1), twist_covariance=v["twist_covariance"].reshape(-1))
    if sample.msgtype == "sensor_msgs/msg/Imu":
        return f.imu(stamp, frame_id=v["frame_id"], orientation=v["orientation"],
                     angular_velocity=v["angular_velocity"], linear_acceleration=v["linear_acceleration"],
                     orientation_covariance=v["orientation_covariance"].reshape(-1),
                     angular_velocity_covariance=v["angular_velocity_covariance"].reshape(-1),
                     linear_acceleration_covariance=v["linear_acceleration_covariance"].reshape(-1))
    if sample.msgtype == "irobot_create_msgs/msg/WheelVels":
        return f.wheel_vels(stamp, v["left"], v["right"], frame_id=v["frame_id"])
    if sample.msgtype == "irobot_create_msgs/msg/WheelTicks":
        return f.wheel_ticks(stamp, v["left"], v["right"], frame_id=v["frame_id"])
    raise ValueError(sample.msgtype)


def records_of(samples: list[Sample]):
    """The reader's record for samples of one Odometry or Imu topic (what the EKF in the loop gets)."""
    from ddr_replay import records as rec

    first = samples[0]
    n = len(samples)
    t = np.array([s.stamp_ns for s in samples], np.int64)
    log = np.array([s.log_ns for s in samples], np.int64)
    frame = np.array([s.values["frame_id"] for s in samples], dtype=object)
    common = {"topic": first.topic, "msgtype": first.msgtype, "time_source": "header", "t_ns": t, "header_ns": t.copy(),
              "log_ns": log, "frame_id": frame}
    vals = lambda key: np.array([s.values[key] for s in samples], float)  # noqa: E731
    if first.msgtype == "nav_msgs/msg/Odometry":
        return rec.OdometrySamples(
            **common, child_frame_id=np.array([s.values["child_frame_id"] for s in samples], dtype=object),
            position=vals("position"), orientation=vals("orientation"), pose_covariance=vals("pose_covariance").reshape(n, 6, 6),
            linear_velocity=vals("linear"), angular_velocity=vals("angular"),
            twist_covariance=vals("twist_covariance").reshape(n, 6, 6),
        )
    if first.msgtype == "sensor_msgs/msg/Imu":
        return rec.ImuSamples(
            **common, orientation=vals("orientation"), orientation_covariance=vals("orientation_covariance").reshape(n, 3, 3),
            angular_velocity=vals("angular_velocity"),
            angular_velocity_covariance=vals("angular_velocity_covariance").reshape(n, 3, 3),
            linear_acceleration=vals("linear_acceleration"),
            linear_acceleration_covariance=vals("linear_acceleration_covariance").reshape(n, 3, 3),
        )
    raise ValueError(first.msgtype)


def static_transforms() -> list[tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]]:
    """The sensors' mounting on base_link (parent, child, translation, quaternion)."""
    ident = (0.0, 0.0, 0.0, 1.0)
    return [("base_link", "imu_link", (0.0, 0.0, 0.03), ident),
            ("base_link", "laser_link", (0.05, 0.0, 0.15), ident),
            ("base_link", "camera_link", (0.1, 0.0, 0.1), tuple(geometry.from_rpy(0.0, 0.0, 0.0)))]
