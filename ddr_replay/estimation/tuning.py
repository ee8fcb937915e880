"""What ``ddr-replay tune`` measures of one EKF configuration on one log: the objectives (the
prepared logs that make a trial cheap are ``pipeline.trials``'s).

Objectives (lower is better):

- ``ape``: the fused estimate's APE translation RMSE against ground truth, taken as ``ddr-replay run``
  takes it (``pipeline.measuring.estimation_of``: interpolated ground truth, no alignment);
- ``rpe``: the fused estimate's RPE translation RMSE over 1 m of path (consecutive pairs), by the
  code of ``ddr-replay rpe``;
- ``nis``: the filter's consistency with its own innovations, without ground truth: for each input part
  (a sensor's pose, twist or acceleration), over the measurements it fused (rejected ones and the
  initialising one left out), |mean of log NIS - E[log chi2_k]| (k each measurement's degrees of
  freedom; E[log chi2_k] = digamma(k/2) + log 2), the parts weighted by their measurement counts;
  0 when every part's innovations are, in the geometric mean, as large as the filter says. The log
  of the NIS, not the NIS: the sample logs' visual odometry has a few huge innovations (its mean NIS
  is several hundred times its median), which made the mean NIS chase them by inflating that sensor's covariance
  until it was ignored (benchmarks/tune_quality.py);
- ``nll``: the mean negative log-likelihood of the innovations, 0.5 (NIS + log det S + k log 2 pi)
  per judged measurement (k its measured states).

The two_d_mode pseudo-measurements (z, roll, pitch and their rates held at 0) are left out of the
degrees of freedom of ``nis``: they are the filter's constraint, not a sensor's data.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ddr_replay.estimation.codes import JUDGED

if TYPE_CHECKING:
    from ddr_replay.estimation.replay import EkfRun

OBJECTIVES = ("ape", "rpe", "nis", "nll")
NEEDS_TRUTH = ("ape", "rpe")
_LOG_2PI = math.log(2 * math.pi)


def innovation_consistency(run: EkfRun) -> float:
    """The ``nis`` objective: per input part, |mean log NIS - E[log chi2_k]| over its fused
    measurements, weighted by their counts (see the module)."""
    from scipy.special import digamma

    from ddr_replay.estimation.codes import Status
    from ddr_replay.estimation.state import TWO_D_INDICES

    m, r = run.measurements, run.result
    dof = m.mask.sum(axis=1).astype(float)
    if m.two_d.any():
        dof = dof - (m.mask[:, list(TWO_D_INDICES)] & m.two_d[:, None]).sum(axis=1)
    fused = (r.status == Status.USED) & np.isfinite(r.nis) & (dof > 0)
    key = m.sensor * 3 + m.part
    terms, weights = [], []
    for part in np.unique(key[fused]):
        rows = fused & (key == part)
        gap = np.log(np.maximum(r.nis[rows], 1e-300)) - (digamma(dof[rows] / 2) + math.log(2))
        terms.append(abs(float(np.mean(gap))))
        weights.append(int(rows.sum()))
    return float(np.average(terms, weights=weights)) if terms else math.inf


def innovation_nll(run: EkfRun) -> float:
    """Mean negative log-likelihood of the judged innovations under the filter's S."""
    m, r = run.measurements, run.result
    rows = np.isin(r.status, JUDGED) & np.isfinite(r.nis) & np.isfinite(r.logdet_s)
    if not rows.any():
        return math.inf
    k = (m.mask[rows] & np.isfinite(r.innovation[rows])).sum(axis=1)
    return float(np.mean(0.5 * (r.nis[rows] + r.logdet_s[rows] + k * _LOG_2PI)))
