"""The smooth robust term and adaptive gain shared by the controller and the Jacobian law.

Notation of the paper: ``sigma`` a sliding variable, ``eps`` the boundary-layer width (same
units as ``sigma``), ``eta`` the adaptive gain (units of ``sigma`` per second).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

#: Lemma 1: ``0 <= |x| - x tanh(x / eps) <= DELTA * eps`` with ``DELTA = W(1/e)``.
LEMMA1_DELTA = 0.2784645427610738

__all__ = ["LEMMA1_DELTA", "adaptive_gain_step", "phi", "robust_term"]


@numba.njit(cache=True)
def phi(r: float, eps: float) -> float:
    """``phi_eps(r) = tanh(r / eps) / r``, continued smoothly at ``r = 0`` (value ``1/eps``).

    Parameters
    ----------
    r : float
        A norm, >= 0.
    eps : float
        Boundary-layer width, > 0.
    """
    if r > 1e-8 * eps:
        return math.tanh(r / eps) / r
    return (1.0 - r * r / (3.0 * eps * eps)) / eps


def robust_term(sigma: NDArray[np.float64], eta: float, eps: float) -> NDArray[np.float64]:
    """``Theta = -eta phi_eps(||sigma||) sigma``: zero at ``sigma = 0`` and ``||Theta|| <= eta``."""
    r = math.sqrt(float(sigma @ sigma))
    return (-eta * float(phi(r, eps))) * sigma


@numba.njit(cache=True)
def adaptive_gain_step(
    eta: float, sigma_norm: float, gamma: float, eps: float, dt: float, eta_max: float
) -> float:
    """One exact-discretisation step of ``eta' = -gamma eta + tanh(r / eps) r``, capped.

    ``eta <- clip(exp(-gamma dt) eta + (1 - exp(-gamma dt)) / gamma * tanh(r/eps) r, 0, eta_max)``
    (the input held constant over the step). ``gamma = 0`` gives the plain integral.
    """
    drive = math.tanh(sigma_norm / eps) * sigma_norm
    if gamma > 0.0:
        decay = math.exp(-gamma * dt)
        new = decay * eta + (1.0 - decay) / gamma * drive
    else:
        new = eta + dt * drive
    return min(max(new, 0.0), eta_max)
