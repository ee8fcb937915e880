"""Tracking errors against the reference (docs/method.md section 9, Table I).

E_x, E_y: ``x_r - x``, ``y_r - y`` (world frame); E_theta: ``wrap_angle(theta_r - theta)``; E_v, E_omega:
the inner-loop velocity error ``v~ = v - v_c`` (or, as an option, ``v - v_d`` against the
feed-forward). Also along-track and cross-track errors (the position error in the reference's own
frame: along its direction of travel and to its left) and the heading error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddr_replay.geometry import wrap_angle
from ddr_replay.metrics.windows import Window

ROWS = ("E_x", "E_y", "E_theta", "E_v", "E_omega")


@dataclass(frozen=True)
class Stats:
    rmse: float
    mean: float
    max: float  # largest magnitude
    std: float
    n: int

    @staticmethod
    def of(e: np.ndarray) -> Stats:
        e = np.asarray(e, float)
        e = e[np.isfinite(e)]
        if e.size == 0:
            return Stats(float("nan"), float("nan"), float("nan"), float("nan"), 0)
        return Stats(
            float(np.sqrt(np.mean(e * e))), float(np.mean(e)), float(np.max(np.abs(e))), float(np.std(e)), int(e.size)
        )

    def to_json(self) -> dict:
        return {"rmse": self.rmse, "mean": self.mean, "max": self.max, "std": self.std, "n": self.n}


def tracking_errors(state: np.ndarray, reference: np.ndarray, velocity_error: np.ndarray) -> dict[str, np.ndarray]:
    """Per-sample errors. ``state``: (n, 3) x, y, theta; ``reference``: (n, 3) x_r, y_r, theta_r;
    ``velocity_error``: (n, 2) v and omega errors."""
    dx = reference[:, 0] - state[:, 0]
    dy = reference[:, 1] - state[:, 1]
    c, s = np.cos(reference[:, 2]), np.sin(reference[:, 2])
    return {
        "E_x": dx,
        "E_y": dy,
        "E_theta": wrap_angle(reference[:, 2] - state[:, 2]),
        "E_v": velocity_error[:, 0],
        "E_omega": velocity_error[:, 1],
        "along_track": c * dx + s * dy,  # > 0: the robot is behind the reference
        "cross_track": -s * dx + c * dy,  # > 0: the robot is right of the reference path
        "heading": wrap_angle(reference[:, 2] - state[:, 2]),
    }


def tracking_metrics(
    t_s: np.ndarray, state: np.ndarray, reference: np.ndarray, velocity_error: np.ndarray, window: Window
) -> dict[str, Stats]:
    """Stats of every error over ``window``."""
    m = window.mask(np.asarray(t_s, float))
    errors = tracking_errors(state, reference, velocity_error)
    return {name: Stats.of(e[m]) for name, e in errors.items()}
