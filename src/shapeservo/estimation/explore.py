"""Initial Jacobian estimate from small exploratory moves of each joint."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_vector, check_limits, check_positive
from shapeservo.errors import ConfigError

__all__ = ["explore_jacobian"]


def explore_jacobian(
    apply: Callable[[NDArray[np.float64], float], None],
    measure: Callable[[], NDArray[np.float64]],
    u_min: ArrayLike,
    u_max: ArrayLike,
    *,
    fraction: float = 0.3,
    duration: float = 0.2,
) -> NDArray[np.float64]:
    """Estimate ``J`` column by column by moving each joint forth and back.

    For joint ``i`` the arm moves at ``+a_i`` for ``duration``, at ``-a_i`` for
    ``2 duration`` and at ``+a_i`` for ``duration`` again, so it ends where it started; the
    column is the central difference ``(s_plus - s_minus) / (2 a_i duration)``. The speed
    ``a_i = fraction * min(u_max,i, -u_min,i)`` stays inside both limits.

    Parameters
    ----------
    apply : callable ``(u, seconds) -> None``
        Executes the joint velocity ``u`` (rad/s, shape (q,)) for the given time.
    measure : callable ``() -> s``
        Returns the current features (p,), after the object has settled if needed.
    u_min, u_max : array_like, shape (q,)
        Joint velocity limits, rad/s.
    fraction : float
        Exploration speed as a fraction of the smaller limit of each joint, in (0, 1].
    duration : float
        Time of each half-move, s.

    Returns
    -------
    ndarray, shape (p, q)
        The estimate (feature units per rad).
    """
    lo, hi = check_limits(u_min, u_max)
    fraction = check_positive(fraction, "fraction")
    if fraction > 1.0:
        raise ConfigError(f"fraction must be in (0, 1], got {fraction}")
    duration = check_positive(duration, "duration")
    amp = fraction * np.minimum(hi, -lo)
    q = lo.size
    columns = []
    for i in range(q):
        u = np.zeros(q)
        u[i] = amp[i]
        apply(u, duration)
        s_plus = as_vector(measure(), "features")
        apply(-u, 2.0 * duration)
        s_minus = as_vector(measure(), "features", s_plus.size)
        apply(u, duration)
        columns.append((s_plus - s_minus) / (2.0 * amp[i] * duration))
    return np.stack(columns, axis=1)
