"""A Gaussian RBF network per velocity component (docs/method.md section 3).

``phi_j(s) = exp(-(s - c_j)^2 / (2 sigma_j^2))``, ``d^ = w . phi(s)``; adaptation ``w' = eta v~ phi``,
integrated with explicit Euler at the control period.
"""

from __future__ import annotations

import numpy as np


def dot(w: np.ndarray, phi: np.ndarray):
    """``w . phi`` over the last axis, summed left to right: the same sums for one tick and for all
    ticks at once (BLAS's dot reorders them)."""
    acc = w[..., 0] * phi[..., 0]
    for j in range(1, phi.shape[-1]):
        acc = acc + w[..., j] * phi[..., j]
    return acc


class RBFNetwork:
    def __init__(self, centres, widths, weights, eta: float) -> None:
        self.centres = np.asarray(centres, float)
        self.widths = np.asarray(widths, float)
        if self.centres.shape != self.widths.shape:
            raise ValueError("an RBF network needs one width per centre")
        self.weights = np.array(weights, float, copy=True)
        self.eta = float(eta)

    def activations(self, s) -> np.ndarray:
        """(k,) for one input, (n, k) for n inputs."""
        s = np.asarray(s, float)[..., None]
        return np.exp(-((s - self.centres) ** 2) / (2.0 * self.widths**2))

    def estimate(self, phi: np.ndarray) -> float:
        return float(dot(self.weights, phi))

    def adapt(self, v_tilde: float, phi: np.ndarray, dt: float) -> None:
        self.weights = self.weights + dt * self.eta * v_tilde * phi
