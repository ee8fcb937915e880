"""Kanayama's pose controller (docs/method.md section 4): pose error in the robot frame -> velocity
command."""

from __future__ import annotations

import numpy as np

from ddr_replay.geometry import wrap_angle

# Each function takes scalars (one tick) or arrays (every tick at once), with the same arithmetic.
Value = np.ndarray | float


def pose_error(x: Value, y: Value, theta: Value, x_r: Value, y_r: Value, theta_r: Value) -> tuple[Value, Value, Value]:
    """[e_x, e_y] = Rot(theta)^T [x_r - x, y_r - y], e_theta = wrap(theta_r - theta)."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = x_r - x, y_r - y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta_r - theta)


def velocity_command(
    e_x: Value, e_y: Value, e_theta: Value, v_d: Value, omega_d: Value, k1: float, k2: float, k3: float
) -> tuple[Value, Value]:
    """v_c = [v_d cos(e_theta) + k1 e_x, omega_d + k2 v_d e_y + k3 v_d sin(e_theta)]."""
    return (v_d * np.cos(e_theta) + k1 * e_x, omega_d + k2 * v_d * e_y + k3 * v_d * np.sin(e_theta))
