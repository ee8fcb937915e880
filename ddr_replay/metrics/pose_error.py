"""Absolute and relative pose errors (APE, RPE) of an estimate against a reference, in 3-D.

The definitions are evo's, so that its users read the same numbers:

- APE: per associated pose, ``E_i = P_i^-1 Q_i`` (estimate P, reference Q); ``trans_part`` and
  ``point_distance`` are ``|p_i - q_i|``, ``rot_part`` is ``|R(E_i) - I|_F``, ``full`` is
  ``|E_i - I|_F``, ``angle_deg`` / ``angle_rad`` the rotation angle of ``E_i``.
- RPE: per pose pair (i, j), ``E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` with the same relations;
  ``point_distance`` is ``| |q_j - q_i| - |p_j - p_i| |``, ``point_distance_error_ratio`` (RPE only)
  that in percent of ``|q_j - q_i|`` (pairs whose reference did not move are left out). Pairs are
  chosen on the estimate's poses (or the reference's) by a ``delta`` in frames, metres of path, or
  degrees / radians of accumulated rotation, consecutive or all pairs (within ``delta * delta_tol``).
- Statistics: rmse, mean, median, std (population), min, max, sse over the errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.metrics.trajectory import PoseTrajectory, homogeneous, rotation_angles, se3_inverse

RELATIONS = ("trans_part", "rot_part", "full", "angle_deg", "angle_rad", "point_distance")
RPE_RELATIONS = (*RELATIONS, "point_distance_error_ratio")  # evo's: the point distance error in % of |q_j - q_i|
DELTA_UNITS = ("f", "m", "d", "r")
UNITS = {
    "trans_part": "m",
    "point_distance": "m",
    "point_distance_error_ratio": "%",
    "angle_deg": "deg",
    "angle_rad": "rad",
    "rot_part": "",
    "full": "",
}


@dataclass(frozen=True)
class ErrorStats:
    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float

    @staticmethod
    def of(errors: np.ndarray) -> ErrorStats:
        e = np.asarray(errors, float)
        if e.size == 0:
            nan = float("nan")
            return ErrorStats(nan, nan, nan, nan, nan, nan, nan)
        sq = e * e
        return ErrorStats(
            float(np.sqrt(np.mean(sq))),
            float(np.mean(e)),
            float(np.median(e)),
            float(np.std(e)),
            float(np.min(e)),
            float(np.max(e)),
            float(np.sum(sq)),
        )

    def to_json(self) -> dict:
        return dict(vars(self))


@dataclass(frozen=True)
class PoseErrors:
    """Errors of one evaluation: one value per pose (APE) or per pose pair (RPE)."""

    metric: str  # "ape" or "rpe"
    relation: str
    errors: np.ndarray  # (k,)
    t_s: np.ndarray  # (k,) the estimate's stamp of each error (for RPE: the pair's second pose)
    distances: np.ndarray  # (k,) the reference's distance travelled at each error, m
    pair_index: np.ndarray | None = None  # (k, 2) RPE: the pose indices (i, j) of each pair
    stats: ErrorStats = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stats", ErrorStats.of(self.errors))

    @property
    def unit(self) -> str:
        return UNITS[self.relation]


def _check_relation(relation: str, allowed: tuple[str, ...] = RELATIONS) -> None:
    if relation not in allowed:
        raise UsageError(f"`pose_relation` {relation!r}: choose one of {', '.join(allowed)}")


def _relation_errors(E: np.ndarray, relation: str) -> np.ndarray:
    """Errors of (k, 4, 4) error poses under a rotation or full relation."""
    norms: np.ndarray  # np.linalg.norm's stubs type an axis-wise norm as a scalar or Any
    if relation == "rot_part":
        norms = np.linalg.norm(E[:, :3, :3] - np.eye(3), axis=(1, 2))
        return norms
    if relation == "full":
        norms = np.linalg.norm(E - np.eye(4), axis=(1, 2))
        return norms
    angle = rotation_angles(E[:, :3, :3])
    return np.rad2deg(angle) if relation == "angle_deg" else angle


def ape(ref: PoseTrajectory, est: PoseTrajectory, relation: str = "trans_part") -> PoseErrors:
    """APE of associated (and aligned) trajectories of equal length."""
    _check_relation(relation)
    if len(ref) != len(est):
        raise ValueError("ape needs associated trajectories")
    if relation in ("trans_part", "point_distance"):
        err = np.linalg.norm(est.position - ref.position, axis=1)
    else:
        E = np.einsum("nij,njk->nik", se3_inverse(homogeneous(est)), homogeneous(ref))
        err = _relation_errors(E, relation)
    return PoseErrors("ape", relation, err, est.t_s, ref.distances())


def _pairs_by_frames(n: int, delta: int, all_pairs: bool) -> np.ndarray:
    if all_pairs:
        i = np.arange(max(n - delta, 0))
        return np.column_stack([i, i + delta])
    ids = np.arange(0, n, delta)
    return np.column_stack([ids[:-1], ids[1:]])


def _consecutive_by_accumulation(steps: np.ndarray, delta: float) -> np.ndarray:
    """Pairs (start, end) where the accumulated step sum since the last start reaches ``delta``."""
    pairs, acc, start = [], 0.0, 0
    for k, s in enumerate(steps.tolist(), start=1):
        acc += s
        if acc >= delta:
            pairs.append((start, k))
            acc, start = 0.0, k
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def _pairs_by_path(traj: PoseTrajectory, delta: float, tol: float, all_pairs: bool) -> np.ndarray:
    if not all_pairs:
        steps = np.linalg.norm(np.diff(traj.position, axis=0), axis=1)
        return _consecutive_by_accumulation(steps, delta)
    d = traj.distances()
    pairs = []
    for i in range(d.size - 1):  # the later pose whose path distance from i is nearest delta
        ahead = d[i + 1 :] - d[i]
        k = int(np.argmin(np.abs(ahead - delta)))
        if abs(ahead[k] - delta) <= tol:
            pairs.append((i, i + 1 + k))
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def _pairs_by_angle(traj: PoseTrajectory, delta: float, tol: float, degrees: bool, all_pairs: bool) -> np.ndarray:
    bound = 180.0 if degrees else np.pi
    if not 0.0 <= delta <= bound:
        raise UsageError(f"`delta` {delta:g}: an angle delta must be within [0, {bound:g}]")
    delta_r, tol_r = (np.deg2rad(delta), np.deg2rad(tol)) if degrees else (delta, tol)
    R = traj.rotations()
    if not all_pairs:
        steps = rotation_angles(np.einsum("nji,njk->nik", R[:-1], R[1:]))
        return _consecutive_by_accumulation(steps, delta_r)
    pairs: list[tuple[int, int]] = []
    for i in range(len(traj) - 1):  # the direct angle between pose i and every later pose
        ang = rotation_angles(np.einsum("ji,njk->nik", R[i], R[i + 1 :]))
        j = np.flatnonzero((ang >= delta_r - tol_r) & (ang <= delta_r + tol_r)) + i + 1
        pairs.extend((i, int(k)) for k in j)
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def rpe_pairs(
    traj: PoseTrajectory, delta: float, unit: str = "f", *, all_pairs: bool = False, delta_tol: float = 0.1
) -> np.ndarray:
    """(k, 2) pose index pairs ``delta`` apart in ``unit``: frames, metres of path, degrees or radians."""
    if unit not in DELTA_UNITS:
        raise UsageError(f"`delta_unit` {unit!r}: choose f (frames), m (metres), d (degrees) or r (radians)")
    if not (np.isfinite(delta) and delta > 0):
        raise UsageError(f"`delta` {delta}: give a finite number > 0")
    if not (np.isfinite(delta_tol) and delta_tol >= 0):
        raise UsageError(f"`delta_tol` {delta_tol}: give a finite number >= 0")
    if unit == "f":
        if float(delta) != int(delta):
            raise UsageError(f"`delta` {delta:g}: a delta in frames must be a whole number")
        pairs = _pairs_by_frames(len(traj), int(delta), all_pairs)
    elif unit == "m":
        pairs = _pairs_by_path(traj, delta, delta * delta_tol, all_pairs)
    else:
        pairs = _pairs_by_angle(traj, delta, delta * delta_tol, unit == "d", all_pairs)
    if pairs.shape[0] == 0:
        raise UsageError(
            f"`delta` {delta:g} ({unit}) gives no pose pairs among {len(traj)} poses; "
            "try a smaller delta or a larger `delta_tol`"
        )
    return pairs


def rpe(
    ref: PoseTrajectory,
    est: PoseTrajectory,
    relation: str = "trans_part",
    *,
    delta: float = 1,
    delta_unit: str = "f",
    all_pairs: bool = False,
    delta_tol: float = 0.1,
    pairs_from_reference: bool = False,
) -> PoseErrors:
    """RPE of associated (and aligned) trajectories of equal length."""
    _check_relation(relation, RPE_RELATIONS)
    if len(ref) != len(est):
        raise ValueError("rpe needs associated trajectories")
    pairs = rpe_pairs(ref if pairs_from_reference else est, delta, delta_unit, all_pairs=all_pairs, delta_tol=delta_tol)
    i, j = pairs[:, 0], pairs[:, 1]
    if relation in ("point_distance", "point_distance_error_ratio"):
        dq = np.linalg.norm(ref.position[j] - ref.position[i], axis=1)
        dp = np.linalg.norm(est.position[j] - est.position[i], axis=1)
        err = np.abs(dq - dp)
        if relation == "point_distance_error_ratio":  # as evo: pairs whose reference did not move left out
            moved = dq != 0
            pairs, err = pairs[moved], 100.0 * err[moved] / dq[moved]
            i, j = pairs[:, 0], pairs[:, 1]
    else:
        Q, P = homogeneous(ref), homogeneous(est)
        Q_rel = np.einsum("nij,njk->nik", se3_inverse(Q[i]), Q[j])
        P_rel = np.einsum("nij,njk->nik", se3_inverse(P[i]), P[j])
        E = np.einsum("nij,njk->nik", se3_inverse(Q_rel), P_rel)
        err = np.linalg.norm(E[:, :3, 3], axis=1) if relation == "trans_part" else _relation_errors(E, relation)
    return PoseErrors("rpe", relation, err, est.t_s[j], ref.distances()[j], pair_index=pairs)
