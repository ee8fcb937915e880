"""The 15-state vector of robot_localization and the angle conventions it uses.

Pose (x, y, z, roll, pitch, yaw) is in the world frame; velocities, angular velocities and linear
accelerations are in the body frame. There is no angular-acceleration and no bias state.
"""

from __future__ import annotations

import numpy as np

from ddr_replay.records import STATE_NAMES  # noqa: F401 - re-exported beside the indices

X, Y, Z, ROLL, PITCH, YAW, VX, VY, VZ, VROLL, VPITCH, VYAW, AX, AY, AZ = range(15)
STATE_SIZE = 15
ANGLES = (ROLL, PITCH, YAW)
# What two_d_mode "measures" as zero in every measurement (forceTwoD), with variance 1e-6.
TWO_D_INDICES = (Z, ROLL, PITCH, VZ, VROLL, VPITCH, AZ)
TWO_D_VARIANCE = 1e-6
MIN_VARIANCE = 1e-9  # correct() clamps diagonal measurement variances to at least this


def normalize_angle(a: np.ndarray | float) -> np.ndarray | float:
    """angles::normalize_angle: C fmod (sign of the dividend), result in (-pi, pi]."""
    r = np.fmod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi)
    out = np.where(r <= 0.0, r + np.pi, r - np.pi)
    return float(out) if np.ndim(out) == 0 else out


def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), body -> world (tf2 setRPY)."""
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sy, cy = np.sin(yaw), np.cos(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def rotation_rpy_many(rpy: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw -> (n, 3, 3) rotations."""
    r, p, y = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    sr, cr, sp, cp, sy, cy = np.sin(r), np.cos(r), np.sin(p), np.cos(p), np.sin(y), np.cos(y)
    out = np.empty((rpy.shape[0], 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = -sp, cp * sr, cp * cr
    return out


def rpy_from_matrix(m: np.ndarray) -> np.ndarray:
    """tf2 Matrix3x3::getRPY (solution 1) of (n, 3, 3) rotations -> (n, 3) roll, pitch, yaw."""
    m = np.asarray(m, dtype=float)
    r31 = m[:, 2, 0]
    out = np.empty((m.shape[0], 3))
    singular = np.abs(r31) >= 1.0
    ok = ~singular
    pitch = -np.arcsin(np.clip(r31[ok], -1.0, 1.0))
    cp = np.cos(pitch)
    out[ok, 1] = pitch
    out[ok, 0] = np.arctan2(m[ok, 2, 1] / cp, m[ok, 2, 2] / cp)
    out[ok, 2] = np.arctan2(m[ok, 1, 0] / cp, m[ok, 0, 0] / cp)
    if np.any(singular):
        s = singular
        neg = r31[s] < 0
        out[s, 2] = 0.0
        out[s, 1] = np.where(neg, np.pi / 2, -np.pi / 2)
        out[s, 0] = np.where(neg, np.arctan2(m[s, 0, 1], m[s, 0, 2]), np.arctan2(-m[s, 0, 1], -m[s, 0, 2]))
    return out


def matrix_from_quaternion(q: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (x, y, z, w) -> (n, 3, 3) rotations."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((q.shape[0], 3, 3))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 0, 1] = 2 * (x * y - z * w)
    out[:, 0, 2] = 2 * (x * z + y * w)
    out[:, 1, 0] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 1, 2] = 2 * (y * z - x * w)
    out[:, 2, 0] = 2 * (x * z - y * w)
    out[:, 2, 1] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def clean_quaternions(q: np.ndarray) -> np.ndarray:
    """As preparePose: an all-zero quaternion becomes identity; |len - 1| > 0.01 is normalized."""
    q = np.array(q, dtype=float, copy=True)
    norm = np.linalg.norm(q, axis=1)
    zero = norm == 0.0
    q[zero] = (0.0, 0.0, 0.0, 1.0)
    off = ~zero & (np.abs(norm - 1.0) > 0.01)
    q[off] /= norm[off, None]
    return q
