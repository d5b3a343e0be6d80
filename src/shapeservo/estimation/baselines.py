"""The baseline Jacobian estimators: Broyden, recursive least squares, a Kalman filter, a
sliding least-squares fit, fixed."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError
from shapeservo.estimation.base import JacobianEstimator

__all__ = ["RLS", "Broyden", "FixedJacobian", "Kalman", "SlidingLeastSquares"]


class Broyden(JacobianEstimator):
    """Broyden's rank-one update: ``J_hat <- J_hat + alpha (y - J_hat u) u^T / ||u||^2``.

    With ``alpha = 1`` the secant condition ``J_hat_new u = y`` holds exactly.

    Parameters
    ----------
    alpha : float
        Gain in (0, 1] (dimensionless).
    """

    name: ClassVar[str] = "broyden"

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        alpha: float = 0.3,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, **common)
        alpha = check_positive(alpha, "alpha")
        if alpha > 1.0:
            raise ConfigError(f"alpha must be in (0, 1], got {alpha}")
        self.alpha = alpha

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        return self._J + (self.alpha / float(u @ u)) * np.outer(y - self._J @ u, u)


class _SharedCovariance(JacobianEstimator):
    """Row-wise estimators with one q x q covariance shared by all p rows of ``J_hat``."""

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        p0: float,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, **common)
        self.p0 = check_positive(p0, "p0")
        self.P = self.p0 * np.eye(self.q)

    def _reset_law(self) -> None:
        self.P = self.p0 * np.eye(self.q)


class RLS(_SharedCovariance):
    """Recursive least squares with exponential forgetting and a trace bound.

    Each row of ``J_hat`` is a linear regression ``y_i = J_i . u``; all rows share the
    covariance ``P`` (q x q, (rad/s)^-2). ``trace(P)`` is kept ``<= trace_max`` so that a long
    stretch without excitation cannot make ``P`` blow up under forgetting.

    Parameters
    ----------
    forgetting : float
        Forgetting factor in (0, 1].
    p0 : float
        Initial covariance ``P_0 = p0 I``.
    trace_max : float
        Bound on ``trace(P)``.
    """

    name: ClassVar[str] = "rls"

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        forgetting: float = 0.98,
        p0: float = 100.0,
        trace_max: float = 1e4,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, p0=p0, **common)
        forgetting = check_positive(forgetting, "forgetting")
        if forgetting > 1.0:
            raise ConfigError(f"forgetting must be in (0, 1], got {forgetting}")
        self.forgetting = forgetting
        self.trace_max = check_positive(trace_max, "trace_max")

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        Pu = self.P @ u
        k = Pu / (self.forgetting + float(u @ Pu))
        J = self._J + np.outer(y - self._J @ u, k)
        P = (self.P - np.outer(k, Pu)) / self.forgetting
        P = 0.5 * (P + P.T)
        tr = float(np.trace(P))
        if tr > self.trace_max:
            P *= self.trace_max / tr
        self.P = P
        return J


class Kalman(_SharedCovariance):
    """Kalman filter on ``vec(J)`` with a random-walk model.

    State ``J`` (random walk, variance ``process_var`` per entry per step), measurement
    ``y = J u + w`` with ``w ~ N(0, meas_var I)``. Since every row sees the same regressor
    ``u`` and noise, the filter decouples into p filters sharing one q x q covariance.

    Parameters
    ----------
    process_var : float
        Random-walk variance per step ((feature units / rad)^2).
    meas_var : float
        Measurement noise variance of the feature rate ((feature units / s)^2).
    p0 : float
        Initial covariance ``P_0 = p0 I``.
    """

    name: ClassVar[str] = "kalman"

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        process_var: float = 1e-2,
        meas_var: float = 10.0,
        p0: float = 10.0,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, p0=p0, **common)
        self.process_var = check_positive(process_var, "process_var", allow_zero=True)
        self.meas_var = check_positive(meas_var, "meas_var")

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        P = self.P + self.process_var * np.eye(self.q)
        Pu = P @ u
        k = Pu / (self.meas_var + float(u @ Pu))
        J = self._J + np.outer(y - self._J @ u, k)
        P = P - np.outer(k, Pu)
        self.P = 0.5 * (P + P.T)
        return J


class SlidingLeastSquares(JacobianEstimator):
    """The least-squares fit of ``y = J u`` over the last ``horizon`` seconds of updates.

    ``J_hat = (sum y u^T + r J_0)(sum u u^T + r I)^-1`` over the pairs of the horizon (the
    dead-zone's are not kept), with a small ridge ``r`` towards the estimate ``J_0`` given to
    :meth:`reset`, so that directions the horizon did not excite keep their prior value. A
    reference for the recursive laws: it forgets abruptly and costs ``O(n q^2)`` per update.

    Parameters
    ----------
    horizon : float
        Length of the fit, s (default 2).
    ridge : float
        ``r``, (rad/s)^2 (default 1e-3).
    """

    name: ClassVar[str] = "sliding-ls"
    default_window: ClassVar[int] = 1

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        horizon: float = 2.0,
        ridge: float = 1e-3,
        **common: Any,
    ) -> None:
        super().__init__(n_features, n_joints, dt=dt, **common)
        self.horizon = check_positive(horizon, "horizon")
        self.ridge = check_positive(ridge, "ridge")
        self._n = max(1, round(self.horizon / self.dt))
        self._reset_law()

    def _reset_law(self) -> None:
        self._prior = self._J.copy()
        self._Y = np.zeros((self._n, self.p))
        self._U = np.zeros((self._n, self.q))
        self._count = 0

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64] | None:
        i = self._count % self._n
        self._Y[i], self._U[i] = y, u
        self._count += 1
        A = self._U.T @ self._U + self.ridge * np.eye(self.q)
        B = self._Y.T @ self._U + self.ridge * self._prior
        try:
            return np.linalg.solve(A, B.T).T
        except np.linalg.LinAlgError:
            return None


class FixedJacobian(JacobianEstimator):
    """No learning: ``J_hat`` stays at the value given to :meth:`reset` (an oracle or a guess)."""

    name: ClassVar[str] = "fixed"

    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        return self._J
