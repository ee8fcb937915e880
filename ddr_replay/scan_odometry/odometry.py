"""Scan-to-local-map lidar odometry, the KISS-ICP recipe in 2-D.

For each scan: the points (base frame, invalid beams dropped) are predicted with a constant-velocity
model (the last motion, scaled by the time since the last registered scan, so a dropped scan is only
a longer step), registered against a voxel local map with the robust point-to-line ``register``
(correspondences within 3 sigma, kernel sigma / 3, sigma adapted from how far registrations moved away
from the prediction), and then added to the map, which keeps at most ``points_per_voxel`` points per
voxel and forgets voxels beyond ``max_range`` of the robot.

``ScanOdometry`` is streaming (one ``add`` per scan: the simulator can drive it); ``scan_odometry``
runs it over a ``ScanSamples`` record and returns an ``OdometrySamples`` (nav_msgs/Odometry shaped:
pose with the registration's covariance, body-frame twist from consecutive poses).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ddr_replay import geometry
from ddr_replay import records as rec
from ddr_replay.errors import ConfigError
from ddr_replay.geometry import wrap_angle
from ddr_replay.scan_odometry.points import all_scan_points, deskew, valid_beams, voxel_downsample, voxel_keys
from ddr_replay.scan_odometry.registration import UNCONSTRAINED_VAR, Match, register, rotation

ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
MAX_MAP_SCANS = 1000  # ScanOdometryConfig.map_scans: a window of scans, each kept whole (about 6 kB)


@dataclass(frozen=True)
class ScanOdometryConfig:
    voxel: float | None = None  # map voxel (m); None: max_range / 100, within [0.02, 0.25] (KISS-ICP's rule)
    max_range: float | None = None  # m; None: the scans' range_max, at most 30
    source_voxel_factor: float = 1.5  # the registered points: one per voxel of this many map voxels (KISS-ICP: 1.5)
    dense_points: int = 150  # the coarser source grid only while it leaves this many points
    points_per_voxel: int = (
        1  # more makes noisy bands along walls whose line fits tilt (a corridor then looks constrained)
    )
    initial_sigma: float = 0.3  # m: the correspondence scale before any motion was seen
    min_sigma: float | None = None  # m; None: the voxel size (the threshold never collapses on clean data)
    min_motion: float = 0.01  # m: registrations that moved less than this teach the threshold nothing
    min_points: int = 30  # a scan with fewer valid beams is skipped
    min_inliers: int = 20
    max_iterations: int = 12
    max_gap_s: float = 2.0  # past this the constant-velocity prior is not trusted: predict no motion
    # undo the motion during a scan (beam times from time_increment), at the last velocity: off, it made
    # drive_square worse
    deskew: bool = False
    # the local map holds the last this many scans (0: every scan within max_range, KISS-ICP's map);
    # 1 registers each scan to the one before (scan-to-scan, as RF2O): drifts with distance and turns;
    # at most MAX_MAP_SCANS (the window keeps every point of each)
    map_scans: int = 0

    @classmethod
    def from_mapping(cls, values: dict, where: str) -> ScanOdometryConfig:
        """The configuration a (possibly untrusted) mapping spells: each value checked (ConfigError)."""
        from ddr_replay.checks import flag, number

        known = {f.name: f for f in dataclasses.fields(cls)}
        out: dict = {}
        for key, value in values.items():
            if key not in known:
                raise ConfigError(f"{where}: unknown key {key!r} (known: {', '.join(known)})")
            name = f"{where} {key}"
            if key == "deskew":
                out[key] = flag(value, name)
            elif value is None and "None" in str(known[key].type):  # the fields that default to "derived"
                out[key] = None
            elif key == "map_scans":
                out[key] = int(number(value, name, low=0, high=MAX_MAP_SCANS, integer=True))
            elif known[key].type == "int":
                out[key] = int(number(value, name, low=1, high=100_000, integer=True))
            else:
                out[key] = number(value, name, low=0, low_open=True, high=1000)
        return cls(**out)


@dataclass
class _Threshold:
    """KISS-ICP's adaptive threshold: sigma = RMS of the model deviation seen so far."""

    initial: float
    floor: float
    min_motion: float
    sse: float = 0.0
    n: int = 0

    def sigma(self) -> float:
        return max(math.sqrt(self.sse / self.n), self.floor) if self.n else self.initial

    def update(self, deviation: np.ndarray, max_range: float) -> None:
        error = float(np.hypot(deviation[0], deviation[1]) + 2.0 * max_range * abs(math.sin(0.5 * deviation[2])))
        if error > self.min_motion:
            self.sse += error**2
            self.n += 1


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b for SE(2) poses (x, y, yaw)."""
    R = rotation(a[2])
    xy = a[:2] + R @ b[:2]
    return np.array([xy[0], xy[1], wrap_angle(a[2] + b[2])])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a^-1 * b."""
    R = rotation(a[2])
    xy = R.T @ (b[:2] - a[:2])
    return np.array([xy[0], xy[1], wrap_angle(b[2] - a[2])])


