"""What the two engines share: their inputs and results, and the state-dependent measurement terms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay.estimation.measurement import Measurements
from ddr_replay.estimation.state import AX, PITCH, ROLL, TWO_D_INDICES, VX, YAW, rotation_rpy


@dataclass
class ControlInputs:
    """use_control, per schedule event: the command in force (zeros when timed out)."""

    command: np.ndarray  # (e, 6)
    config: np.ndarray  # (6,) bool
    acc_lim: np.ndarray
    acc_gain: np.ndarray
    dec_lim: np.ndarray
    dec_gain: np.ndarray


@dataclass
class ProcessInputs:
    x0: np.ndarray  # (15,)
    P0: np.ndarray  # (15, 15)
    Q: np.ndarray  # (15, 15)
    dynamic_q: bool
    gravity: float
    control: ControlInputs | None = None
    initialized: bool = False
    last_t_ns: int = 0


@dataclass
class EngineResult:
    t_ns: np.ndarray  # (e,) last measurement time after each event
    x: np.ndarray  # (e, 15), NaN before initialisation
    p_diag: np.ndarray  # (e, 15)
    output_event: np.ndarray  # (k,) events after which the node publishes
    pose_cov: np.ndarray  # (k, 6, 6)
    twist_cov: np.ndarray  # (k, 6, 6)
    status: (
        np.ndarray
    )  # (m,) per measurement: a codes.Status (0 not fused, 1 used, 2 rejected, 3 initialised, 4 nothing finite)
    nis: np.ndarray  # (m,) y^T S^-1 y, NaN where not computed
    innovation: np.ndarray  # (m, 15) y, NaN where not measured
    logdet_s: np.ndarray  # (m,) log det S of the innovation covariance, NaN where not computed (for the NLL)
    final_x: np.ndarray | None = None
    final_P: np.ndarray | None = None
    initialized: bool = False
    last_t_ns: int = 0

    @staticmethod
    def allocate(events: int, measurements: int, outputs: int) -> EngineResult:
        return EngineResult(
            t_ns=np.zeros(events, np.int64),
            x=np.full((events, 15), np.nan),
            p_diag=np.full((events, 15), np.nan),
            output_event=np.zeros(outputs, np.int64),
            pose_cov=np.zeros((outputs, 6, 6)),
            twist_cov=np.zeros((outputs, 6, 6)),
            status=np.zeros(measurements, np.int64),
            nis=np.full(measurements, np.nan),
            innovation=np.full((measurements, 15), np.nan),
            logdet_s=np.full(measurements, np.nan),
        )


def state_adjusted_measurement(
    meas: Measurements, j: int, x: np.ndarray, gravity: float
) -> tuple[np.ndarray, np.ndarray]:
    """z and mask of row ``j`` with the terms that need the filter's state (taken before predicting):
    the lever arm of a twist (v += lever x w) and gravity for an IMU without orientation."""
    z = meas.z[j].copy()
    mask = meas.mask[j]
    two_d = bool(meas.two_d[j])  # forceTwoD came last in the node: its zeros stay
    lever = meas.lever[j]
    if lever.any():
        lin = np.cross(lever, x[9:12])
        for k in range(3):
            if not (two_d and VX + k in TWO_D_INDICES):
                z[VX + k] += lin[k]
    if meas.gravity_from_state[j]:
        R = rotation_rpy(x[ROLL], x[PITCH], x[YAW])
        g_body = R.T @ np.array([0.0, 0.0, gravity])
        for k in range(3):
            if not (two_d and AX + k in TWO_D_INDICES):
                z[AX + k] -= g_body[k]
    return z, mask
