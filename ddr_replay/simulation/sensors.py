"""Sensor models at the Create3's rates (create3.md), with seeded noise and realistic covariances.

Each sensor turns the plant's true state into what the robot would have logged. Values are kept
twice: as ROS messages (for the log) and as rows of the reader's records (for the EKF in the loop),
built from the very same float64 numbers so that the replay of the log sees what the loop saw.

By default the pose sensors are abstract (the true pose plus random-walk drift). With a room
(``simulate --room``: the realistic sensor suite) the simulator records what a robot records: /scan
ray-cast in the room at the RPLIDAR's rate with noise and dropouts, /odom_rf2o the scan odometry of
those scans, wheel odometry whose encoders run ahead of the ground (scale error, speed- and
turn-dependent slip), and visual odometry that integrates the motion with a drifting scale and turn
errors: errors that grow with distance and rotation (``ErrorModel``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ddr_replay import geometry
from ddr_replay.simulation.lidar import LidarModel, Room, scan_ranges
from ddr_replay.simulation.plant import PlantState
from ddr_replay.simulation.robots import RobotParams

if TYPE_CHECKING:
    from ddr_replay.scan_odometry.odometry import ScanOdometry, ScanOdometryConfig
    from ddr_replay.scan_odometry.registration import Match

BIG = 1e6  # variance of what a message does not measure (REP 105 style)


def quat_yaw(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b for planar poses (x, y, yaw); the yaw is not wrapped."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def reinitialised(vo_map: np.ndarray, pose: np.ndarray, jump) -> np.ndarray:
    """The visual odometry's map frame after a re-initialisation: the pose it reports jumps by ``jump``
    (x, y, yaw) and the motion from then on is reported in the new map, rotated with it (a rigid change
    of frame: adding the yaw jump to the heading alone would report the robot moving sideways)."""
    target = se2_compose(vo_map, pose) + np.asarray(jump, float)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    inverse = np.array([-(c * pose[0] + s * pose[1]), s * pose[0] - c * pose[1], -pose[2]])
    return se2_compose(target, inverse)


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


# The RPLIDAR A1 of a TurtleBot 4 (the paper's lidar odometry comes from its scans): 360 beams at
# ~7.7 Hz, 0.15-12 m, ~1 cm range noise, ~1.5 % of beams without a return (published as inf, as the
# driver does), ranges rounded to 1/1024 m (~1 mm, which keeps the logs small), mounted 5 cm ahead
# of and 15 cm above base_link, in laser_frame. The realistic sensor suite only (simulate --room).
LIDAR = LidarModel(
    beams=360,
    rate_hz=7.7,
    angle_min=-math.pi,
    range_min=0.15,
    range_max=12.0,
    noise_std=0.01,
    dropout=0.015,
    frame_id="laser_frame",
    mount=(0.05, 0.0, 0.0),
    quantum=1.0 / 1024.0,
)
LIDAR_HEIGHT = 0.15


def rf2o_like(lidar: LidarModel = LIDAR) -> ScanOdometryConfig:
    """The realistic suite's /odom_rf2o: each scan registered to the one before, as RF2O does (a map of
    the room would localise the lidar to millimetres, which no scan-to-scan odometry does: it drifts
    with distance and turns, about 1 % of the distance here)."""
    from ddr_replay.scan_odometry.odometry import ScanOdometryConfig

    return ScanOdometryConfig(max_range=lidar.range_max, map_scans=1)


@dataclass(frozen=True)
class ErrorModel:
    """Sensor errors that grow with distance and rotation (the realistic sensor suite).

    Wheel odometry: the wheels' effective radius is ``wheel_scale`` larger than the nominal one the
    robot's odometry assumes (tyre wear, load), and each wheel slips on the ground by a fraction
    ``slip_per_speed`` per m/s of its speed plus ``slip_per_turn`` per rad/s of the turn rate (the
    wheels scrub in a turn), varying slowly by ``slip_wander`` (relative std, correlation time
    ``slip_tau_s``): what the encoders count runs ahead of the ground. Visual odometry integrates
    the true motion with its increments scaled by 1 + a slowly varying scale error (std
    ``vo_scale_std``, correlation time ``vo_scale_tau_s``: scale drift of 1-2 % per 10 m) and its
    turns by 1 + ``vo_turn_scale``, plus ``vo_turn_noise`` rad per sqrt(rad) of turn of random
    heading error."""

    wheel_scale: float = 0.008
    slip_per_speed: float = 0.01  # per m/s of wheel speed
    slip_per_turn: float = 0.02  # per rad/s of yaw rate
    slip_wander: float = 0.3
    slip_tau_s: float = 5.0
    vo_scale_std: float = 0.015
    vo_scale_tau_s: float = 20.0
    vo_turn_scale: float = -0.01
    vo_turn_noise: float = 0.003  # rad / sqrt(rad)


ERRORS = ErrorModel()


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
    RATES: ClassVar[dict[str, tuple[float, float]]] = {
        "/odom": (20.0, 2.0),
        "/imu": (100.0, 1.0),
        "/wheel_vels": (62.5, 1.0),
        "/wheel_ticks": (62.5, 1.0),
        "/odom_rf2o": (10.0, 25.0),
        "/visual_odom": (15.0, 35.0),
        "/ground_truth": (20.0, 0.5),
    }
    # The realistic suite's: /scan is published when its sweep is complete (a scan period after its
    # stamp); /odom_rf2o is the scan odometry of that scan, stamped as the scan. The loop's EKF, as
    # for every sensor, sees a measurement at its stamp (the log holds the latencies).
    REALISTIC_RATES: ClassVar[dict[str, tuple[float, float]]] = {
        "/odom": (20.0, 2.0),
        "/imu": (100.0, 1.0),
        "/wheel_vels": (62.5, 1.0),
        "/wheel_ticks": (62.5, 1.0),
        "/scan": (LIDAR.rate_hz, 135.0),
        "/odom_rf2o": (LIDAR.rate_hz, 150.0),
        "/visual_odom": (15.0, 35.0),
        "/ground_truth": (20.0, 0.5),
    }

    def __init__(
        self,
        robot: RobotParams,
        seed: int,
        start_ns: int,
        vo_failures: tuple[VoFailure, ...] = (),
        delays: tuple[tuple[str, float], ...] = (),
        room: Room | None = None,
        errors: ErrorModel | None = None,
        lidar: LidarModel = LIDAR,
        scan_odometry: ScanOdometryConfig | None = None,
    ) -> None:
        self.robot = robot
        # the realistic sensor suite (a room): scans, scan odometry, drifting wheel and visual odometry
        self.room = room
        self.errors = (errors or ERRORS) if room is not None else None
        self.lidar = lidar
        self.rates = dict(self.RATES) if room is None else self.realistic_rates(lidar)
        # injected delays (simulate --delay): a late-stamping driver stamps (and so publishes) late
        self.late_ns = {topic: round(seconds * 1e9) for topic, seconds in delays}
        self.start_ns = start_ns
        seeds = np.random.SeedSequence(seed).spawn(len(self.rates))
        self.rng = {topic: np.random.default_rng(s) for topic, s in zip(self.rates, seeds, strict=True)}
        self.next_ms = dict.fromkeys(self.rates, 0.0)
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
        # the realistic suite's state
        self._err_rng = np.random.default_rng(np.random.SeedSequence([seed, 17]))  # the slowly varying errors
        self.slip_wander = 0.0  # the slip's slow variation (relative)
        self.wheel_left = self.wheel_right = 0.0  # what the encoders see: m/s at the nominal radius
        self.angle_left = self.angle_right = 0.0  # rad, as the encoders count
        self.vo_pose = np.zeros(3)  # visual odometry's own integration of the true motion
        self.vo_map = np.zeros(3)  # its map frame in odom (x, y, yaw): moved by each re-initialisation
        self.vo_scale = 0.0
        self._true_prev: tuple[float, float, float] | None = None
        self.scan_odometry: ScanOdometry | None = None
        self._last_match: Match | None = None  # the registration of the last scan, for /odom_rf2o
        if room is not None:
            from ddr_replay.scan_odometry.odometry import ScanOdometry, default_voxel

            config = scan_odometry or rf2o_like(lidar)
            voxel = config.voxel or default_voxel(lidar.range_max)
            self.scan_odometry = ScanOdometry(config, voxel, config.max_range or lidar.range_max)

    @classmethod
    def realistic_rates(cls, lidar: LidarModel = LIDAR) -> dict[str, tuple[float, float]]:
        rates = dict(cls.REALISTIC_RATES)
        rates["/scan"] = (lidar.rate_hz, rates["/scan"][1])
        rates["/odom_rf2o"] = (lidar.rate_hz, rates["/odom_rf2o"][1])
        return rates

    def _encoders(self, s: PlantState) -> tuple[float, float, float, float]:
        """What the wheel encoders see: speeds (m/s at the nominal radius) and angles (rad)."""
        if self.errors is None:
            return s.wheel_left, s.wheel_right, s.angle_left, s.angle_right
        return self.wheel_left, self.wheel_right, self.angle_left, self.angle_right

    def integrate(self, s: PlantState, dt: float) -> None:
        """One step of the on-board dead reckoning, ``s`` the state at the step's end: trapezoidal,
        from the encoder speed and gyro rate at both ends of the step (a pose at t is then the integral
        of the rates up to t, not half a step early or late against the twist and the gyro)."""
        if self.errors is None:
            v_enc = 0.5 * (s.wheel_left + s.wheel_right)
        else:
            self._wheel_step(s, dt)
            self._vo_step(s, dt)
            v_enc = 0.5 * (self.wheel_left + self.wheel_right)
        gyro = s.omega + self.gyro_bias
        v_prev, gyro_prev = (v_enc, gyro) if self._prev is None else self._prev
        self._prev = (v_enc, gyro)
        turn = 0.5 * (gyro_prev + gyro) * dt
        mid = self.odo_yaw + 0.5 * turn
        v_avg = 0.5 * (v_prev + v_enc)
        self.odo_x += v_avg * math.cos(mid) * dt
        self.odo_y += v_avg * math.sin(mid) * dt
        self.odo_yaw = math.atan2(math.sin(self.odo_yaw + turn), math.cos(self.odo_yaw + turn))

    def _wheel_step(self, s: PlantState, dt: float) -> None:
        """The encoders' speeds and angles: scale error and slip (the realistic suite)."""
        e = self.errors
        assert e is not None
        a = dt / e.slip_tau_s  # the slip's slow variation: an Ornstein-Uhlenbeck process of std slip_wander
        self.slip_wander += -a * self.slip_wander + e.slip_wander * math.sqrt(2 * a) * float(self._err_rng.normal())
        slip = max(0.0, 1.0 + self.slip_wander)
        turn_slip = e.slip_per_turn * abs(s.omega)
        left, right = (
            wheel * (1.0 + e.wheel_scale) * (1.0 + slip * (e.slip_per_speed * abs(wheel) + turn_slip))
            for wheel in (s.wheel_left, s.wheel_right)
        )
        self.wheel_left, self.wheel_right = left, right
        R = self.robot.wheel_radius
        self.angle_left += self.wheel_left / R * dt
        self.angle_right += self.wheel_right / R * dt

    def _vo_step(self, s: PlantState, dt: float) -> None:
        """Visual odometry's own integration of the true motion: scale drift and turn errors."""
        e = self.errors
        assert e is not None
        if self._true_prev is None:
            self._true_prev = (s.x, s.y, s.theta)
            return
        px, py, pth = self._true_prev
        self._true_prev = (s.x, s.y, s.theta)
        c, si = math.cos(pth), math.sin(pth)
        fx, fy = c * (s.x - px) + si * (s.y - py), -si * (s.x - px) + c * (s.y - py)  # the step, body frame
        dth = math.atan2(math.sin(s.theta - pth), math.cos(s.theta - pth))
        a = dt / e.vo_scale_tau_s
        self.vo_scale += -a * self.vo_scale + e.vo_scale_std * math.sqrt(2 * a) * float(self._err_rng.normal())
        k = 1.0 + self.vo_scale
        yaw = self.vo_pose[2]
        cy, sy = math.cos(yaw), math.sin(yaw)
        self.vo_pose[0] += k * (cy * fx - sy * fy)
        self.vo_pose[1] += k * (sy * fx + cy * fy)
        turn_err = e.vo_turn_scale * dth + e.vo_turn_noise * math.sqrt(abs(dth)) * float(self._err_rng.normal())
        self.vo_pose[2] = yaw + dth + turn_err

    def due(self, t_ms: float, s: PlantState) -> list[Sample]:
        out = []
        for topic, (rate, latency) in self.rates.items():
            if t_ms + 1e-9 >= self.next_ms[topic]:
                self.next_ms[topic] += 1000.0 / rate
                stamp = self.start_ns + round(t_ms * 1e6)
                sample = getattr(self, "_" + topic.strip("/").replace("/", "_"))(stamp, s, t_ms / 1000.0)
                if sample is not None:
                    sample.late_ns = self.late_ns.get(topic, 0)
                    sample.log_ns = stamp + sample.late_ns + round(latency * 1e6)
                    out.append(sample)
        return out

    # -- one method per topic ---------------------------------------------------------------------
    def _odom(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/odom"]
        half = 0.5 * self.robot.wheel_base
        left, right, _, _ = self._encoders(s)
        v = 0.5 * (left + right) + rng.normal(0, 0.005)
        w = (right - left) / (2 * half) + rng.normal(0, 0.01)
        pose_cov = np.diag([1e-3, 1e-3, BIG, BIG, BIG, 3e-3])
        twist_cov = np.diag([2.5e-5, 1e-6, BIG, BIG, BIG, 1e-4])
        return Sample(
            "/odom",
            "nav_msgs/msg/Odometry",
            stamp,
            0,
            {
                "frame_id": "odom",
                "child_frame_id": "base_link",
                "position": (self.odo_x, self.odo_y, 0.0),
                "orientation": quat_yaw(self.odo_yaw),
                "pose_covariance": pose_cov,
                "linear": (v, 0.0, 0.0),
                "angular": (0.0, 0.0, w),
                "twist_covariance": twist_cov,
            },
        )

    def _imu(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/imu"]
        self.gyro_bias += rng.normal(0, 2e-6)
        return Sample(
            "/imu",
            "sensor_msgs/msg/Imu",
            stamp,
            0,
            {
                "frame_id": "imu_link",
                "orientation": quat_yaw(self.odo_yaw),
                "orientation_covariance": np.diag([1e-3, 1e-3, 1e-3]),
                "angular_velocity": (
                    rng.normal(0, 0.001),
                    rng.normal(0, 0.001),
                    s.omega + self.gyro_bias + rng.normal(0, 0.003),
                ),
                "angular_velocity_covariance": np.diag([9e-6, 9e-6, 9e-6]),
                "linear_acceleration": (
                    s.v_dot + rng.normal(0, 0.02),
                    s.v * s.omega + rng.normal(0, 0.02),
                    9.80665 + rng.normal(0, 0.02),
                ),
                "linear_acceleration_covariance": np.diag([4e-4, 4e-4, 4e-4]),
            },
        )

    def _wheel_vels(self, stamp: int, s: PlantState, t: float) -> Sample:
        rng = self.rng["/wheel_vels"]
        R = self.robot.wheel_radius
        left, right, _, _ = self._encoders(s)
        return Sample(
            "/wheel_vels",
            "irobot_create_msgs/msg/WheelVels",
            stamp,
            0,
            {
                "frame_id": "base_link",
                "left": left / R + rng.normal(0, 0.02),
                "right": right / R + rng.normal(0, 0.02),
            },
        )

    def _wheel_ticks(self, stamp: int, s: PlantState, t: float) -> Sample:
        k = self.robot.ticks_per_rev / (2 * math.pi)
        _, _, angle_left, angle_right = self._encoders(s)
        return Sample(
            "/wheel_ticks",
            "irobot_create_msgs/msg/WheelTicks",
            stamp,
            0,
            {
                "frame_id": "base_link",
                "left": math.floor(angle_left * k),
                "right": math.floor(angle_right * k),
            },
        )

    def _pose_sensor(
        self,
        topic: str,
        stamp: int,
        s: PlantState,
        drift: np.ndarray,
        sigma: float,
        drift_sigma: float,
        extra: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        inflation: float = 1.0,
    ) -> Sample:
        rng = self.rng[topic]
        drift += rng.normal(0, drift_sigma, 3)
        drift[2] *= 0.5
        noise = rng.normal(0, sigma, 3)
        x = s.x + drift[0] + extra[0] + noise[0]
        y = s.y + drift[1] + extra[1] + noise[1]
        yaw = s.theta + drift[2] + extra[2] + noise[2] * 0.5
        var = sigma * sigma * inflation
        return Sample(
            topic,
            "nav_msgs/msg/Odometry",
            stamp,
            0,
            {
                "frame_id": "odom",
                "child_frame_id": "base_link",
                "position": (x, y, 0.0),
                "orientation": quat_yaw(math.atan2(math.sin(yaw), math.cos(yaw))),
                "pose_covariance": np.diag([var, var, BIG, BIG, BIG, var * 0.25]),
                "linear": (0.0, 0.0, 0.0),
                "angular": (0.0, 0.0, 0.0),
                "twist_covariance": np.diag([BIG] * 6),
            },
        )

    def _pose_sample(self, topic: str, stamp: int, pose: np.ndarray, cov3: np.ndarray) -> Sample:
        """A pose sensor's Odometry of (x, y, yaw) with that covariance (the realistic suite)."""
        cov = np.diag([BIG] * 6)
        ix = np.array([0, 1, 5])
        cov[ix[:, None], ix[None, :]] = cov3
        return Sample(
            topic,
            "nav_msgs/msg/Odometry",
            stamp,
            0,
            {
                "frame_id": "odom",
                "child_frame_id": "base_link",
                "position": (float(pose[0]), float(pose[1]), 0.0),
                "orientation": quat_yaw(math.atan2(math.sin(pose[2]), math.cos(pose[2]))),
                "pose_covariance": cov,
                "linear": (0.0, 0.0, 0.0),
                "angular": (0.0, 0.0, 0.0),
                "twist_covariance": np.diag([BIG] * 6),
            },
        )

    def _scan(self, stamp: int, s: PlantState, t: float) -> Sample | None:
        """A LaserScan ray-cast in the room from the true pose, and its registration by the scan
        odometry (what /odom_rf2o publishes)."""
        if self.room is None or self.scan_odometry is None:
            return None
        m = self.lidar
        ranges = scan_ranges(self.room.segments, (s.x, s.y, s.theta), m, self.rng["/scan"])
        # the points as a reader of the message gets them (its float32 fields), so that the log's
        # scans registered again give /odom_rf2o to the bit: scan to scan, a micrometre moves points
        # across voxels, and the difference grows into millimetres
        f32 = np.float32
        r32 = ranges.astype(f32)
        j = np.flatnonzero(np.isfinite(r32) & (r32 >= f32(m.range_min)) & (r32 < f32(m.range_max)))
        r = r32[j].astype(float)
        sign = -1.0 if m.upside_down else 1.0
        a = m.mount[2] + sign * (float(f32(m.angle_min)) + j * float(f32(m.angle_increment)))
        points = np.column_stack([m.mount[0] + r * np.cos(a), m.mount[1] + r * np.sin(a)])
        self._last_match = self.scan_odometry.add(stamp, points)
        intensities = (
            np.where(np.isfinite(ranges), 47.0, 0.0).astype(np.float32) if m.intensities else np.zeros(0, np.float32)
        )
        return Sample(
            "/scan",
            "sensor_msgs/msg/LaserScan",
            stamp,
            0,
            {"frame_id": m.frame_id, "ranges": ranges, "intensities": intensities, "model": m},
        )

    def _odom_rf2o(self, stamp: int, s: PlantState, t: float) -> Sample | None:
        if self.scan_odometry is not None:
            match, self._last_match = self._last_match, None
            if match is None or not match.ok:
                return None  # skipped or lost: no pose for this scan
            t_ns, pose, cov = self.scan_odometry.poses[-1]
            # the registration's (Hessian) covariance, floored at 1 mm and 1 mrad
            return self._pose_sample("/odom_rf2o", t_ns, pose, np.asarray(cov, float) + np.diag([1e-6, 1e-6, 1e-6]))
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
                    self.vo_map = reinitialised(self.vo_map, self.vo_pose, f.jump)
                if t < f.end_s + f.inflated_s:
                    inflation = f.inflation
        if self.errors is not None:
            sigma = 0.0015
            noise = self.rng["/visual_odom"].normal(0, sigma, 3)
            pose = se2_compose(self.vo_map, self.vo_pose) + np.array([noise[0], noise[1], 0.5 * noise[2]])
            var = sigma * sigma * inflation
            return self._pose_sample("/visual_odom", stamp, pose, np.diag([var, var, var * 0.25]))
        return self._pose_sensor(
            "/visual_odom", stamp, s, self.vo_drift, 0.0015, 3e-4, extra=self.vo_offset, inflation=inflation
        )

    def _ground_truth(self, stamp: int, s: PlantState, t: float) -> Sample:
        return Sample(
            "/ground_truth",
            "nav_msgs/msg/Odometry",
            stamp,
            0,
            {
                "frame_id": "odom",
                "child_frame_id": "base_link",
                "position": (s.x, s.y, 0.0),
                "orientation": quat_yaw(s.theta),
                "pose_covariance": np.zeros((6, 6)),
                "linear": (s.v, 0.0, 0.0),
                "angular": (0.0, 0.0, s.omega),
                "twist_covariance": np.zeros((6, 6)),
            },
        )


def message_of(sample: Sample, f) -> object:
    """The ROS message of a sample (``f``: a MessageFactory)."""
    v = sample.values
    stamp = sample.stamp_ns + sample.late_ns
    if sample.msgtype == "nav_msgs/msg/Odometry":
        return f.odometry(
            stamp,
            frame_id=v["frame_id"],
            child_frame_id=v["child_frame_id"],
            position=v["position"],
            orientation=v["orientation"],
            linear=v["linear"],
            angular=v["angular"],
            pose_covariance=v["pose_covariance"].reshape(-1),
            twist_covariance=v["twist_covariance"].reshape(-1),
        )
    if sample.msgtype == "sensor_msgs/msg/Imu":
        return f.imu(
            stamp,
            frame_id=v["frame_id"],
            orientation=v["orientation"],
            angular_velocity=v["angular_velocity"],
            linear_acceleration=v["linear_acceleration"],
            orientation_covariance=v["orientation_covariance"].reshape(-1),
            angular_velocity_covariance=v["angular_velocity_covariance"].reshape(-1),
            linear_acceleration_covariance=v["linear_acceleration_covariance"].reshape(-1),
        )
    if sample.msgtype == "sensor_msgs/msg/LaserScan":
        m = v["model"]
        return f.laser_scan(
            stamp,
            frame_id=v["frame_id"],
            angle_min=m.angle_min,
            angle_max=m.angle_min + (m.beams - 1) * m.angle_increment,
            angle_increment=m.angle_increment,
            time_increment=0.0,
            scan_time=1.0 / m.rate_hz,
            range_min=m.range_min,
            range_max=m.range_max,
            ranges=v["ranges"],
            intensities=v["intensities"],
        )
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
    common: dict[str, Any] = {
        "topic": first.topic,
        "msgtype": first.msgtype,
        "time_source": "header",
        "t_ns": t,
        "header_ns": t.copy(),
        "log_ns": log,
        "frame_id": frame,
    }
    vals = lambda key: np.array([s.values[key] for s in samples], float)  # noqa: E731
    if first.msgtype == "nav_msgs/msg/Odometry":
        return rec.OdometrySamples(
            **common,
            child_frame_id=np.array([s.values["child_frame_id"] for s in samples], dtype=object),
            position=vals("position"),
            orientation=vals("orientation"),
            pose_covariance=vals("pose_covariance").reshape(n, 6, 6),
            linear_velocity=vals("linear"),
            angular_velocity=vals("angular"),
            twist_covariance=vals("twist_covariance").reshape(n, 6, 6),
        )
    if first.msgtype == "sensor_msgs/msg/Imu":
        return rec.ImuSamples(
            **common,
            orientation=vals("orientation"),
            orientation_covariance=vals("orientation_covariance").reshape(n, 3, 3),
            angular_velocity=vals("angular_velocity"),
            angular_velocity_covariance=vals("angular_velocity_covariance").reshape(n, 3, 3),
            linear_acceleration=vals("linear_acceleration"),
            linear_acceleration_covariance=vals("linear_acceleration_covariance").reshape(n, 3, 3),
        )
    raise ValueError(first.msgtype)


def static_transforms(
    lidar: LidarModel | None = None,
) -> list[tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]]:
    """The sensors' mounting on base_link (parent, child, translation, quaternion); with ``lidar``
    (the realistic suite), the laser's frame and mount as its scans are published."""
    ident = (0.0, 0.0, 0.0, 1.0)
    if lidar is None:
        laser = ("base_link", "laser_link", (0.05, 0.0, 0.15), ident)
    else:
        _, q = lidar.mount_transform()
        x, y, _ = lidar.mount
        laser = (
            "base_link",
            lidar.frame_id,
            (x, y, LIDAR_HEIGHT),
            (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        )
    return [
        ("base_link", "imu_link", (0.0, 0.0, 0.03), ident),
        laser,
        ("base_link", "camera_link", (0.1, 0.0, 0.1), tuple(geometry.from_rpy(0.0, 0.0, 0.0))),
    ]
