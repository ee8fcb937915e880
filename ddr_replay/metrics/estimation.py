"""Estimation errors of pose sources (wheel, lidar, visual odometry, the EKF) against ground truth.

Time association: ground truth interpolated at each estimate's time (``interpolate``, default), or
the nearest ground-truth sample within ``tolerance_s`` (``nearest``; estimates with none are left
out). Alignment: ``none``, ``origin`` (the first associated poses made to coincide), or ``se2``
(least-squares rotation and translation, Umeyama without scale, in the plane). APE translation RMSE
is evo's: ``sqrt(mean |p_est - p_ref|^2)`` over the associated (and aligned) positions; ``evo_ape tum
gt.tum est.tum`` (with ``-a`` for se2) gives the same number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.metrics.tracking import Stats, wrap

ASSOCIATIONS = ("interpolate", "nearest")
ALIGNMENTS = ("none", "origin", "se2")


@dataclass(frozen=True)
class Trajectory:
    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray | None = None  # body forward speed, where the source gives one
    omega: np.ndarray | None = None


def associate(est: Trajectory, gt: Trajectory, how: str = "interpolate", tolerance_s: float = 0.02):
    """(estimate rows, ground truth at those rows as a Trajectory)."""
    if how not in ASSOCIATIONS:
        raise UsageError(f"association {how!r}: choose interpolate or nearest")
    inside = (est.t_ns >= gt.t_ns[0]) & (est.t_ns <= gt.t_ns[-1])
    if how == "nearest":
        j = np.clip(np.searchsorted(gt.t_ns, est.t_ns), 1, gt.t_ns.size - 1)
        left_closer = (est.t_ns - gt.t_ns[j - 1]) < (gt.t_ns[j] - est.t_ns)
        k = np.where(left_closer, j - 1, j)
        close = np.abs(gt.t_ns[k] - est.t_ns) <= tolerance_s * 1e9
        rows = np.flatnonzero(close)
        k = k[rows]
        pick = lambda a: None if a is None else a[k]  # noqa: E731
        return rows, Trajectory(gt.t_ns[k], gt.x[k], gt.y[k], gt.yaw[k], pick(gt.v), pick(gt.omega))
    rows = np.flatnonzero(inside)
    t = est.t_ns[rows].astype(float)
    tg = gt.t_ns.astype(float)
    interp = lambda a: None if a is None else np.interp(t, tg, a)  # noqa: E731
    yaw = wrap(np.interp(t, tg, np.unwrap(gt.yaw)))
    return rows, Trajectory(est.t_ns[rows], np.interp(t, tg, gt.x), np.interp(t, tg, gt.y), yaw, interp(gt.v), interp(gt.omega))


def align(est_xy: np.ndarray, gt_xy: np.ndarray, est_yaw: np.ndarray, gt_yaw: np.ndarray, how: str):
    """Rotation angle and translation mapping the estimate onto ground truth."""
    if how not in ALIGNMENTS:
        raise UsageError(f"alignment {how!r}: choose none, origin or se2")
    if how == "none" or est_xy.shape[0] == 0:
        return 0.0, np.zeros(2)
    if how == "origin":
        angle = float(wrap(gt_yaw[0] - est_yaw[0]))
        R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        return angle, gt_xy[0] - R @ est_xy[0]
    mu_e, mu_g = est_xy.mean(axis=0), gt_xy.mean(axis=0)
    H = (est_xy - mu_e).T @ (gt_xy - mu_g)
    U, _S, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return float(np.arctan2(R[1, 0], R[0, 0])), mu_g - R @ mu_e


def estimation_errors(est: Trajectory, gt: Trajectory, *, association: str = "interpolate",
                      tolerance_s: float = 0.02, alignment: str = "none") -> dict:
    rows, ref = associate(est, gt, association, tolerance_s)
    xy = np.column_stack([est.x[rows], est.y[rows]])
    gxy = np.column_stack([ref.x, ref.y])
    angle, t = align(xy, gxy, est.yaw[rows], ref.yaw, alignment)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    xy_aligned = xy @ R.T + t
    d = xy_aligned - gxy
    out = {
        "associated": int(rows.size),
        "alignment": alignment,
        "ape_translation_rmse": float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if rows.size else float("nan"),
        "position": Stats.of(np.hypot(d[:, 0], d[:, 1])).to_json(),
        "yaw": Stats.of(wrap(est.yaw[rows] + angle - ref.yaw)).to_json(),
    }
    if est.v is not None and ref.v is not None:
        out["v"] = Stats.of(est.v[rows] - ref.v).to_json()
    if est.omega is not None and ref.omega is not None:
        out["omega"] = Stats.of(est.omega[rows] - ref.omega).to_json()
    return out
