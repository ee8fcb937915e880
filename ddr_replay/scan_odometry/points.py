"""LaserScan beams -> 2-D points in the robot's base frame, and voxel downsampling."""

from __future__ import annotations

import numpy as np

from ddr_replay import geometry
from ddr_replay.records import ScanSamples


def valid_beams(scans: ScanSamples) -> np.ndarray:
    """(n, k) bool: finite ranges within [range_min, range_max). A range at range_max is the driver's
    "no return" on many lidars, so it is left out too."""
    r = scans.ranges
    lo = scans.range_min[:, None]
    hi = scans.range_max[:, None]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= lo) & (r < hi)
    k = r.shape[1]
    ok &= np.arange(k)[None, :] < scans.beams[:, None]  # the NaN padding of shorter scans
    return ok


def scan_points(
    scans: ScanSamples, i: int, valid: np.ndarray, mount: tuple[np.ndarray, np.ndarray] | None, with_times: bool = False
):
    """(m, 2) points of scan ``i`` in the base frame (with ``with_times`` also each beam's time after the
    scan's stamp, s). ``mount`` is (translation (3,), quaternion (4,)) of base <- laser; the laser may be
    tilted or upside down: points are turned in 3-D, then projected."""
    j = np.flatnonzero(valid[i])
    r = scans.ranges[i, j].astype(float)
    a = scans.angle_min[i] + j * scans.angle_increment[i]
    pts = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)], axis=1)
    if mount is not None:
        t, q = mount
        pts = geometry.rotate(np.broadcast_to(q, (pts.shape[0], 4)), pts) + t
    xy = np.ascontiguousarray(pts[:, :2])
    if with_times:
        dt = float(scans.time_increment[i]) if np.isfinite(scans.time_increment[i]) else 0.0
        return xy, j * dt
    return xy


def deskew(points: np.ndarray, times: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Points measured at ``times`` (s after the stamp) while the base moved at ``velocity`` (body-frame
    vx, vy, wz), expressed in the base frame at the stamp (KISS-ICP's constant-velocity deskew)."""
    if times.size == 0 or not np.any(velocity):
        return points
    a = velocity[2] * times
    c, s = np.cos(a), np.sin(a)
    x = c * points[:, 0] - s * points[:, 1] + velocity[0] * times
    y = s * points[:, 0] + c * points[:, 1] + velocity[1] * times
    return np.column_stack([x, y])


def all_scan_points(scans: ScanSamples, valid: np.ndarray, mount: tuple[np.ndarray, np.ndarray] | None):
    """``scan_points(..., with_times=True)`` of every scan, computed at once: a list of (points, times)."""
    n, _k = scans.ranges.shape
    rows, j = np.nonzero(valid)
    r = scans.ranges[rows, j].astype(float)
    a = scans.angle_min[rows] + j * scans.angle_increment[rows]
    x, y = r * np.cos(a), r * np.sin(a)
    if mount is not None:
        t, q = mount
        R = _matrix(q)
        x, y = R[0, 0] * x + R[0, 1] * y + t[0], R[1, 0] * x + R[1, 1] * y + t[1]
    pts = np.column_stack([x, y])
    dt = np.where(np.isfinite(scans.time_increment), scans.time_increment, 0.0)
    times = j * dt[rows]
    cuts = np.searchsorted(rows, np.arange(1, n))
    return list(zip(np.split(pts, cuts), np.split(times, cuts), strict=True))


def _matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of quaternion (x, y, z, w)."""
    cols = [geometry.rotate(np.asarray(q, float), e) for e in np.eye(3)]
    return np.stack(cols, axis=1)


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 key per point for its voxel (2-D cells of ``voxel`` metres)."""
    ij = np.floor(points / voxel).astype(np.int64)
    return (ij[:, 0] << 32) ^ (ij[:, 1] & 0xFFFFFFFF)


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """The first point of each voxel, in input order."""
    if points.shape[0] == 0:
        return points
    _keys, first = np.unique(voxel_keys(points, voxel), return_index=True)
    return points[np.sort(first)]
