"""Input validation helpers shared by every public entry point."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, LimitError, ShapeError


def as_vector(
    x: ArrayLike, name: str, size: int | None = None, finite: bool = True
) -> NDArray[np.float64]:
    """Return ``x`` as a 1-D float64 array, or raise :class:`ShapeError` naming ``name``."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an array of numbers, got {x!r}") from exc
    if a.ndim != 1:
        raise ShapeError(f"{name} must be 1-D, got shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise ShapeError(f"{name} must have length {size}, got {a.shape[0]}")
    if finite and not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be finite, got {a}")
    return a


def as_matrix(
    x: ArrayLike,
    name: str,
    shape: tuple[int | None, int | None] = (None, None),
    finite: bool = True,
) -> NDArray[np.float64]:
    """Return ``x`` as a 2-D float64 array of the given shape (``None`` = any)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be an array of numbers, got {x!r}") from exc
    if a.ndim != 2:
        raise ShapeError(f"{name} must be 2-D, got shape {a.shape}")
    for axis, want in enumerate(shape):
        if want is not None and a.shape[axis] != want:
            raise ShapeError(f"{name} must have shape {shape}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ShapeError(f"{name} must be finite")
    return a


def check_limits(
    u_min: ArrayLike, u_max: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate per-joint asymmetric limits ``u_min < 0 < u_max`` and return float64 copies."""
    lo = as_vector(u_min, "u_min")
    hi = as_vector(u_max, "u_max")
    if lo.shape != hi.shape:
        raise LimitError(f"u_min and u_max must have the same length, got {lo.size} and {hi.size}")
    if lo.size == 0:
        raise LimitError("limits must name at least one joint")
    if np.any(lo >= 0):
        raise LimitError(f"every u_min must be < 0 (rad/s), got u_min = {lo}")
    if np.any(hi <= 0):
        raise LimitError(f"every u_max must be > 0 (rad/s), got u_max = {hi}")
    return lo.copy(), hi.copy()


def check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0), else raise ConfigError."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a number, got {value!r}") from exc
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        want = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be finite and {want}, got {value!r}")
    return v