class LocalMap:
    """Points in voxels of ``voxel`` metres, at most ``per_voxel`` each; a KD-tree rebuilt on change.
    With ``scans`` > 0 only the last that many scans' points (a sliding window of scans)."""

    def __init__(self, voxel: float, per_voxel: int, max_range: float, scans: int = 0) -> None:
        self.voxel, self.per_voxel, self.max_range = voxel, per_voxel, max_range
        self.points = np.zeros((0, 2))
        self.tree: cKDTree | None = None
        self._window: collections.deque[np.ndarray] | None = collections.deque(maxlen=scans) if scans else None

    def add(self, world_points: np.ndarray, centre: np.ndarray) -> None:
        if self._window is not None:
            self._window.append(world_points)
            pts = np.vstack(self._window)
        else:
            pts = np.vstack([self.points, world_points])
        keep = np.sum((pts - centre) ** 2, axis=1) <= self.max_range**2
        pts = pts[keep]
        keys = voxel_keys(pts, self.voxel)
        order = np.argsort(keys, kind="stable")  # older points first within a voxel
        sk = keys[order]
        start = np.flatnonzero(np.concatenate([[True], sk[1:] != sk[:-1]]))
        rank = np.arange(sk.size) - np.repeat(start, np.diff(np.append(start, sk.size)))
        self.points = pts[np.sort(order[rank < self.per_voxel])]
        self.tree = (
            cKDTree(self.points, balanced_tree=False, compact_nodes=False) if self.points.shape[0] else None
        )  # faster to build, as fast to query


@dataclass
class ScanOdometry:
    """Streaming scan odometry: ``add(t_ns, points)`` per scan, in time order."""

    config: ScanOdometryConfig
    voxel: float
    max_range: float
    poses: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)  # (t_ns, pose, cov 3x3)
    stats: dict = field(default_factory=lambda: {"matched": 0, "failed": 0, "skipped": 0, "gaps": 0, "degenerate": 0})

    def __post_init__(self) -> None:
        c = self.config
        self.map = LocalMap(self.voxel, c.points_per_voxel, self.max_range, c.map_scans)
        self.threshold = _Threshold(
            c.initial_sigma, c.min_sigma if c.min_sigma is not None else self.voxel, c.min_motion
        )
        self._velocity = np.zeros(3)  # body-frame motion per second of the last step
        self._last_t: int | None = None
        self._last_dt: float | None = None

    @property
    def pose(self) -> np.ndarray | None:
        return self.poses[-1][1] if self.poses else None

    def add(self, t_ns: int, points: np.ndarray, times: np.ndarray | None = None) -> Match | None:
        """Register one scan (``points`` (m, 2) in the base frame, ``times`` each point's time after
        ``t_ns`` in s, for the deskew); None when it is skipped."""
        c = self.config
        if times is not None and c.deskew:
            points = deskew(points, times, self._velocity)
        if points.shape[0] < c.min_points:
            self.stats["skipped"] += 1
            return None
        fine = voxel_downsample(points, 0.5 * self.voxel)  # what the map keeps
        source = voxel_downsample(points, self.config.source_voxel_factor * self.voxel)  # what is registered
        if source.shape[0] < c.dense_points:  # a sparse scan (a short-range lidar) keeps every voxel's point
            source = voxel_downsample(points, self.voxel)
        if not self.poses:
            pose = np.zeros(3)
            cov = np.zeros((3, 3))
            self.poses.append((int(t_ns), pose, cov))
            self.map.add(_to_world(fine, pose), pose[:2])
            self._last_t = int(t_ns)
            return Match(pose, cov, source.shape[0], 0, 0.0, True)
        previous = self.poses[-1][1]  # self.pose: there is one now
        assert self._last_t is not None  # set with the first pose
        dt = (int(t_ns) - self._last_t) / 1e9
        if dt <= 0:
            self.stats["skipped"] += 1  # a repeated or older stamp
            return None
        if self._last_dt is not None and dt > 1.5 * self._last_dt:
            self.stats["gaps"] += 1
        step = self._velocity * dt if dt <= c.max_gap_s else np.zeros(3)
        guess = compose(previous, step)
        sigma = self.threshold.sigma()
        match = register(
            source,
            self.map.tree,
            self.map.points,
            guess,
            max_distance=3.0 * sigma,
            kernel=sigma / 3.0,
            max_iterations=c.max_iterations,
            min_inliers=c.min_inliers,
        )
        if not match.ok and sigma < c.initial_sigma:  # lost: once more with the wide start threshold
            match = register(
                source,
                self.map.tree,
                self.map.points,
                guess,
                max_distance=3.0 * c.initial_sigma,
                kernel=c.initial_sigma / 3.0,
                max_iterations=c.max_iterations,
                min_inliers=c.min_inliers,
            )
        if not match.ok:
            self.stats["failed"] += 1
            return match
        self.stats["matched"] += 1
        if match.degenerate is not None:
            # Along what the scan cannot see (a corridor's length) the robot is taken not to move: the
            # constant-velocity prior would otherwise run away there. The covariance says so.
            self.stats["degenerate"] += 1
            delta = match.pose - previous
            delta[2] = wrap_angle(delta[2])
            for d in match.degenerate:
                delta -= d * float(d @ delta)
            match = dataclasses.replace(
                match, pose=np.array([*(previous[:2] + delta[:2]), wrap_angle(previous[2] + delta[2])])
            )
        self.threshold.update(between(guess, match.pose), self.max_range)
        motion = between(previous, match.pose)
        self._velocity = motion / dt
        self._last_dt, self._last_t = dt, int(t_ns)
        self.poses.append((int(t_ns), match.pose, match.covariance))
        self.map.add(_to_world(fine, match.pose), match.pose[:2])
        return match


