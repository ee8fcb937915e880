"""Robust point-to-line registration of a 2-D scan against a local map (Gauss-Newton on SE(2)).

Poses are ``(x, y, yaw)``: a point ``p`` of the scan (base frame) is at ``R(yaw) p + (x, y)`` in the
map. Each scan point is matched to the line through its nearest map points (a local line fit of K
neighbours, found with scipy's KD-tree), within ``max_distance``; residuals are weighted by the
Geman-McClure kernel (KISS-ICP's choice). The increment is applied about the robot's position, so
the 3 x 3 covariance ``sigma^2 (J^T W J)^-1`` is that of (x, y, yaw) as nav_msgs/Odometry states it.
Point-to-line (not point-to-point) because only the normal of a wall constrains the pose: along a
corridor the information matrix has a zero direction, and the covariance says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ddr_replay.geometry import wrap_angle

NEIGHBOURS = 5  # map points per line fit
FLATNESS = 0.1  # a line fit counts if the neighbours' variance across it is at most this share of that along it
EIGEN_FLOOR = 1e-2  # information below this fraction of the largest eigenvalue (comparable units) counts as none
UNCONSTRAINED_VAR = 1e6  # variance of what a planar scan does not measure (z, roll, pitch), REP 105 style
DEGENERATE_VAR = 100.0  # variance (m^2, rad^2) along a direction the scan does not constrain (a corridor)


@dataclass(frozen=True)
class Match:
    pose: np.ndarray  # (3,) x, y, yaw
    covariance: np.ndarray  # (3, 3)
    inliers: int  # scan points with a map line within the distance
    iterations: int
    rms: float  # weighted residual RMS (m)
    ok: bool  # enough inliers to trust the pose
    degenerate: np.ndarray | None = None  # (k, 3) unit directions of (x, y, yaw) the scan does not constrain


def rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def register(
    points: np.ndarray,
    tree: cKDTree,
    map_points: np.ndarray,
    guess: np.ndarray,
    *,
    max_distance: float,
    kernel: float,
    max_iterations: int = 30,
    tolerance: float = 1e-4,
    min_inliers: int = 20,
    sigma_floor: float = 0.002,
    point_fallback: bool = True,
) -> Match:
    """The pose of ``points`` (m, 2, base frame) in the map, starting at ``guess``."""
    from ddr_replay.scan_odometry._kernel import normal_equations

    x = np.asarray(guess, float).copy()
    it = 0
    m = points.shape[0]
    lever = float(np.sqrt(np.mean(np.sum(points**2, axis=1)))) if m else 1.0
    H = np.zeros((3, 3))
    g = np.zeros(3)
    r_all = np.zeros(2 * m)
    w_all = np.zeros(2 * m)
    used = 0
    for it in range(1, max_iterations + 1 if tree is not None else 1):  # noqa: B007 - none on an empty map
        c, s = np.cos(x[2]), np.sin(x[2])
        P = points @ np.array([[c, s], [-s, c]]) + x[:2]
        dist, idx = tree.query(P, k=NEIGHBOURS, distance_upper_bound=max_distance)
        used = normal_equations(
            P, x[0], x[1], map_points, dist, idx, max_distance, kernel, H, g, r_all, w_all, point_fallback, FLATNESS
        )
        if used < 3:
            H[:] = 0.0
            break
        step = -_solve(H, g, lever)
        x += step
        if abs(step[0]) + abs(step[1]) < tolerance and abs(step[2]) < tolerance:
            break
    r, wts = r_all[:used], w_all[:used]
    inliers = int(r.size)
    ok = inliers >= min_inliers
    wsum = float(wts.sum()) if r.size else 0.0
    sigma2 = float((wts * r**2).sum() / max(wsum - 3.0, 1.0)) if r.size else 1.0
    sigma2 = max(sigma2, sigma_floor**2)
    rms = float(np.sqrt((wts * r**2).sum() / wsum)) if wsum > 0 else float("nan")
    x[2] = wrap_angle(x[2])
    return Match(x, covariance_of(H, sigma2, lever), inliers, it, rms, ok, degenerate_directions(H, lever))


def degenerate_directions(H: np.ndarray, lever: float) -> np.ndarray | None:
    """Unit (x, y, yaw) directions along which H holds (almost) no information, or None."""
    d, lam, V = _scaled(H, lever)
    top = lam[-1] if lam[-1] > 0 else 0.0
    weak = lam <= EIGEN_FLOOR * top
    if not weak.any() or top == 0.0:
        return None
    dirs = (V[:, weak] * d[:, None]).T
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def _scaled(H: np.ndarray, lever: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H in comparable units (yaw as arc length at the points' RMS distance), its eigen-decomposition."""
    d = np.array([1.0, 1.0, 1.0 / max(lever, 1e-3)])
    lam, V = np.linalg.eigh(H * d[:, None] * d[None, :])
    return d, lam, V


def _solve(H: np.ndarray, g: np.ndarray, lever: float) -> np.ndarray:
    """H^-1 g with the unconstrained directions (eigenvalues below EIGEN_FLOOR of the largest, in
    comparable units) left alone: there the step is zero and the prior (the constant-velocity guess) holds."""
    d, lam, V = _scaled(H, lever)
    top = lam[-1] if lam[-1] > 0 else 1.0
    inv = np.where(lam > EIGEN_FLOOR * top, 1.0 / np.where(lam > 0, lam, 1.0), 0.0)
    return d * (V @ (inv * (V.T @ (d * g))))


def covariance_of(H: np.ndarray, sigma2: float, lever: float = 1.0) -> np.ndarray:
    """sigma^2 H^-1, with DEGENERATE_VAR along the directions H says (almost) nothing about."""
    d, lam, V = _scaled(H, lever)
    top = lam[-1] if lam[-1] > 0 else 0.0
    constrained = lam > max(EIGEN_FLOOR * top, 1e-300)
    var = np.where(constrained, sigma2 / np.where(lam > 0, lam, 1.0), DEGENERATE_VAR)
    C = (V * np.minimum(var, DEGENERATE_VAR)) @ V.T
    C = C * d[:, None] * d[None, :]
    return C
