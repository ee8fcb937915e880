"""The reference engine: filterpy's ExtendedKalmanFilter driven with robot_localization's semantics.

filterpy's ``predict`` is linear (``x = F x``, ``P = F P F^T + Q``), so each step hands it the transfer
function for the state, the Jacobian as ``F`` for the covariance and ``dt * Q`` as ``Q``. Its
``update`` is the Joseph form with a residual that wraps angles. Everything robot_localization does
around them (initialisation, gating, clamps, ordering) is written out here, one event at a time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ddr_replay.estimation.codes import EVENT_PREDICT, STATUS_EMPTY, STATUS_INITIALIZED, STATUS_REJECTED, STATUS_USED
from ddr_replay.estimation.engine_common import EngineResult, ProcessInputs, state_adjusted_measurement
from ddr_replay.estimation.measurement import Measurements, full_covariance
from ddr_replay.estimation.model import control_acceleration, process_noise, transfer_and_jacobian
from ddr_replay.estimation.schedule import Schedule
from ddr_replay.estimation.state import ANGLES, AX, MIN_VARIANCE, STATE_SIZE, VROLL, normalize_angle

if TYPE_CHECKING:
    from filterpy.kalman import ExtendedKalmanFilter  # Any: filterpy has no type information


def _wrap_state(x: np.ndarray) -> None:
    for i in ANGLES:
        x[i, 0] = normalize_angle(x[i, 0])


def run(meas: Measurements, schedule: Schedule, inputs: ProcessInputs) -> EngineResult:
    from filterpy.kalman import ExtendedKalmanFilter

    class RlEkf(ExtendedKalmanFilter):  # type: ignore[misc]  # filterpy has no type information: its classes are Any
        transfer = np.eye(STATE_SIZE)
        x: np.ndarray  # (15, 1), set by ExtendedKalmanFilter.__init__

        def predict_x(self, u: object = 0) -> None:  # robot_localization's nonlinear transfer
            self.x = self.transfer @ self.x

    ekf = RlEkf(dim_x=STATE_SIZE, dim_z=1)
    ekf.x = inputs.x0.reshape(-1, 1).copy()
    ekf.P = inputs.P0.copy()
    result = EngineResult.allocate(len(schedule), len(meas), int(schedule.output.sum()))
    initialized, last = inputs.initialized, inputs.last_t_ns
    out_row = 0
    for e in range(len(schedule)):
        t = int(schedule.t_ns[e])
        if schedule.kind[e] == EVENT_PREDICT:
            if initialized and t > last:
                _predict(ekf, (t - last) * 1e-9, inputs, e)
                last = t
        else:
            j = int(schedule.index[e])
            z, mask = state_adjusted_measurement(meas, j, ekf.x[:, 0], inputs.gravity)
            R = full_covariance(meas.block[j], int(meas.part[j]), bool(meas.two_d[j]))
            if not initialized:
                ekf.x[mask, 0] = z[mask]
                ekf.P[np.ix_(mask, mask)] = R[np.ix_(mask, mask)]
                initialized, last = True, t
                result.status[j] = STATUS_INITIALIZED
            else:
                delta = t - last
                if delta > 0:
                    _predict(ekf, delta * 1e-9, inputs, e)
                _correct(ekf, z, mask, R, float(meas.threshold2[j]), result, j)
                if delta >= 0:
                    last = t
        result.t_ns[e] = last if initialized else t
        if initialized:
            result.x[e] = ekf.x[:, 0]
            result.p_diag[e] = np.diag(ekf.P)
        if schedule.output[e]:
            result.output_event[out_row] = e
            result.pose_cov[out_row] = ekf.P[0:6, 0:6]
            result.twist_cov[out_row] = ekf.P[6:12, 6:12]
            out_row += 1
    result.final_x, result.final_P = ekf.x[:, 0].copy(), ekf.P.copy()
    result.initialized, result.last_t_ns = initialized, last
    return result


def _predict(ekf: ExtendedKalmanFilter, dt: float, inputs: ProcessInputs, e: int) -> None:
    x = ekf.x[:, 0]
    c = inputs.control
    u_acc: np.ndarray | None = None
    if c is not None:
        u = c.command[e]
        u_acc = np.zeros(6)
        for i in range(6):
            if c.config[i]:
                u_acc[i] = control_acceleration(
                    x[6 + i], u[i], c.acc_lim[i], c.acc_gain[i], c.dec_lim[i], c.dec_gain[i]
                )
    F, J = transfer_and_jacobian(x, dt)
    Q = process_noise(inputs.Q, x, inputs.dynamic_q)
    if c is not None and u_acc is not None:  # u_acc is set exactly when there is a control input
        for i in range(3):
            if c.config[3 + i]:
                ekf.x[VROLL + i, 0] += u_acc[3 + i] * dt
            if c.config[i]:
                ekf.x[AX + i, 0] = u_acc[i]
    ekf.transfer = F
    ekf.F = J
    ekf.Q = dt * Q
    ekf.predict()
    _wrap_state(ekf.x)


def _correct(
    ekf: ExtendedKalmanFilter,
    z: np.ndarray,
    mask: np.ndarray,
    R: np.ndarray,
    threshold2: float,
    result: EngineResult,
    j: int,
) -> None:
    idx = np.flatnonzero(mask & np.isfinite(z))
    if idx.size == 0:
        result.status[j] = STATUS_EMPTY
        return
    m = idx.size
    H = np.zeros((m, STATE_SIZE))
    H[np.arange(m), idx] = 1.0
    R_s = R[np.ix_(idx, idx)].copy()
    d = np.abs(np.diag(R_s))
    np.fill_diagonal(R_s, np.maximum(d, MIN_VARIANCE))
    z_s = z[idx].reshape(-1, 1)
    angle_rows = [k for k, i in enumerate(idx) if i in ANGLES]

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        y: np.ndarray = a - b
        for k in angle_rows:
            y[k, 0] = normalize_angle(y[k, 0])
        return y

    y = residual(z_s, H @ ekf.x)
    S = H @ ekf.P @ H.T + R_s
    d2 = float(y[:, 0] @ np.linalg.inv(S) @ y[:, 0])
    result.nis[j] = d2
    result.logdet_s[j] = float(np.linalg.slogdet(S)[1])
    result.innovation[j, idx] = y[:, 0]
    if d2 >= threshold2:
        result.status[j] = STATUS_REJECTED
        return
    ekf.update(z_s, HJacobian=lambda _x: H, Hx=lambda x: H @ x, R=R_s, residual=residual)
    _wrap_state(ekf.x)
    result.status[j] = STATUS_USED
