"""Polylines (ordered (N, d) point arrays, e.g. a centreline): arc length, resampling
equally along it, the RMS distance between two; shared by perception, features and metrics."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ShapeError

__all__ = ["arc_length", "resample", "resample_unchecked", "rms_distance"]


def arc_length(points: ArrayLike) -> NDArray[np.float64]:
    """Cumulative arc length (same units as ``points``) at each vertex of an (N, d) polyline."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return np.zeros(len(p))
    seg = np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1))
    return np.concatenate(([0.0], np.cumsum(seg)))


def resample(points: ArrayLike, n: int) -> NDArray[np.float64]:
    """Resample an ordered (N, d) polyline to ``n`` points equally spaced along arc length.

    The first and last points are kept. A polyline of zero length gives ``n`` copies of its
    first point.

    Example
    -------
    >>> resample([[0.0, 0.0], [2.0, 0.0]], 3).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise ShapeError(f"points must be a finite (N >= 2, d) array, got shape {p.shape}")
    if int(n) < 2:
        raise ShapeError(f"n must be >= 2, got {n}")
    return resample_unchecked(p, int(n))


def resample_unchecked(p: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """:func:`resample` without input validation, for hot paths that own their data."""
    s = arc_length(p)
    if s[-1] <= 0.0:
        return np.repeat(p[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def rms_distance(a: ArrayLike, b: ArrayLike) -> float:
    """RMS of the point-to-point distances between two (N, d) polylines of equal N."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ShapeError(f"polylines must have the same shape, got {a.shape} and {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))
