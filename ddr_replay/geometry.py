"""Quaternion helpers on arrays. Quaternions are ``(..., 4)`` in ROS order ``(x, y, z, w)``."""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angles (rad, a scalar or an array) into [-pi, pi): ``(a + pi) mod 2 pi - pi``, the modulo taking
    the divisor's sign. The one wrap of the controller, the metrics and scan odometry; the EKF replay
    keeps robot_localization's own ``angles::normalize_angle`` (C fmod, into (-pi, pi]),
    ``estimation.state.normalize_angle``, as the node does."""
    return (np.asarray(a, float) + np.pi) % (2 * np.pi) - np.pi


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def yaw(q: np.ndarray) -> np.ndarray:
    """Yaw (rad, about z) of quaternions, the ZYX convention of tf2's getRPY. Written so that a
    quaternion's norm cancels (a logged quaternion is rarely exactly unit); NaN for a zero quaternion,
    which is no rotation at all (an unset orientation), not yaw 0."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    ww_xx, yy_zz = w * w + x * x, y * y + z * z
    out = np.arctan2(2.0 * (w * z + x * y), ww_xx - yy_zz)
    return np.where(ww_xx + yy_zz > 1e-24, out, np.nan)[()]  # [()]: a scalar for one


def from_rpy(roll: float | np.ndarray, pitch: float | np.ndarray, yaw_: float | np.ndarray) -> np.ndarray:
    """Quaternion of fixed-axis roll, pitch, yaw (tf2's setRPY, static_transform_publisher)."""
    cr, sr = np.cos(np.multiply(roll, 0.5)), np.sin(np.multiply(roll, 0.5))
    cp, sp = np.cos(np.multiply(pitch, 0.5)), np.sin(np.multiply(pitch, 0.5))
    cy, sy = np.cos(np.multiply(yaw_, 0.5)), np.sin(np.multiply(yaw_, 0.5))
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation from ``q0`` (s = 0) to ``q1`` (s = 1), along the shorter arc."""
    q0 = normalize(q0)
    q1 = normalize(q1)
    s = np.asarray(s, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-9
    safe = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    w1 = np.where(near, s, np.sin(s * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)
