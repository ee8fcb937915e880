"""Aligning an estimate to a reference before measuring it.

``umeyama``: the least-squares similarity (rotation, translation and optionally scale) between two
point sets, from Umeyama, "Least-squares estimation of transformation parameters between two point
patterns", IEEE PAMI 13(4), 1991 (eqs. 34-43). ``origin``: the rigid motion that puts the first
estimate pose onto the first reference pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.metrics.trajectory import PoseTrajectory, homogeneous, se3_inverse

AlignmentMethod = Literal["none", "se3", "sim3", "scale", "origin", "scale+origin"]
ALIGNMENTS: tuple[AlignmentMethod, ...] = get_args(AlignmentMethod)


@dataclass(frozen=True)
class Alignment:
    method: AlignmentMethod
    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,)
    scale: float
    poses_used: int  # poses the alignment was estimated from (0 for none)

    def to_json(self) -> dict:
        return {
            "method": self.method,
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
            "scale": self.scale,
            "poses_used": self.poses_used,
        }


def umeyama(x: np.ndarray, y: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, c) minimising ``sum |y_i - (c R x_i + t)|^2`` over (n, m) point sets ``x``, ``y``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n, m = x.shape
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float(np.sum(xc * xc)) / n
    cov = yc.T @ xc / n
    U, d, Vt = np.linalg.svd(cov)
    if np.count_nonzero(d > np.finfo(float).eps) < m - 1:
        raise UsageError(
            f"alignment needs poses that span at least a line in {m}-D; the {n} associated positions are "
            "degenerate (a robot that did not move?); drop `align`/`correct_scale` or use `align_origin`"
        )
    S = np.eye(m)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[m - 1, m - 1] = -1.0
    R = U @ S @ Vt
    c = float(np.trace(np.diag(d) @ S)) / var_x if with_scale else 1.0
    t = my - c * R @ mx
    return R, t, c


def align(
    ref: PoseTrajectory,
    est: PoseTrajectory,
    *,
    se3: bool = False,
    correct_scale: bool = False,
    origin: bool = False,
    n_to_align: int = -1,
) -> tuple[PoseTrajectory, Alignment]:
    """The estimate moved onto the reference (evo's ``-a``, ``-s``, ``--align_origin``, ``--n_to_align``):
    ``-a`` an SE(3) Umeyama fit, ``-a -s`` Sim(3), ``-s`` alone the scale only."""
    if n_to_align == 0 or n_to_align < -1:
        raise UsageError(f"`n_to_align` {n_to_align}: give a number of poses >= 1 (or -1 for all)")
    if origin and se3:
        raise UsageError("`align_origin` cannot be combined with `align`")
    if len(ref) != len(est):
        raise ValueError("align needs associated trajectories")
    if origin:
        if len(est) == 0:
            raise UsageError("`align_origin`: no associated poses")
        c, k = 1.0, 1
        if correct_scale:  # as evo: the scale first (alone), then the first poses made to coincide
            k = len(est) if n_to_align == -1 else min(n_to_align, len(est))
            _R, _t, c = umeyama(est.position[:k], ref.position[:k], with_scale=True)
            est = est.transformed(np.eye(3), np.zeros(3), c)
        T = homogeneous(ref.select(slice(0, 1)))[0] @ se3_inverse(homogeneous(est.select(slice(0, 1)))[0])
        kind: AlignmentMethod = "scale+origin" if correct_scale else "origin"
        return est.transformed(T[:3, :3], T[:3, 3]), Alignment(kind, T[:3, :3], T[:3, 3], c, k)
    if not (se3 or correct_scale):
        return est, Alignment("none", np.eye(3), np.zeros(3), 1.0, 0)
    k = len(est) if n_to_align == -1 else min(n_to_align, len(est))
    R, t, c = umeyama(est.position[:k], ref.position[:k], with_scale=correct_scale)
    if not se3:  # -s alone: the scale only
        return est.transformed(np.eye(3), np.zeros(3), c), Alignment("scale", np.eye(3), np.zeros(3), c, k)
    return est.transformed(R, t, c), Alignment("sim3" if correct_scale else "se3", R, t, c, k)
