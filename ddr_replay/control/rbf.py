"""A Gaussian RBF network per velocity component (docs/method.md section 3).

``phi_j(s) = exp(-(s - c_j)^2 / (2 sigma_j^2))``, ``d^ = w . phi(s)``; adaptation ``w' = eta v~ phi``,
integrated with explicit Euler at the control period.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def dot(w: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """``w . phi`` over the last axis, summed left to right: the same sums for one tick and for all
    ticks at once (BLAS's dot reorders them)."""
    acc: np.ndarray = w[..., 0] * phi[..., 0]  # a 0-d value for one tick
    for j in range(1, phi.shape[-1]):
        acc = acc + w[..., j] * phi[..., j]
    return acc


class RBFNetwork:
    def __init__(self, centres: npt.ArrayLike, widths: npt.ArrayLike, weights: npt.ArrayLike, eta: float) -> None:
        self.centres = np.asarray(centres, float)
        self.widths = np.asarray(widths, float)
        if self.centres.shape != self.widths.shape:
            raise ValueError("an RBF network needs one width per centre")
        self.weights = np.array(weights, float, copy=True)
        self.eta = float(eta)

    def activations(self, s: npt.ArrayLike) -> np.ndarray:
        """(k,) for one input, (n, k) for n inputs."""
        s_col = np.asarray(s, float)[..., None]
        phi: np.ndarray = np.exp(-((s_col - self.centres) ** 2) / (2.0 * self.widths**2))
        return phi

    def estimate(self, phi: np.ndarray) -> float:
        return float(dot(self.weights, phi))

    def adapt(self, v_tilde: float, phi: np.ndarray, dt: float) -> None:
        self.weights = self.weights + dt * self.eta * v_tilde * phi
