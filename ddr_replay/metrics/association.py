"""Time association of two trajectories: which estimate pose is compared with which reference pose.

``nearest`` is evo's: the trajectory with fewer poses drives (on equal counts, the estimate), each of
its poses takes the nearest pose of the other within ``max_diff`` seconds, once; ``offset`` is added
to the estimate's stamps for the matching only. Ties between two equally near poses go to the
earlier one; an exact match to the later of two equal stamps goes to the later one (a binary search
from the right), as evo's does, so that the same pairs come out on duplicate stamps.

``interpolate``: the reference is interpolated (linear positions, slerp orientations) at each
estimate stamp that lies between two reference poses at most ``max_gap`` seconds apart; estimate
stamps in longer gaps are dropped and counted, never bridged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from ddr_replay import geometry
from ddr_replay.errors import UsageError
from ddr_replay.metrics.trajectory import PoseTrajectory

AssociationName = Literal["interpolate", "nearest"]
ASSOCIATIONS: tuple[AssociationName, ...] = get_args(AssociationName)


@dataclass(frozen=True)
class Association:
    ref: PoseTrajectory  # the associated reference poses, one per pair
    est: PoseTrajectory  # the associated estimate poses, in the same order
    method: str
    candidates: int  # poses of the driving trajectory that could have been paired
    dropped_in_gaps: int = 0  # interpolate: estimate stamps inside a reference gap longer than max_gap
    est_index: np.ndarray | None = None  # the estimate's row of each pair
    ref_index: np.ndarray | None = None  # nearest: the reference's row of each pair
    max_gap: float | None = None  # interpolate: the longest reference gap it bridged over

    @property
    def pairs(self) -> int:
        return len(self.ref)


def _time_range(traj: PoseTrajectory) -> str:
    if len(traj) == 0:
        return "no poses"
    return f"{traj.t_s.min():.6f} to {traj.t_s.max():.6f} s"


def matching_indices(short: np.ndarray, long: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    """(indices into ``short``, indices into ``long``) of each short stamp's nearest long stamp within
    ``max_diff``."""
    if short.size == 0 or long.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if np.any(np.diff(long) < 0):  # unsorted stamps: the nearest by exhaustive search, first on ties
        rows: list[int] = []
        nearest: list[int] = []
        for i, s in enumerate(short):
            d = np.abs(long - s)
            j = int(np.argmin(d))
            if d[j] <= max_diff:
                rows.append(i)
                nearest.append(j)
        return np.asarray(rows, np.int64), np.asarray(nearest, np.int64)
    inside = (short >= long[0] - max_diff) & (short <= long[-1] + max_diff)
    idx = np.minimum(np.searchsorted(long, short, side="right"), long.size - 1)
    diff_ub = long[idx] - short
    diff_lb = np.where(idx > 0, short - long[np.maximum(idx - 1, 0)], np.inf)
    take_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    keep = inside & (take_ub | take_lb)
    best = np.where(take_ub, idx, idx - 1)
    return np.flatnonzero(keep), best[keep].astype(np.int64)


def associate_nearest(
    ref: PoseTrajectory, est: PoseTrajectory, *, max_diff: float = 0.01, offset: float = 0.0
) -> Association:
    if not (np.isfinite(max_diff) and max_diff >= 0):
        raise UsageError(f"`t_max_diff` {max_diff}: give a finite number of seconds >= 0")
    if not np.isfinite(offset):
        raise UsageError(f"`t_offset` {offset}: give a finite number of seconds")
    est_longer = len(est) > len(ref)
    if est_longer:
        i_ref, i_est = matching_indices(ref.t_s, est.t_s + offset, max_diff)
    else:
        i_est, i_ref = matching_indices(est.t_s, ref.t_s - offset, max_diff)
    if i_ref.size == 0:
        raise UsageError(
            f"no poses of {est.name} ({_time_range(est)}) within {max_diff:g} s of {ref.name} "
            f"({_time_range(ref)}) with time offset {offset:g} s; check `t_max_diff`, `t_offset` and `time`"
        )
    return Association(
        ref.select(i_ref), est.select(i_est), "nearest", min(len(ref), len(est)), est_index=i_est, ref_index=i_ref
    )


def associate_interpolated(
    ref: PoseTrajectory, est: PoseTrajectory, *, max_gap: float, offset: float = 0.0
) -> Association:
    """The reference interpolated at the estimate's stamps (plus ``offset``), never across a gap
    longer than ``max_gap`` seconds."""
    if not (np.isfinite(max_gap) and max_gap > 0):
        raise UsageError(f"`max_gap` {max_gap}: give a finite number of seconds > 0")
    order = np.argsort(ref.t_s, kind="stable")
    tr = ref.t_s[order]
    t = est.t_s + offset
    inside = (t >= tr[0]) & (t <= tr[-1]) if tr.size else np.zeros(t.shape, bool)
    j = np.clip(np.searchsorted(tr, t, side="right") - 1, 0, max(tr.size - 2, 0))
    if tr.size >= 2:
        span = tr[j + 1] - tr[j]
        exact = t == tr[j]
        bridged = inside & ~exact & (span > max_gap)
    else:
        span = np.zeros(t.shape)
        bridged = np.zeros(t.shape, bool)
        inside &= tr.size == 1
    rows = np.flatnonzero(inside & ~bridged)
    if rows.size == 0:
        raise UsageError(
            f"no stamps of {est.name} ({_time_range(est)}) inside {ref.name} ({_time_range(ref)}) "
            f"without a gap over {max_gap:g} s; check `max_gap`, `t_offset` and `time`"
        )
    if tr.size == 1:
        pos, quat = (
            np.repeat(ref.position[order], rows.size, axis=0),
            np.repeat(ref.orientation[order], rows.size, axis=0),
        )
    else:
        k = j[rows]
        s = np.where(span[rows] > 0, (t[rows] - tr[k]) / np.where(span[rows] > 0, span[rows], 1.0), 0.0)
        p, q = ref.position[order], ref.orientation[order]
        pos = p[k] + s[:, None] * (p[k + 1] - p[k])
        quat = geometry.slerp(q[k], q[k + 1], s)
    ref_at = PoseTrajectory(ref.name, est.t_s[rows], pos, quat)
    return Association(
        ref_at, est.select(rows), "interpolate", int(inside.sum()), int(bridged.sum()), est_index=rows, max_gap=max_gap
    )


def default_max_gap(ref: PoseTrajectory, est: PoseTrajectory, periods: float = 3.0) -> float:
    """A few median sample periods of the sparser trajectory: what interpolation may bridge by default."""

    def period(traj: PoseTrajectory) -> float:
        d = np.diff(np.sort(traj.t_s))
        d = d[d > 0]
        return float(np.median(d)) if d.size else np.inf

    p = max(period(ref), period(est))
    return periods * p if np.isfinite(p) else 1.0
