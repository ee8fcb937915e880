"""One APE or RPE evaluation from two trajectories, in evo's order of steps:

1. ``t_start`` / ``t_end`` restrict the reference (stamps in its own seconds);
2. association (``nearest`` within ``t_max_diff``, or ``interpolate`` within ``max_gap``), with
   ``t_offset`` added to the estimate's stamps for the matching;
3. alignment of the estimate (SE(3) / Sim(3) Umeyama, scale only, or origin);
4. projection of both onto a plane, where asked (after alignment, as evo does);
5. the errors and their statistics.

Nothing is flattened unless asked: the data are compared in 3-D, and the result says whether they
were planar anyway.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ddr_replay.errors import UsageError
from ddr_replay.metrics.alignment import Alignment, align
from ddr_replay.metrics.association import (
    Association,
    AssociationName,
    associate_interpolated,
    associate_nearest,
    default_max_gap,
)
from ddr_replay.metrics.pose_error import PoseErrors, ape, rpe
from ddr_replay.metrics.trajectory import PoseTrajectory

PLANAR_Z_SPAN_M = 1e-3  # both trajectories within 1 mm of one height: planar data


@dataclass(frozen=True)
class Settings:
    pose_relation: str = "trans_part"
    align: bool = False  # -a: SE(3) Umeyama
    correct_scale: bool = False  # -s: Sim(3) with -a, scale only without
    align_origin: bool = False
    n_to_align: int = -1
    t_max_diff: float = 0.01
    t_offset: float = 0.0
    t_start: float | None = None
    t_end: float | None = None
    project_to_plane: str | None = None
    association: AssociationName = "nearest"
    max_gap: float | None = None  # interpolate: default a few periods of the sparser trajectory
    # RPE only
    delta: float = 1.0
    delta_unit: str = "f"
    all_pairs: bool = False
    delta_tol: float = 0.1
    pairs_from_reference: bool = False

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Evaluation:
    errors: PoseErrors
    association: Association
    alignment: Alignment
    ref: PoseTrajectory  # associated, projected where asked
    est: PoseTrajectory  # associated, aligned, projected where asked
    settings: Settings
    dimension: str  # "3-D", "3-D (the data are planar)" or "projected to the xy plane"

    def to_json(self) -> dict:
        s = self.errors.stats
        return {
            "metric": self.errors.metric,
            "pose_relation": self.errors.relation,
            "unit": self.errors.unit,
            **s.to_json(),
            "pairs": int(self.errors.errors.size),
            "associated_poses": self.association.pairs,
            "association": {
                "method": self.association.method,
                "candidates": self.association.candidates,
                "pairs": self.association.pairs,
                "dropped_in_gaps": self.association.dropped_in_gaps,
            },
            "alignment": self.alignment.to_json(),
            "dimension": self.dimension,
            "settings": self.settings.to_json(),
        }


def _restrict(ref: PoseTrajectory, t_start: float | None, t_end: float | None) -> PoseTrajectory:
    if t_start is None and t_end is None:
        return ref
    for name, v in (("`t_start`", t_start), ("`t_end`", t_end)):
        if v is not None and not np.isfinite(v):
            raise UsageError(f"{name} {v}: give a finite stamp in seconds")
    lo = ref.t_s[0] if t_start is None else t_start
    hi = ref.t_s[-1] if t_end is None else t_end
    if lo > hi:
        raise UsageError(f"`t_start` {lo} is after `t_end` {hi}")
    keep = (ref.t_s >= lo) & (ref.t_s <= hi)
    if not keep.any():
        raise UsageError(
            f"no pose of {ref.name} between `t_start` {lo} and `t_end` {hi} "
            f"(its stamps run from {ref.t_s.min():.6f} to {ref.t_s.max():.6f} s)"
        )
    return ref.select(np.flatnonzero(keep))


def prepare(
    ref: PoseTrajectory, est: PoseTrajectory, settings: Settings
) -> tuple[Association, Alignment, PoseTrajectory, PoseTrajectory, str]:
    """Steps 1-4: (association, alignment, reference, estimate, dimension)."""
    for traj in (ref, est):
        if len(traj) == 0:
            raise UsageError(f"{traj.name} has no finite poses")
    ref = _restrict(ref, settings.t_start, settings.t_end)
    if settings.association == "nearest":
        assoc = associate_nearest(ref, est, max_diff=settings.t_max_diff, offset=settings.t_offset)
    elif settings.association == "interpolate":
        gap = settings.max_gap if settings.max_gap is not None else default_max_gap(ref, est)
        assoc = associate_interpolated(ref, est, max_gap=gap, offset=settings.t_offset)
    else:
        raise UsageError(f"`association` {settings.association!r}: choose nearest or interpolate")
    est_aligned, alignment = align(
        assoc.ref,
        assoc.est,
        se3=settings.align,
        correct_scale=settings.correct_scale,
        origin=settings.align_origin,
        n_to_align=settings.n_to_align,
    )
    ref_p = assoc.ref
    if settings.project_to_plane:
        ref_p, est_aligned = (
            ref_p.projected(settings.project_to_plane),
            est_aligned.projected(settings.project_to_plane),
        )
        dimension = f"projected to the {settings.project_to_plane} plane"
    elif max(ref_p.z_span(), est_aligned.z_span()) <= PLANAR_Z_SPAN_M:
        dimension = "3-D (the data are planar)"
    else:
        dimension = "3-D"
    return assoc, alignment, ref_p, est_aligned, dimension


def evaluate_ape(ref: PoseTrajectory, est: PoseTrajectory, settings: Settings = Settings()) -> Evaluation:
    assoc, alignment, r, e, dim = prepare(ref, est, settings)
    return Evaluation(ape(r, e, settings.pose_relation), assoc, alignment, r, e, settings, dim)


def evaluate_rpe(ref: PoseTrajectory, est: PoseTrajectory, settings: Settings = Settings()) -> Evaluation:
    assoc, alignment, r, e, dim = prepare(ref, est, settings)
    errors = rpe(
        r,
        e,
        settings.pose_relation,
        delta=settings.delta,
        delta_unit=settings.delta_unit,
        all_pairs=settings.all_pairs,
        delta_tol=settings.delta_tol,
        pairs_from_reference=settings.pairs_from_reference,
    )
    return Evaluation(errors, assoc, alignment, r, e, settings, dim)
