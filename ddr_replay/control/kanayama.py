"""Kanayama's pose controller (paper section 4): pose error in the robot frame -> velocity command."""

from __future__ import annotations

import numpy as np


def wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def pose_error(x: float, y: float, theta: float, x_r: float, y_r: float, theta_r: float) -> tuple[float, float, float]:
    """[e_x, e_y] = Rot(theta)^T [x_r - x, y_r - y], e_theta = wrap(theta_r - theta)."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = x_r - x, y_r - y
    return float(c * dx + s * dy), float(-s * dx + c * dy), wrap(theta_r - theta)


def velocity_command(e_x: float, e_y: float, e_theta: float, v_d: float, omega_d: float,
                     k1: float, k2: float, k3: float) -> tuple[float, float]:
    """v_c = [v_d cos(e_theta) + k1 e_x, omega_d + k2 v_d e_y + k3 v_d sin(e_theta)]."""
    return (v_d * np.cos(e_theta) + k1 * e_x, omega_d + k2 * v_d * e_y + k3 * v_d * np.sin(e_theta))
