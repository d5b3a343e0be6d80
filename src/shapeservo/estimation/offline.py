"""Offline replay of an estimator on a logged ``(s, u)`` sequence: its one-step prediction error.

Fed the features ``s_k`` and the input ``u_{k-1}`` applied before them, exactly as the loop
feeds it, an estimator predicts the next change ``s_{k+1} - s_k ~= dt J_hat_k u_k`` from the
input about to be applied. :func:`one_step_error` scores those predictions against the
change that happened (or against a noise-free version of it, when the estimator was fed
noisy features): ``sqrt(sum_k ||pred_k - ds_k||^2 / sum_k ||ds_k||^2)``, so 1.0 is the
score of predicting no change and 0 a perfect predictor.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix
from shapeservo.errors import ConfigError
from shapeservo.estimation.base import JacobianEstimator

__all__ = ["one_step_error", "one_step_predictions"]


def one_step_predictions(
    estimator: JacobianEstimator, s: ArrayLike, u: ArrayLike, J0: ArrayLike
) -> NDArray[np.float64]:
    """Replay ``(s, u)`` through ``estimator`` (reset to ``J0``); the predicted changes.

    Parameters
    ----------
    estimator : JacobianEstimator
        Its period ``dt`` is the sequence's.
    s : array_like, shape (n, p)
        Features ``s_0 .. s_{n-1}`` (feature units), what the estimator sees.
    u : array_like, shape (n, q)
        ``u_k``: the input applied from ``s_k`` to ``s_{k+1}`` (rad/s); the last row is unused.
    J0 : array_like, shape (p, q)
        Initial estimate.

    Returns
    -------
    ndarray, shape (n - 1, p)
        Row ``k``: ``dt J_hat_k u_k``, the change from ``s_k`` to ``s_{k+1}`` predicted with
        the estimate after the update at ``s_k`` (feature units).
    """
    S = as_matrix(s, "s")
    U = as_matrix(u, "u")
    if S.shape[0] != U.shape[0] or S.shape[0] < 2:
        raise ConfigError(
            f"s and u need the same number (>= 2) of rows, got {S.shape} and {U.shape}"
        )
    if S.shape[1] != estimator.p or U.shape[1] != estimator.q:
        raise ConfigError(
            f"s and u must have {estimator.p} and {estimator.q} columns, got {S.shape[1]} and "
            f"{U.shape[1]}"
        )
    estimator.reset(J0)
    out = np.empty((S.shape[0] - 1, S.shape[1]))
    dt = estimator.dt
    for k in range(S.shape[0] - 1):
        estimator.update(S[k], U[k - 1] if k > 0 else None)
        out[k] = dt * (estimator.J @ U[k])
    return out


def one_step_error(
    estimator: JacobianEstimator,
    s: ArrayLike,
    u: ArrayLike,
    J0: ArrayLike,
    *,
    s_true: ArrayLike | None = None,
    skip: int = 0,
) -> float:
    """Relative one-step prediction error of ``estimator`` on ``(s, u)`` (1.0 = no change).

    ``s_true`` (same shape as ``s``, e.g. the noise-free features of a simulation) is what
    the predictions are scored against; default ``s`` itself. The first ``skip`` predictions
    are left out of the score (a warm-up).
    """
    pred = one_step_predictions(estimator, s, u, J0)
    ref = as_matrix(s if s_true is None else s_true, "s_true")
    if ref.shape != np.shape(s):
        raise ConfigError(f"s_true must have the shape of s {np.shape(s)}, got {ref.shape}")
    ds = np.diff(ref, axis=0)[skip:]
    den = float(np.sum(ds * ds))
    if den <= 0.0:
        return math.nan
    return math.sqrt(float(np.sum((pred[skip:] - ds) ** 2)) / den)
