"""Online estimators of the deformation Jacobian ``J`` (ds/dt = J u), behind one interface.

=================  ====================================================================
``paper``          the paper's law, derivative-free discrete form (default)
``paper-literal``  the paper's law as printed (needs s'' and v'), for fidelity studies
``broyden``        Broyden's rank-one update
``rls``            recursive least squares with forgetting and a trace bound
``kalman``         Kalman filter on vec(J) with a random-walk model
``sliding-ls``     least-squares fit over the last 2 s (a reference)
``fixed``          no learning (an oracle or a fixed guess)
=================  ====================================================================

Every estimator also takes the keyword arguments of :class:`JacobianEstimator`:
``deadzone`` (rad/s), ``frobenius_cap`` and ``window`` (periods of the difference).
"""

from __future__ import annotations

from typing import Any

from shapeservo.errors import ConfigError
from shapeservo.estimation.base import JacobianEstimator, UpdateInfo
from shapeservo.estimation.baselines import (
    RLS,
    Broyden,
    FixedJacobian,
    Kalman,
    SlidingLeastSquares,
)
from shapeservo.estimation.explore import explore_jacobian
from shapeservo.estimation.paper import PaperDiscrete, PaperLiteral

ESTIMATORS: dict[str, type[JacobianEstimator]] = {
    cls.name: cls
    for cls in (
        PaperDiscrete,
        PaperLiteral,
        Broyden,
        RLS,
        Kalman,
        SlidingLeastSquares,
        FixedJacobian,
    )
}


def make_estimator(
    name: str, n_features: int, n_joints: int, *, dt: float, **params: Any
) -> JacobianEstimator:
    """Build an estimator by name; ``params`` are its keyword arguments."""
    try:
        cls = ESTIMATORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown estimator {name!r}; expected one of {sorted(ESTIMATORS)}"
        ) from None
    try:
        return cls(n_features, n_joints, dt=dt, **params)
    except TypeError as exc:
        raise ConfigError(f"bad parameters for estimator {name!r}: {exc}") from None


__all__ = [
    "ESTIMATORS",
    "RLS",
    "Broyden",
    "FixedJacobian",
    "JacobianEstimator",
    "Kalman",
    "PaperDiscrete",
    "PaperLiteral",
    "SlidingLeastSquares",
    "UpdateInfo",
    "explore_jacobian",
    "make_estimator",
]