def _to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return points @ rotation(pose[2]).T + pose[:2]


def default_voxel(max_range: float) -> float:
    return float(np.clip(max_range / 100.0, 0.02, 0.25))


@dataclass(frozen=True)
class ScanOdometryResult:
    odometry: rec.OdometrySamples
    scans: int
    matched: int  # scans registered against the map (the first scan starts it and is not counted)
    failed: int
    skipped: int  # too few valid beams, or a stamp not after the previous one
    gaps: int  # steps longer than 1.5 scan periods (dropped scans)
    degenerate: int  # registrations with a direction the scan did not constrain
    invalid_beams: int
    path_length_m: float
    elapsed_s: float
    voxel: float
    max_range: float
    # the poses' scatter about a smooth motion over what their Hessian covariance allows (a variance
    # ratio, median based; ~1 when that covariance is honest): the covariances are scaled by it when above 1
    covariance_scale: float = 1.0

    def summary(self) -> dict:
        return {
            "scans": self.scans,
            "matched": self.matched,
            "failed": self.failed,
            "skipped": self.skipped,
            "gaps": self.gaps,
            "degenerate": self.degenerate,
            "invalid_beams": self.invalid_beams,
            "poses": len(self.odometry),
            "path_length_m": round(self.path_length_m, 6),
            "voxel_m": self.voxel,
            "max_range_m": self.max_range,
            "covariance_scale": round(self.covariance_scale, 3),
        }


def scan_odometry(
    scans: rec.ScanSamples,
    *,
    mount: tuple[np.ndarray, np.ndarray] | None = None,
    config: ScanOdometryConfig | None = None,
    topic: str = "/odom_scan",
    world_frame: str = "odom",
    base_frame: str = "base_link",
) -> ScanOdometryResult:
    """Odometry of ``base_frame`` from ``scans``; ``mount`` is base <- laser (translation, quaternion).

    The first registered scan's base pose is the origin of ``world_frame``."""
    start = time.perf_counter()
    cfg = config or ScanOdometryConfig()
    n = len(scans)
    valid = valid_beams(scans)
    finite_max = scans.range_max[np.isfinite(scans.range_max)] if n else np.zeros(0)
    max_range = cfg.max_range or float(min(np.median(finite_max) if finite_max.size else 30.0, 30.0))
    voxel = cfg.voxel or default_voxel(max_range)
    odo = ScanOdometry(cfg, voxel, max_range)
    for i, (points, times) in enumerate(all_scan_points(scans, valid, mount)):
        odo.add(int(scans.t_ns[i]), points, times)
    scale = consistency_scale(odo.poses)
    poses = [(t, p, c * max(scale, 1.0)) for t, p, c in odo.poses]
    record = odometry_record(poses, scans, topic=topic, world_frame=world_frame, base_frame=base_frame)
    xy = record.position[:, :2]
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(record) > 1 else 0.0
    total = int(np.count_nonzero(np.arange(valid.shape[1])[None, :] < scans.beams[:, None])) if n else 0
    return ScanOdometryResult(
        record,
        n,
        odo.stats["matched"],
        odo.stats["failed"],
        odo.stats["skipped"],
        odo.stats["gaps"],
        odo.stats["degenerate"],
        total - int(valid.sum()),
        length,
        time.perf_counter() - start,
        voxel,
        max_range,
        scale,
    )


CHI2_3_MEDIAN = 2.366  # the median of a chi-square with 3 degrees of freedom


