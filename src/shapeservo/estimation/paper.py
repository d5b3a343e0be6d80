"""The paper's Jacobian update law (eq. 13-14): derivative-free discrete form and literal form.

Both drive the model-prediction error ``e2 = ds/dt - J_hat u`` with an integral sliding surface
``sigma2 = e2 - e2(0) + int lambda2 e2 dt`` towards ``sigma2' = -k2 sigma2 - rho2`` with the
smooth robust term ``rho2 = eta2 phi_eps2(||sigma2||) sigma2`` and an adaptive gain ``eta2``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numba
import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.estimation.base import JacobianEstimator
from shapeservo.robust import adaptive_gain_step, phi

__all__ = ["PaperDiscrete", "PaperLiteral"]


class PaperDiscrete(JacobianEstimator):
    """The paper's law in its derivative-free discrete form (the recommended default).

    One update, with ``y = (s_k - s_{k-1}) / dt`` and the applied ``u = u_{k-1}``::

        e2     = y - J_hat u            (first update: e2_0 = e2, so sigma2 starts at 0)
        sigma2 = e2 - e2_0 + I2
        rho2   = eta2 phi_eps2(||sigma2||) sigma2
        J_hat <- J_hat + dt (lambda2 e2 + k2 sigma2 + rho2) u^T / ||u||^2
        I2    <- I2 + dt lambda2 e2;  eta2 <- adaptive step

    which is one Euler step of ``sigma2' = -k2 sigma2 - rho2``. With ``k2 = 0`` and no robust
    term it is Broyden's rank-one update with gain ``lambda2 dt``: the paper's unit gain at a
    30 Hz camera learns slowly (gain 0.033); values up to ~0.5/dt are reasonable.

    The defaults are the tuned settings of the default scene (features in px, 30 Hz):
    ``lambda2 = 9`` (Broyden gain 0.3 per period), ``k2 = 0``, ``eps2 = 1``, the window
    chosen from the measured noise and a dead-zone of 0.003 rad/s; the paper's literal
    gains are the ``paper`` preset (:data:`shapeservo.control.PRESETS`). At another rate
    the default ``lambda2`` keeps the gain per period: ``9 (1/30) / dt`` (18/s at 60 Hz,
    36/s at 120 Hz), which predicted the next change better than a fixed 9/s at 60 and
    120 Hz on clean data and as well with 1 px noise (docs/benchmark.md, the estimators
    offline).

    Parameters
    ----------
    lambda2 : float, optional
        Gain, 1/s (paper: 1; default ``9 (1/30) / dt``: 9 at 30 Hz).
    k2 : float
        Gain, 1/s (paper: 1; default 0).
    eps2 : float
        Boundary layer of the robust term, feature units / s (paper-notes: 0.05).
    gamma2 : float
        Leakage of the adaptive gain, 1/s.
    eta2_max : float
        Cap on the adaptive gain (feature units / s^2).
    """

    name: ClassVar[str] = "paper"

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        lambda2: float | None = None,
        k2: float = 0.0,
        eps2: float = 1.0,
        gamma2: float = 0.5,
        eta2_max: float = 1.0,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, **common)
        if lambda2 is None:  # 0.3 per period; exactly 9 at dt = 1/30
            lambda2 = 9.0 * (1.0 / 30.0) / self.dt
        self.lambda2 = check_positive(lambda2, "lambda2", allow_zero=True)
        self.k2 = check_positive(k2, "k2", allow_zero=True)
        self.eps2 = check_positive(eps2, "eps2")
        self.gamma2 = check_positive(gamma2, "gamma2", allow_zero=True)
        self.eta2_max = check_positive(eta2_max, "eta2_max", allow_zero=True)
        self._reset_law()

    def _reset_law(self) -> None:
        self.e2_0: NDArray[np.float64] | None = None
        self.I2 = np.zeros(self.p)
        self.sigma2 = np.zeros(self.p)
        self.eta2 = 0.0

    def diagnostics(self) -> dict[str, float | NDArray[np.float64]]:
        """``sigma2`` (p,), the adaptive gain ``eta2`` and the ``window`` after this update."""
        return {**super().diagnostics(), "sigma2": self.sigma2, "eta2": float(self.eta2)}

    def lyapunov_terms(self) -> dict[str, float]:
        """``k2``, ``gamma2``, ``eps2`` and the cap ``eta_max = eta2_max``."""
        return {"k2": self.k2, "gamma2": self.gamma2, "eps2": self.eps2, "eta_max": self.eta2_max}

    def _gains(self) -> tuple[float, float, float, float, float, float]:
        return (self.lambda2, self.k2, self.eps2, self.gamma2, self.dt, self.eta2_max)

    def _sliding_step(self, e2: NDArray[np.float64]) -> NDArray[np.float64]:
        """Advance sigma2, I2 and eta2 by one period; return ``lambda2 e2 + k2 sigma2 + rho2``."""
        if self.e2_0 is None:
            self.e2_0 = e2.copy()
        drive, self.sigma2, self.I2, self.eta2 = _sliding_kernel(
            e2, self.e2_0, self.I2, self.eta2, *self._gains()
        )
        return drive

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        if self.e2_0 is None:
            self.e2_0 = y - self._J @ u
        J, self.sigma2, self.I2, self.eta2 = _paper_update(
            self._J, y, u, self.e2_0, self.I2, self.eta2, *self._gains()
        )
        return J


@numba.njit(cache=True)
def _paper_update(J, y, u, e2_0, I2, eta2, lambda2, k2, eps2, gamma2, dt, eta2_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """J + dt (lambda2 e2 + k2 sigma2 + rho2) u^T / |u|^2, e2 = y - J u; see PaperDiscrete."""
    e2 = y - J @ u
    drive, sigma2, I2_new, eta_new = _sliding_kernel(
        e2, e2_0, I2, eta2, lambda2, k2, eps2, gamma2, dt, eta2_max
    )
    return J + (dt / np.dot(u, u)) * np.outer(drive, u), sigma2, I2_new, eta_new


@numba.njit(cache=True)
def _sliding_kernel(e2, e2_0, I2, eta2, lambda2, k2, eps2, gamma2, dt, eta2_max):  # type: ignore[no-untyped-def]  # pragma: no cover
    """One period of sigma2 = e2 - e2_0 + I2; returns (drive, sigma2, I2_new, eta2_new)."""
    sigma2 = e2 - e2_0 + I2
    r = math.sqrt(np.dot(sigma2, sigma2))
    rho2 = (eta2 * phi(r, eps2)) * sigma2
    drive = lambda2 * e2 + k2 * sigma2 + rho2
    eta_new = adaptive_gain_step(eta2, r, gamma2, eps2, dt, eta2_max)
    return drive, sigma2, I2 + dt * lambda2 * e2, eta_new


class PaperLiteral(PaperDiscrete):
    """The paper's law as printed, for fidelity studies: needs second derivatives.

    ``J_hat' = (s'' - J_hat v' + lambda2 e2 + k2 sigma2 + rho2) v^+`` with ``v^+ = v^T/||v||^2``,
    ``s''`` and ``v'`` by backward differences of the measured features and the *commanded*
    input, integrated with one Euler step per period. Kept to show the problem: it diverges
    with any filtering of ``s''`` or feature noise of ~1e-4 (see docs/paper-notes.md).
    """

    name: ClassVar[str] = "paper-literal"
    needs_command: ClassVar[bool] = True
    default_window: ClassVar[int] = 1  # the paper's frame-to-frame pairing

    def _reset_law(self) -> None:
        super()._reset_law()
        self._y_prev: NDArray[np.float64] | None = None
        self._v_prev: NDArray[np.float64] | None = None

    def _skip(self, y: NDArray[np.float64]) -> None:
        self._y_prev = y

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64] | None:
        v = u if v is None else v
        vv = float(v @ v)
        if vv <= 0.0:
            return None
        s_dd = np.zeros(self.p) if self._y_prev is None else (y - self._y_prev) / self.dt
        v_d = np.zeros(self.q) if self._v_prev is None else (v - self._v_prev) / self.dt
        self._y_prev, self._v_prev = y, v.copy()
        e2 = y - self._J @ u
        drive = self._sliding_step(e2)
        J_dot = np.outer(s_dd - self._J @ v_d + drive, v) / vv
        return self._J + self.dt * J_dot
