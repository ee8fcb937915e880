"""Estimation errors of pose sources (wheel, lidar, visual odometry, the EKF) against ground truth,
computed by the APE code (``evaluation``), in 3-D.

Time association: ground truth interpolated at each estimate's stamp (``interpolate``, default),
never across a ground-truth gap longer than ``max_gap_s`` (default three sample periods of the
sparser source; the estimates in longer gaps are counted, not compared), or evo's ``nearest``
within ``tolerance_s`` (the shorter trajectory drives, each of its poses used once). Alignment:
``none``, ``origin`` (the first associated poses made to coincide), ``se3`` (Umeyama), or ``se2``
(both projected onto the xy plane first, then Umeyama: a fit in the plane). APE translation RMSE is
``sqrt(mean |p_est - p_gt|^2)`` over the associated positions in 3-D; ``dimension`` says whether the
data were planar or projected. Yaw and velocity errors are the planar heading and body-frame ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, cast, get_args

import numpy as np

from ddr_replay import geometry
from ddr_replay.errors import UsageError
from ddr_replay.metrics.association import ASSOCIATIONS, AssociationName
from ddr_replay.metrics.evaluation import Settings, evaluate_ape
from ddr_replay.metrics.tracking import Stats
from ddr_replay.metrics.trajectory import PoseTrajectory
from ddr_replay.records import stamps_s

EstimationAlignment = Literal["none", "origin", "se2", "se3"]
ALIGNMENTS: tuple[EstimationAlignment, ...] = get_args(EstimationAlignment)


@dataclass(frozen=True)
class Trajectory:
    t_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray | None = None  # body forward speed, where the source gives one
    omega: np.ndarray | None = None
    z: np.ndarray | None = None  # height, where the source gives one (else 0)

    def poses(self, name: str) -> PoseTrajectory:
        z = np.zeros_like(self.x, dtype=float) if self.z is None else self.z
        zero = np.zeros_like(self.yaw, dtype=float)
        return PoseTrajectory(
            name,
            stamps_s(self.t_ns),
            np.column_stack([self.x, self.y, z]).astype(float),
            geometry.from_rpy(zero, zero, np.asarray(self.yaw, float)).reshape(-1, 4),
        )


def _finite_rows(traj: Trajectory) -> np.ndarray:
    ok = np.isfinite(traj.x) & np.isfinite(traj.y) & np.isfinite(traj.yaw)
    if traj.z is not None:
        ok &= np.isfinite(traj.z)
    return np.flatnonzero(ok)


def _take(traj: Trajectory, rows: np.ndarray) -> Trajectory:
    def pick(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.asarray(a)[rows]

    return Trajectory(
        traj.t_ns[rows], traj.x[rows], traj.y[rows], traj.yaw[rows], pick(traj.v), pick(traj.omega), pick(traj.z)
    )


def estimation_errors(
    est: Trajectory,
    gt: Trajectory,
    *,
    association: AssociationName = "interpolate",
    tolerance_s: float = 0.02,
    alignment: EstimationAlignment = "none",
    max_gap_s: float | None = None,
) -> dict:
    if association not in ASSOCIATIONS:
        raise UsageError(f"association {association!r}: choose interpolate or nearest")
    if alignment not in ALIGNMENTS:
        raise UsageError(f"alignment {alignment!r}: choose none, origin, se2 or se3")
    est, gt = _take(est, _finite_rows(est)), _take(gt, _finite_rows(gt))
    ref_p, est_p = gt.poses("ground truth"), est.poses("estimate")
    if alignment == "se2":
        ref_p, est_p = ref_p.projected("xy"), est_p.projected("xy")
    settings = Settings(
        association=association,
        t_max_diff=tolerance_s,
        max_gap=max_gap_s,
        align=alignment in ("se2", "se3"),
        align_origin=alignment == "origin",
    )
    try:
        ev = evaluate_ape(ref_p, est_p, settings)
    except UsageError as err:
        if not any(w in err.message for w in ("no poses", "no stamps", "no finite poses")):
            raise
        return {
            "associated": 0,
            "alignment": alignment,
            "dimension": "none associated",
            "note": err.message,
            "ape_translation_rmse": float("nan"),
            "position": Stats.of(np.zeros(0)).to_json(),
            "yaw": Stats.of(np.zeros(0)).to_json(),
        }
    a = ev.association
    rows = a.est_index
    angle = float(np.arctan2(ev.alignment.rotation[1, 0], ev.alignment.rotation[0, 0]))
    gt_yaw = np.unwrap(gt.yaw)
    t_gt = gt.t_ns.astype(float)
    t_pair = est.t_ns[rows].astype(float)  # interpolate: the reference sampled at these
    if a.method == "nearest":
        ref_rows = a.ref_index

        def at(arr: np.ndarray | None) -> np.ndarray | None:
            return None if arr is None else np.asarray(arr)[ref_rows]

        ref_yaw = gt.yaw[ref_rows]
    else:

        def at(arr: np.ndarray | None) -> np.ndarray | None:
            return None if arr is None else np.interp(t_pair, t_gt, arr)

        # geometry.wrap_angle is typed ``np.ndarray | float``: an array in, an array out.
        ref_yaw = cast(np.ndarray, geometry.wrap_angle(np.interp(t_pair, t_gt, gt_yaw)))
    out = {
        "associated": int(a.pairs),
        "alignment": alignment,
        # se2 projected both before aligning them: the evaluation itself saw planar data
        "dimension": "projected to the xy plane" if alignment == "se2" else ev.dimension,
        "association": {
            "method": a.method,
            "dropped_in_gaps": a.dropped_in_gaps,
            **({"max_gap_s": a.max_gap} if a.method == "interpolate" else {"t_max_diff_s": tolerance_s}),
        },
        "ape_translation_rmse": ev.errors.stats.rmse,
        "position": Stats.of(ev.errors.errors).to_json(),
        "yaw": Stats.of(cast(np.ndarray, geometry.wrap_angle(est.yaw[rows] + angle - ref_yaw))).to_json(),
    }
    ref_v, ref_w = at(gt.v), at(gt.omega)
    if est.v is not None and ref_v is not None:
        out["v"] = Stats.of(est.v[rows] - ref_v).to_json()
    if est.omega is not None and ref_w is not None:
        out["omega"] = Stats.of(est.omega[rows] - ref_w).to_json()
    return out
