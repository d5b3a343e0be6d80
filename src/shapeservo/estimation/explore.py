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
    target_response: float | None = None,
    max_excursion: float = 0.05,
    retries: int = 1,
) -> NDArray[np.float64]:
    """Estimate ``J`` column by column by moving each joint forth and back.

    For joint ``i`` the arm moves at ``+a_i`` for ``duration``, at ``-a_i`` for
    ``2 duration`` and at ``+a_i`` for ``duration`` again, so it ends where it started; the
    column is the central difference ``(s_plus - s_minus) / (2 a_i duration)``. The speed
    ``a_i = fraction * min(u_max,i, -u_min,i)`` stays inside both limits.

    With ``target_response`` the step adapts to the observed response: when
    ``||s_plus - s_minus||`` is outside ``[target / 2, 4 target]`` the joint is moved again
    (up to ``retries`` times) with its speed scaled by ``target / response`` (by at most 4x
    either way), between ``0.05`` of its limit and the limit itself, and so that the
    excursion ``a_i duration`` stays below ``max_excursion`` rad. Each column is then
    measured with a similar signal-to-noise ratio whatever the camera's focal length, pose
    and image size (feature units scale with them).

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
    target_response : float, optional
        Wanted ``||s_plus - s_minus||`` of each column move (feature units); ``None``: fixed
        steps.
    max_excursion : float
        Largest excursion ``a_i duration`` of an adapted move, rad.
    retries : int
        Extra moves per joint allowed to adapt the step.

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
    if target_response is not None:
        check_positive(target_response, "target_response")
    check_positive(max_excursion, "max_excursion")
    level = np.minimum(hi, -lo)
    amp = fraction * level
    q = lo.size
    columns = []
    for i in range(q):
        a = float(amp[i])
        for attempt in range(1 + max(0, int(retries))):
            u = np.zeros(q)
            u[i] = a
            apply(u, duration)
            s_plus = as_vector(measure(), "features")
            apply(-u, 2.0 * duration)
            s_minus = as_vector(measure(), "features", s_plus.size)
            apply(u, duration)
            delta = s_plus - s_minus
            if target_response is None or attempt == retries:
                break
            resp = float(np.linalg.norm(delta))
            if 0.5 * target_response <= resp <= 4.0 * target_response:
                break
            factor = min(4.0, max(0.25, target_response / max(resp, 1e-12)))
            new_a = min(a * factor, float(level[i]), max_excursion / duration)
            new_a = max(new_a, 0.05 * float(level[i]))
            if abs(new_a - a) < 0.1 * a:
                break
            a = new_a
        columns.append(delta / (2.0 * a * duration))
    return np.stack(columns, axis=1)
