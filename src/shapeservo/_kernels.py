"""Compiled kernels (numba) for the per-step hot path; each has a plain-Python caller.

Kept tiny and free of logic that is not also documented at its caller: the step budget of
the controller (<= 30 us on one core) leaves no room for numpy's per-call overhead on 6x6
arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_SQRT_PI_2 = 0.5 * math.sqrt(math.pi)


@numba.njit(cache=True)
def damped_pinv_kernel(
    J: np.ndarray, rel_threshold: float
) -> tuple[np.ndarray, float]:  # pragma: no cover
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    if s[0] <= 0.0:
        return np.zeros((J.shape[1], J.shape[0])), np.inf
    s_max = s[0]
    s_min = s[-1]
    floor = rel_threshold * s_max
    mu2 = floor * floor - s_min * s_min if s_min < floor else 0.0
    inv = s / (s * s + mu2)
    cond = s_max / s_min if s_min > 0.0 else np.inf
    return (Vt.T * inv) @ U.T, cond


@numba.njit(cache=True)
def erf_saturate(
    v: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
) -> np.ndarray:  # pragma: no cover
    out = np.empty_like(v)
    for i in range(v.size):
        m = u_max[i] if v[i] >= 0.0 else -u_min[i]
        out[i] = m * math.erf(_SQRT_PI_2 * v[i] / m)
    return out


@numba.njit(cache=True)
def vector_erf_saturate(
    v: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
) -> np.ndarray:  # pragma: no cover
    r = 0.0
    for i in range(v.size):
        if v[i] != 0.0:
            m = u_max[i] if v[i] >= 0.0 else -u_min[i]
            a = abs(v[i]) / m
            if not a <= r:  # also propagates NaN
                r = a
    if r < 1e-6:
        f = 1.0 - (math.pi / 12.0) * r * r
    elif math.isinf(r):
        f = 0.0
    else:
        f = math.erf(_SQRT_PI_2 * r) / r
    out = np.empty_like(v)
    for i in range(v.size):  # the clip only removes the last-ulp rounding of v_i f
        x = v[i] * f
        out[i] = u_min[i] if x < u_min[i] else (u_max[i] if x > u_max[i] else x)
    return out


@numba.njit(cache=True)
def tanh_saturate(
    v: np.ndarray, u_min: np.ndarray, u_max: np.ndarray
) -> np.ndarray:  # pragma: no cover
    out = np.empty_like(v)
    for i in range(v.size):
        m = u_max[i] if v[i] >= 0.0 else -u_min[i]
        out[i] = m * math.tanh(v[i] / m)
    return out


@numba.njit(cache=True)
def clip(v: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:  # pragma: no cover
    out = np.empty_like(v)
    for i in range(v.size):
        x = v[i]
        out[i] = u_min[i] if x < u_min[i] else (u_max[i] if x > u_max[i] else x)
    return out


@numba.njit(cache=True)
def min_gap(q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> float:  # pragma: no cover
    """Smallest distance of any joint to either of its position limits (NaN -> -inf)."""
    out = np.inf
    for i in range(q.size):
        d = min(q[i] - q_min[i], q_max[i] - q[i])
        if not d >= out:
            out = d if d == d else -np.inf
    return out


@numba.njit(cache=True)
def _all_finite_1d(x: np.ndarray) -> bool:  # pragma: no cover
    for i in range(x.size):
        if not math.isfinite(x[i]):
            return False
    return True


def all_finite(x: np.ndarray) -> bool:
    """``np.all(np.isfinite(x))`` for a float64 array of any shape, without numpy overhead."""
    if x.dtype != np.float64:
        return bool(np.all(np.isfinite(x)))
    return bool(_all_finite_1d(x.reshape(-1)))
