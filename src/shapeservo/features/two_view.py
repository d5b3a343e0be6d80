"""Shape features from two uncalibrated cameras: each view's own 2-D features, side by side.

A two-view measurement is an (N, 4) array: the ordered centreline in view a (``x_a, y_a``,
px) next to the one in view b (``x_b, y_b``), each equally spaced along *its own* image arc.
The features are ``[f(c_a), f(c_b)]`` for a 2-D feature map ``f``: no point correspondences,
epipolar geometry, intrinsics or poses are needed, because the target is measured the same
way. With ``p = 2 f.dim > q`` a run projects them on the range of the exploratory Jacobian
(:mod:`shapeservo.features.reduce`), which keeps ``p = q`` by construction.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.features import FeatureMap

__all__ = ["TwoViewFeatures", "stack_views"]


def stack_views(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """The (N, 4) two-view measurement from two (N, 2) centrelines (px)."""
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1] != 2 or pa.shape != pb.shape:
        raise ShapeError(f"need two (N, 2) centrelines of equal N, got {pa.shape}, {pb.shape}")
    return np.hstack([pa, pb])


class TwoViewFeatures(FeatureMap):
    """``[f(c_a), f(c_b)]`` of an (N, 4) two-view centreline; ``dim = 2 f.dim``.

    Parameters
    ----------
    per_view : FeatureMap
        A 2-D map (px), applied to each view.
    """

    def __init__(self, per_view: FeatureMap) -> None:
        if per_view.space_dim != 2:
            raise ConfigError(f"per_view must be a 2-D feature map, got {per_view!r}")
        super().__init__(per_view.n_samples, 2, 1.0)
        self.per_view = per_view
        self.label = f"{per_view.label}x2"
        self.space_dim = 4  # two image centrelines side by side

    @property
    def dim(self) -> int:
        return 2 * self.per_view.dim

    @property
    def three_d(self) -> bool:
        return True  # two views fix the 3-D shape: runs are judged in mm

    def __call__(self, centreline: ArrayLike) -> NDArray[np.float64]:
        c = np.asarray(centreline, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 4 or c.shape[0] < 2:
            raise ShapeError(f"a two-view centreline must have shape (N >= 2, 4), got {c.shape}")
        return np.concatenate([self.per_view(c[:, :2]), self.per_view(c[:, 2:])])

    def __repr__(self) -> str:
        return f"TwoViewFeatures({self.per_view!r})"
