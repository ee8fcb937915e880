"""What ``ddr-replay tune`` measures of one EKF configuration on one log: the objectives (the
prepared logs that make a trial cheap are ``pipeline.trials``'s).

Objectives (lower is better):

- ``ape``: the fused estimate's APE translation RMSE against ground truth, taken as ``ddr-replay run``
  takes it (``pipeline.measuring.estimation_of``: interpolated ground truth, no alignment);
- ``rpe``: the fused estimate's RPE translation RMSE over 1 m of path (consecutive pairs), by the
  code of ``ddr-replay rpe``;
- ``nis``: the filter's consistency with its own innovations, without ground truth: for each input part
  (a sensor's pose, twist or acceleration), |log(mean NIS / mean degrees of freedom)|, averaged over
  the parts (each part counts once, whatever its rate); 0 when every part's innovations are as large
  as the filter says they should be;
- ``nll``: the mean negative log-likelihood of the innovations, 0.5 (NIS + log det S + k log 2 pi)
  per judged measurement (k its measured states).

The two_d_mode pseudo-measurements (z, roll, pitch and their rates held at 0) are left out of the
degrees of freedom of ``nis``: they are the filter's constraint, not a sensor's data.
"""

from __future__ import annotations

import math

import numpy as np

OBJECTIVES = ("ape", "rpe", "nis", "nll")
NEEDS_TRUTH = ("ape", "rpe")
_LOG_2PI = math.log(2 * math.pi)


def innovation_consistency(run) -> float:
    """Mean over the input parts of |log(mean NIS / mean degrees of freedom)| (see the module)."""
    from ddr_replay.estimation.state import TWO_D_INDICES

    m, r = run.measurements, run.result
    judged = (r.status == 1) | (r.status == 2)
    dof = m.mask.sum(axis=1).astype(float)
    if m.two_d.any():
        dof = dof - (m.mask[:, list(TWO_D_INDICES)] & m.two_d[:, None]).sum(axis=1)
    terms = []
    for key in np.unique(m.sensor[judged] * 3 + m.part[judged]):
        rows = judged & (m.sensor * 3 + m.part == key) & np.isfinite(r.nis) & (dof > 0)
        if rows.any():
            ratio = float(np.mean(r.nis[rows])) / float(np.mean(dof[rows]))
            terms.append(abs(math.log(max(ratio, 1e-300))))
    return float(np.mean(terms)) if terms else math.inf


def innovation_nll(run) -> float:
    """Mean negative log-likelihood of the judged innovations under the filter's S."""
    m, r = run.measurements, run.result
    rows = ((r.status == 1) | (r.status == 2)) & np.isfinite(r.nis) & np.isfinite(r.logdet_s)
    if not rows.any():
        return math.inf
    k = (m.mask[rows] & np.isfinite(r.innovation[rows])).sum(axis=1)
    return float(np.mean(0.5 * (r.nis[rows] + r.logdet_s[rows] + k * _LOG_2PI)))
