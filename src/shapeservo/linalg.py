"""Small linear-algebra helpers: the damped pseudo-inverse used by every controller."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from shapeservo._kernels import all_finite, damped_pinv_kernel

__all__ = ["damped_pinv"]


def damped_pinv(
    J: NDArray[np.float64], rel_threshold: float = 1e-2
) -> tuple[NDArray[np.float64], float]:
    """Damped pseudo-inverse of ``J`` (p x q) by SVD, and its condition number.

    Singular values ``s_i`` are inverted as ``s_i / (s_i^2 + mu^2)``; the damping ``mu`` is 0
    while the smallest singular value is at least ``rel_threshold`` times the largest, and grows
    smoothly below that (``mu^2 = (rel_threshold s_max)^2 - s_min^2``), so a well-conditioned
    ``J`` gets the exact ``J^+`` and ``J J^+ = I`` for full row rank ``p <= q``. A zero or
    non-finite ``J`` gives a zero matrix and ``cond = inf``.

    Returns
    -------
    pinv : ndarray, shape (q, p)
    cond : float
        ``s_max / s_min`` (``inf`` for a rank-deficient ``J``).

    Example
    -------
    >>> import numpy as np
    >>> P, c = damped_pinv(np.diag([2.0, 4.0]))
    >>> np.allclose(P, np.diag([0.5, 0.25])), c
    (True, 2.0)
    """
    J = np.ascontiguousarray(J, dtype=np.float64)
    if J.ndim != 2 or J.size == 0 or not all_finite(J):
        q, p = (J.shape[1], J.shape[0]) if J.ndim == 2 else (0, 0)
        return np.zeros((q, p)), float("inf")
    pinv, cond = damped_pinv_kernel(J, float(rel_threshold))
    return pinv, float(cond)
