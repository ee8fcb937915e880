"""Synthetic rooms and trajectories for the scan-odometry tests and benchmark (never seen by the tuning)."""

from __future__ import annotations

import math

import numpy as np

from ddr_replay.simulation.lidar import LidarModel, Room, simulate_scans

RATE_HZ = 7.7


def room() -> Room:
    """An 8 x 6 m room with four boxes and a pillar."""
    return Room.rectangle_with_boxes(
        8.0,
        6.0,
        boxes=[
            (1.0, 4.2, 1.8, 5.0),
            (5.5, 0.6, 6.4, 1.2),
            (6.6, 4.0, 7.2, 5.4),
            (3.6, 2.7, 4.0, 3.1),
            (0.5, 0.5, 0.9, 1.3),
        ],
    )


def corridor() -> Room:
    """A 40 m corridor, 2 m wide, with nothing along it: only its walls' normal (y) is constrained."""
    return Room.of(np.array([[-20.0, 0.0, 20.0, 0.0], [-20.0, 2.0, 20.0, 2.0]]))


def trajectory(kind: str, seconds: float, rate_hz: float = RATE_HZ, t0_ns: int = 1_700_000_000_000_000_000):
    """(stamps ns, poses (n, 3)) of the base: "straight", "turn" (in place), "loop" (a rounded tour of the room)."""
    n = int(seconds * rate_hz) + 1
    t = np.arange(n) / rate_hz
    if kind == "straight":
        poses = np.column_stack([1.5 + 0.3 * t, 2.0 + 0.02 * t, np.full(n, 0.02)])
    elif kind == "turn":
        poses = np.column_stack([3.0 + 0 * t, 2.0 + 0 * t, 0.1 + 0.8 * t])
    elif kind == "corridor":
        poses = np.column_stack([-5.0 + 0.4 * t, 1.0 + 0 * t, 0 * t])
    elif kind == "loop":
        # An ellipse around the room's middle, with a slow speed change and the heading along the path.
        s = 2 * math.pi * (t / seconds + 0.05 * np.sin(2 * math.pi * t / seconds))
        x, y = 4.0 + 2.3 * np.cos(s), 3.0 + 1.6 * np.sin(s)
        yaw = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
        poses = np.column_stack([x, y, yaw])
    else:
        raise ValueError(kind)
    return t0_ns + np.round(t * 1e9).astype(np.int64), poses


def scans_of(kind: str, seconds: float, model: LidarModel | None = None, seed: int = 1, the_room: Room | None = None):
    t_ns, poses = trajectory(kind, seconds)
    r = the_room or (corridor() if kind == "corridor" else room())
    return t_ns, poses, simulate_scans(r, t_ns, poses, model or LidarModel(rate_hz=RATE_HZ), seed=seed)


def relative(poses: np.ndarray) -> np.ndarray:
    """Poses relative to the first (what scan odometry starts from)."""
    x0, y0, a0 = poses[0]
    c, s = math.cos(a0), math.sin(a0)
    dx, dy = poses[:, 0] - x0, poses[:, 1] - y0
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, np.unwrap(poses[:, 2] - a0)])
