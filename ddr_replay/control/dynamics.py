"""The reduced DDR dynamics of the paper (docs/method.md section 2): ``M v' + C v + tau_d = B tau``.

``v = [v_x, omega]``; ``tau = [tau_right, tau_left]``. ``L`` is used exactly as the paper's parameter
tables give it (it calls L the wheel separation).
"""

from __future__ import annotations

import numpy as np


def mass_matrix(m: float, I_z: float, d: float) -> np.ndarray:
    return np.array([[m, 0.0], [0.0, I_z + m * d * d]])


def coriolis_matrix(m: float, d: float, omega: float) -> np.ndarray:
    """As printed in the paper; zero for d = 0."""
    return np.array([[0.0, -2.0 * m * d * omega], [2.0 * m * d * omega, 0.0]])


def input_matrix(R: float, L: float) -> np.ndarray:
    return (1.0 / R) * np.array([[1.0, 1.0], [L, -L]])


def input_matrix_inverse(R: float, L: float) -> np.ndarray:
    """B^-1 = R / (2 L) [[L, 1], [L, -1]]."""
    return (R / (2.0 * L)) * np.array([[L, 1.0], [L, -1.0]])
