"""Accuracy of an extracted centreline against a known true curve.

Two numbers per cable:

``mean_error_px``
    mean point-to-curve distance, px: for every output point, the distance to the nearest
    point of the true (dense) centreline, as point-to-segment distance. This is the fair
    subpixel metric (it does not penalise a small slide of points along the curve).
``ordered``
    ``True`` iff the output follows the true curve end to end, in order, with no jumps:
    point ``i`` of ``N`` must lie within ``tol`` px of the true curve restricted to a window
    of arc length around ``s_i = i / (N - 1) * L_true`` (window ``max(2 w, 0.06 L)`` on each
    side). A wrong pairing at a crossing, a reversed or truncated path, or a jump fails it.
    ``tol = max(2, w / 2)`` px for a cable of width ``w``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from shapeservo.perception.synth import arc_length


@dataclass(frozen=True)
class Accuracy:
    """Accuracy of one extracted centreline.

    Attributes
    ----------
    mean_error_px, max_error_px : float
        Point-to-curve distance over the output points, px.
    ordered : bool
        See the module docstring.
    max_ordered_dev_px : float
        Largest windowed distance, px (``ordered`` is ``max_ordered_dev_px <= tol``).
    """

    mean_error_px: float
    max_error_px: float
    ordered: bool
    max_ordered_dev_px: float


def _point_to_segments(q: NDArray, a: NDArray, b: NDArray) -> NDArray:
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("ij,ij->i", q - a, d) / dd, 0.0, 1.0)
    return np.hypot(*(q - (a + t[:, None] * d)).T)


def point_to_curve(points: NDArray, curve: NDArray) -> NDArray[np.float64]:
    """Distance (px) from each of ``points`` (K, 2) to the polyline ``curve`` (M, 2)."""
    tree = cKDTree(curve)
    _, idx = tree.query(points)
    best = np.full(len(points), np.inf)
    for off in (-1, 0):
        k = np.clip(idx + off, 0, len(curve) - 2)
        best = np.minimum(best, _point_to_segments(points, curve[k], curve[k + 1]))
    return best


def evaluate(points: NDArray, curve: NDArray, width: float) -> Accuracy:
    """Compare an ordered output ``points`` (N, 2) to the true ``curve`` (M, 2), px.

    Non-finite points count as not ordered and give infinite errors.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or len(points) < 2 or not np.all(np.isfinite(points)):
        return Accuracy(float("inf"), float("inf"), False, float("inf"))
    err = point_to_curve(points, curve)
    s = arc_length(curve)
    length = s[-1]
    n = len(points)
    win = max(2.0 * width, 0.06 * length)
    tol = max(2.0, 0.5 * width)
    dev = np.empty(n)
    for i in range(n):
        si = i / (n - 1) * length
        lo = int(np.searchsorted(s, si - win))
        hi = int(np.searchsorted(s, si + win))
        lo = max(0, min(lo, len(curve) - 2))
        hi = max(lo + 2, min(hi, len(curve)))
        a, b = curve[lo : hi - 1], curve[lo + 1 : hi]
        dev[i] = _point_to_segments(np.repeat(points[i : i + 1], len(a), 0), a, b).min()
    mx = float(dev.max())
    return Accuracy(float(err.mean()), float(err.max()), bool(mx <= tol), mx)