def consistency_scale(poses: list[tuple[int, np.ndarray, np.ndarray]]) -> float:
    """How much more the poses scatter about a locally smooth motion than their covariances say: the
    median over scans of d^T S^-1 d / median(chi2_3), d = p[i+2] - 3 p[i+1] + 3 p[i] - p[i-1] (the third
    difference: a constant acceleration, a curve, leaves nothing), S = C[i+2] + 9 C[i+1] + 9 C[i] + C[i-1]
    (independent registrations), over runs of four evenly spaced scans (steps within 20 % of each other).
    The Hessian covariance sigma^2 H^-1 counts the residuals as independent, which a real scan's
    (correlated line fits, beam timing, a weakly constrained direction that the prior carries) are not;
    the median leaves the few jerks (starts, stops) out. 1.0 with too few runs."""
    k = len(poses)
    if k < 8:
        return 1.0
    t = np.array([p[0] for p in poses], np.int64) / 1e9
    x = np.array([p[1] for p in poses], float)
    x[:, 2] = np.unwrap(x[:, 2])
    C = np.array([p[2] for p in poses], float)
    dt = np.diff(t)
    even = (np.abs(dt[1:-1] / dt[:-2] - 1.0) < 0.2) & (np.abs(dt[2:] / dt[:-2] - 1.0) < 0.2)
    d = (x[3:] - 3.0 * x[2:-1] + 3.0 * x[1:-2] - x[:-3])[even]
    Sig = (C[3:] + 9.0 * C[2:-1] + 9.0 * C[1:-2] + C[:-3])[even] + np.eye(3) * 1e-12
    if d.shape[0] < 5:
        return 1.0
    try:
        chi2 = np.einsum("ni,ni->n", d, np.linalg.solve(Sig, d[:, :, None])[:, :, 0])
    except np.linalg.LinAlgError:
        return 1.0
    chi2 = chi2[np.isfinite(chi2)]
    return float(np.median(chi2) / CHI2_3_MEDIAN) if chi2.size else 1.0


def odometry_record(
    poses: list[tuple[int, np.ndarray, np.ndarray]],
    scans: rec.ScanSamples,
    *,
    topic: str,
    world_frame: str,
    base_frame: str,
) -> rec.OdometrySamples:
    """The registered poses as nav_msgs/Odometry rows (stamped as their scans)."""
    k = len(poses)
    t_ns = np.array([p[0] for p in poses], np.int64)
    pose = np.array([p[1] for p in poses]).reshape(k, 3)
    cov3 = np.array([p[2] for p in poses]).reshape(k, 3, 3)
    rows = np.searchsorted(scans.t_ns, t_ns)
    rows = np.clip(rows, 0, max(len(scans) - 1, 0))
    pose_cov = np.zeros((k, 6, 6))
    ix = np.array([0, 1, 5])
    pose_cov[:, ix[:, None], ix[None, :]] = cov3
    for d in (2, 3, 4):
        pose_cov[:, d, d] = UNCONSTRAINED_VAR  # z, roll, pitch: a planar scan says nothing of them
    linear = np.zeros((k, 3))
    angular = np.zeros((k, 3))
    twist_cov = np.zeros((k, 6, 6))
    for d in range(6):
        twist_cov[:, d, d] = UNCONSTRAINED_VAR
    if k > 1:
        dt = np.diff(t_ns) / 1e9
        d_body = np.array([between(pose[j], pose[j + 1]) for j in range(k - 1)])
        linear[1:, :2] = d_body[:, :2] / dt[:, None]
        angular[1:, 2] = d_body[:, 2] / dt
        for j in range(1, k):
            R = np.eye(3)
            R[:2, :2] = rotation(pose[j, 2])
            c = (R.T @ (cov3[j] + cov3[j - 1]) @ R) / dt[j - 1] ** 2  # in the body frame, per second
            twist_cov[j, ix[:, None], ix[None, :]] = np.minimum(c, UNCONSTRAINED_VAR)
    yaw_q = geometry.from_rpy(np.zeros(k), np.zeros(k), pose[:, 2]) if k else np.zeros((0, 4))
    return rec.OdometrySamples(
        topic=topic,
        msgtype=ODOMETRY_TYPE,
        time_source=scans.time_source,
        t_ns=t_ns,
        header_ns=scans.header_ns[rows] if k else np.zeros(0, np.int64),
        log_ns=scans.log_ns[rows] if k else np.zeros(0, np.int64),
        frame_id=np.full(k, world_frame, dtype=object),
        child_frame_id=np.full(k, base_frame, dtype=object),
        position=np.column_stack([pose[:, :2], np.zeros(k)]),
        orientation=np.asarray(yaw_q).reshape(k, 4),
        pose_covariance=pose_cov,
        linear_velocity=linear,
        angular_velocity=angular,
        twist_covariance=twist_cov,
    )
