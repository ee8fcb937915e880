"""A planar lidar: rooms of wall segments and ray-cast LaserScans with range noise and dropouts.

``Room`` holds line segments (walls, boxes); ``LidarModel`` the scanner (beams, rate, limits, noise,
mounting on the robot); ``simulate_scans`` ray-casts it along a trajectory of base poses into a
``ScanSamples`` record, and ``scan_messages`` turns that record into sensor_msgs/LaserScan messages
for a log. Seeded: the same inputs give the same scans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ddr_replay import geometry
from ddr_replay import records as rec


@dataclass(frozen=True)
class Room:
    segments: np.ndarray  # (s, 4) x0 y0 x1 y1

    @staticmethod
    def polygon(corners) -> np.ndarray:
        c = np.asarray(corners, float)
        return np.hstack([c, np.roll(c, -1, axis=0)])

    @classmethod
    def box(cls, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        return cls.polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    @classmethod
    def of(cls, *parts: np.ndarray) -> Room:
        return cls(np.vstack(parts))

    @classmethod
    def rectangle_with_boxes(cls, width: float, height: float, boxes=()) -> Room:
        """Walls of a ``width`` x ``height`` room with its corner at the origin, and boxes (x0, y0, x1, y1)."""
        return cls.of(cls.box(0.0, 0.0, width, height), *[cls.box(*b) for b in boxes])


@dataclass(frozen=True)
class LidarModel:
    beams: int = 360
    rate_hz: float = 7.7
    angle_min: float = -math.pi
    range_min: float = 0.12
    range_max: float = 12.0
    noise_std: float = 0.01  # m, Gaussian range noise
    dropout: float = 0.01  # fraction of beams that return nothing (published as inf)
    frame_id: str = "laser"
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # x, y, yaw of the laser in the base frame
    upside_down: bool = False  # mounted rolled by pi: beam angles run clockwise seen from above
    quantum: float = 0.0  # m: ranges rounded to multiples of this (0: not rounded)
    intensities: bool = True  # False: an empty intensities array (LaserScan's "no intensities")
    extra: dict = field(default_factory=dict)

    @property
    def angle_increment(self) -> float:
        return 2 * math.pi / self.beams

    def mount_transform(self) -> tuple[np.ndarray, np.ndarray]:
        """(translation, quaternion) of base <- laser, as a static TF would hold it."""
        q = geometry.from_rpy(math.pi if self.upside_down else 0.0, 0.0, self.mount[2])
        return np.array([self.mount[0], self.mount[1], 0.0]), np.asarray(q)


def cast(segments: np.ndarray, origin: np.ndarray, angles: np.ndarray, range_max: float) -> np.ndarray:
    """Distance along each ray (angles in the world) to the nearest segment; inf where none within range_max."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (b, 2)
    p = segments[:, :2]
    e = segments[:, 2:] - p  # (s, 2)
    w = p - origin  # (s, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # d x e
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom  # along the ray
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom  # along the segment
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    r = t.min(axis=1)
    return np.where(r <= range_max, r, np.inf)


def scan_ranges(segments: np.ndarray, pose, m: LidarModel, rng: np.random.Generator) -> np.ndarray:
    """One scan's ranges (float32, inf where no return) from base pose ``pose`` (x, y, yaw): ray-cast,
    Gaussian range noise, rounded to ``m.quantum`` when set, dropouts."""
    x, y, yaw = pose
    mx, my, myaw = m.mount
    sign = -1.0 if m.upside_down else 1.0  # an upside-down laser sweeps the other way round
    c, s = math.cos(yaw), math.sin(yaw)
    origin = np.array([x + c * mx - s * my, y + s * mx + c * my])
    world = yaw + myaw + sign * (m.angle_min + np.arange(m.beams) * m.angle_increment)
    r = cast(segments, origin, world, m.range_max)
    r = r + rng.normal(0.0, m.noise_std, m.beams)
    if m.quantum:
        r = np.round(r / m.quantum) * m.quantum
    r[rng.random(m.beams) < m.dropout] = np.inf
    return r.astype(np.float32)


def simulate_scans(
    room: Room,
    t_ns: np.ndarray,
    poses: np.ndarray,
    model: LidarModel | None = None,
    *,
    seed: int = 0,
    topic: str = "/scan",
) -> rec.ScanSamples:
    """Scans at ``t_ns`` from base poses ``poses`` (n, 3: x, y, yaw)."""
    m = model or LidarModel()
    rng = np.random.default_rng(seed)
    n = len(t_ns)
    ranges = np.empty((n, m.beams), np.float32)
    for i in range(n):
        ranges[i] = scan_ranges(room.segments, poses[i], m, rng)
    f = np.full
    t_ns = np.asarray(t_ns, np.int64)
    return rec.ScanSamples(
        topic=topic,
        msgtype="sensor_msgs/msg/LaserScan",
        time_source="header",
        t_ns=t_ns,
        header_ns=t_ns,
        log_ns=t_ns,
        frame_id=f(n, m.frame_id, dtype=object),
        angle_min=f(n, m.angle_min),
        angle_max=f(n, m.angle_min + (m.beams - 1) * m.angle_increment),
        angle_increment=f(n, m.angle_increment),
        time_increment=f(n, 0.0),
        scan_time=f(n, 1.0 / m.rate_hz),
        range_min=f(n, m.range_min),
        range_max=f(n, m.range_max),
        beams=f(n, m.beams, dtype=np.int64),
        ranges=ranges,
        intensities=np.full((n, m.beams), np.nan, np.float32),
    )


def scan_messages(factory, scans: rec.ScanSamples) -> list[tuple[int, object]]:
    """(log time, LaserScan message) of each scan, through a ``MessageFactory``."""
    out = []
    for i in range(len(scans)):
        k = int(scans.beams[i])
        out.append(
            (
                int(scans.log_ns[i]),
                factory.laser_scan(
                    int(scans.header_ns[i]),
                    frame_id=str(scans.frame_id[i]),
                    angle_min=float(scans.angle_min[i]),
                    angle_max=float(scans.angle_max[i]),
                    angle_increment=float(scans.angle_increment[i]),
                    time_increment=float(scans.time_increment[i]),
                    scan_time=float(scans.scan_time[i]),
                    range_min=float(scans.range_min[i]),
                    range_max=float(scans.range_max[i]),
                    ranges=scans.ranges[i, :k],
                    intensities=np.nan_to_num(scans.intensities[i, :k], nan=0.0),
                ),
            )
        )
    return out
