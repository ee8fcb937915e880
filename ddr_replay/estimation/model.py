"""robot_localization's motion model: transfer function F, its Jacobian J, process noise.

Readable numpy, for the reference engine (``engine_filterpy``); the fast engine writes the same
formulas out in a compiled loop, and the two are tested against each other.
"""

from __future__ import annotations

import numpy as np

from ddr_replay.estimation.state import (
    AX,
    AY,
    AZ,
    PITCH,
    ROLL,
    STATE_SIZE,
    VPITCH,
    VROLL,
    VX,
    VY,
    VYAW,
    VZ,
    YAW,
    X,
    Y,
    Z,
)


def transfer_and_jacobian(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """F (x' = F x) and J = dF/dx at the current (pre-control) state, ``dt`` in seconds."""
    roll, pitch, yaw = x[ROLL], x[PITCH], x[YAW]
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    cpi = 1.0 / cp
    tp = sp * cpi
    h = 0.5 * dt * dt
    F = np.eye(STATE_SIZE)
    R = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    F[X : Z + 1, VX : VZ + 1] = R * dt
    F[X : Z + 1, AX : AZ + 1] = R * h
    F[ROLL, VROLL] = dt
    F[ROLL, VPITCH] = sr * tp * dt
    F[ROLL, VYAW] = cr * tp * dt
    F[PITCH, VPITCH] = cr * dt
    F[PITCH, VYAW] = -sr * dt
    F[YAW, VPITCH] = sr * cpi * dt
    F[YAW, VYAW] = cr * cpi * dt
    F[VX, AX] = F[VY, AY] = F[VZ, AZ] = dt

    vx, vy, vz = x[VX], x[VY], x[VZ]
    vpitch, vyaw = x[VPITCH], x[VYAW]
    ax, ay, az = x[AX], x[AY], x[AZ]

    def d(a: float, b: float, c: float) -> float:
        dj: float = (a * vx + b * vy + c * vz) * dt + (a * ax + b * ay + c * az) * h  # x's entries: Any to mypy
        return dj

    J = F.copy()
    J[X, ROLL] = d(0.0, cy * sp * cr + sy * sr, -cy * sp * sr + sy * cr)
    J[X, PITCH] = d(-cy * sp, cy * cp * sr, cy * cp * cr)
    J[X, YAW] = d(-sy * cp, -sy * sp * sr - cy * cr, -sy * sp * cr + cy * sr)
    J[Y, ROLL] = d(0.0, sy * sp * cr - cy * sr, -sy * sp * sr - cy * cr)
    J[Y, PITCH] = d(-sy * sp, sy * cp * sr, sy * cp * cr)
    J[Y, YAW] = d(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr)
    J[Z, ROLL] = d(0.0, cp * cr, -cp * sr)
    J[Z, PITCH] = d(-cp, -sp * sr, -sp * cr)
    J[ROLL, ROLL] = 1.0 + (cr * tp * vpitch - sr * tp * vyaw) * dt
    J[ROLL, PITCH] = (cpi * cpi * sr * vpitch + cpi * cpi * cr * vyaw) * dt
    J[PITCH, ROLL] = (-sr * vpitch - cr * vyaw) * dt
    J[YAW, ROLL] = (cr * cpi * vpitch - sr * cpi * vyaw) * dt
    J[YAW, PITCH] = (sr * tp * cpi * vpitch + cr * tp * cpi * vyaw) * dt
    return F, J


def process_noise(Q: np.ndarray, x: np.ndarray, dynamic: bool) -> np.ndarray:
    """Q, or with dynamic_process_noise_covariance the pose block scaled by |twist|^2."""
    if not dynamic:
        return Q
    n2 = float(np.dot(x[VX : VYAW + 1], x[VX : VYAW + 1]))
    out = Q.copy()
    out[:6, :6] = n2 * Q[:6, :6]
    return out


def control_acceleration(v: float, u: float, acc_lim: float, acc_gain: float, dec_lim: float, dec_gain: float) -> float:
    """computeControlAcceleration: the acceleration that drives body velocity ``v`` toward ``u``."""
    e = u - v
    same_sign = abs(e) <= abs(u) + 0.01
    sp = u if same_sign else 0.0
    decel = abs(sp) < abs(v)
    lim, gain = (dec_lim, dec_gain) if decel else (acc_lim, acc_gain)
    return float(np.clip(gain * e, -lim, lim))
