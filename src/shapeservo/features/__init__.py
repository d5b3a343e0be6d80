"""Feature maps ``f_s``: an ordered centreline (N x 2 px, or N x 3 m) -> shape features ``s``.

Every map resamples the centreline by arc length first, so its output does not depend on how
the points were spaced. ``dim`` is the number of features ``p``; the paper's controller needs
``p <= q = 6`` (``J J^+ = I``): the maps marked *reduced* have ``p = 6``; a run with a larger
map projects it on the ``q`` directions the arm moves it (:mod:`shapeservo.features.reduce`).

===================  ======  ================================================================
name                 p       features
===================  ======  ================================================================
``points3``          6       *reduced*: the points at 1/4, 1/2 and 3/4 of the arc length (2-D)
``bezier3``          6       *reduced*: the first three control points of the least-squares
                             cubic Bezier fit (2-D; the fourth is the far end)
``fourier1``         6       *reduced*: mean and first harmonic of x(t), y(t) (t = arc length)
``points3d``         9       3-D, mm (so the default gains, tuned in px, fit): the first three
                             control points of the least-squares cubic Bezier fit in 3-D;
                             reduced to ``p = q`` on the range of the exploratory Jacobian
                             (:mod:`shapeservo.features.reduce`). Two sampled points (p = 6)
                             leave a joint direction that moves neither (cond(J) ~ 1e5)
``points``           2 n     all resampled points (analysis, not for the SMC)
``bezier``           2(d+1)  all control points of a degree-d Bezier fit
``fourier``          2(2k+1) Fourier descriptors up to order k
===================  ======  ================================================================
"""

from __future__ import annotations

from math import comb
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.polyline import resample

__all__ = [
    "FEATURES",
    "BezierFeatures",
    "FeatureMap",
    "FourierFeatures",
    "PointFeatures",
    "make_features",
]


class FeatureMap:
    """Base class: ``__call__(centreline) -> s`` with ``s.shape == (dim,)``.

    Parameters
    ----------
    n_samples : int
        Points used internally after arc-length resampling.
    space_dim : int
        2 for image centrelines (px), 3 for 3-D centrelines (m).
    scale : float
        Factor applied to every feature (e.g. 1000 to express metres as mm).
    """

    name: ClassVar[str] = "base"

    def __init__(self, n_samples: int = 64, space_dim: int = 2, scale: float = 1.0) -> None:
        if not (np.isfinite(scale) and scale > 0):
            raise ConfigError(f"scale must be finite and > 0, got {scale!r}")
        self.scale = float(scale)
        if int(n_samples) < 4:
            raise ConfigError(f"n_samples must be >= 4, got {n_samples}")
        if space_dim not in (2, 3):
            raise ConfigError(f"space_dim must be 2 or 3, got {space_dim}")
        self.n_samples = int(n_samples)
        self.space_dim = space_dim
        #: the registry name this map was built under (see :func:`make_features`)
        self.label: str = self.name
        self.t = np.linspace(0.0, 1.0, self.n_samples)

    @property
    def dim(self) -> int:
        """Number of features ``p``."""
        raise NotImplementedError

    @property
    def three_d(self) -> bool:
        """Whether the features describe the 3-D shape (such runs are judged in mm)."""
        return self.space_dim == 3

    def _check(self, centreline: ArrayLike) -> NDArray[np.float64]:
        c = np.asarray(centreline, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != self.space_dim or c.shape[0] < 2:
            raise ShapeError(
                f"centreline must have shape (N >= 2, {self.space_dim}), got {c.shape}"
            )
        if not np.all(np.isfinite(c)):
            raise ShapeError("centreline must be finite")
        return resample(c, self.n_samples)

    def __call__(self, centreline: ArrayLike) -> NDArray[np.float64]:
        """Features (p,) of an ordered centreline (N, space_dim), gripper end first."""
        s = self._features(self._check(centreline))
        return s * self.scale if self.scale != 1.0 else s

    def _features(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim})"


class PointFeatures(FeatureMap):
    """Points at given fractions of the arc length, flattened ``(x0, y0, x1, y1, ...)``."""

    name: ClassVar[str] = "points"

    def __init__(
        self,
        fractions: ArrayLike = (0.25, 0.5, 0.75),
        n_samples: int = 64,
        space_dim: int = 2,
        scale: float = 1.0,
    ) -> None:
        super().__init__(n_samples, space_dim, scale)
        f = np.asarray(fractions, dtype=np.float64)
        if f.ndim != 1 or f.size == 0 or np.any((f < 0) | (f > 1)):
            raise ConfigError(f"fractions must be numbers in [0, 1], got {fractions!r}")
        self.fractions = f

    @property
    def dim(self) -> int:
        return int(self.fractions.size * self.space_dim)

    def _features(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.stack(
            [np.interp(self.fractions, self.t, c[:, k]) for k in range(c.shape[1])], 1
        ).ravel()


class BezierFeatures(FeatureMap):
    """Least-squares Bezier fit of degree ``degree`` (chord-length parameter); control points.

    ``keep`` selects which control points are features (default: all).
    """

    name: ClassVar[str] = "bezier"

    def __init__(
        self,
        degree: int = 3,
        keep: tuple[int, ...] | None = None,
        n_samples: int = 64,
        space_dim: int = 2,
        scale: float = 1.0,
    ) -> None:
        super().__init__(n_samples, space_dim, scale)
        if not 1 <= int(degree) <= 10:
            raise ConfigError(f"degree must be in [1, 10], got {degree}")
        self.degree = int(degree)
        self.keep = tuple(range(self.degree + 1)) if keep is None else tuple(int(k) for k in keep)
        if not self.keep or any(not 0 <= k <= self.degree for k in self.keep):
            raise ConfigError(f"keep must name control points 0..{self.degree}, got {keep!r}")
        t = self.t
        basis = np.stack(
            [
                comb(self.degree, i) * t**i * (1 - t) ** (self.degree - i)
                for i in range(self.degree + 1)
            ],
            axis=1,
        )
        self._solve = np.linalg.pinv(basis)  # (d+1, n)

    @property
    def dim(self) -> int:
        return len(self.keep) * self.space_dim

    def _features(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        ctrl = self._solve @ c
        return ctrl[list(self.keep)].ravel()


class FourierFeatures(FeatureMap):
    """Fourier descriptors of ``x(t), y(t)`` over the arc-length parameter ``t`` in [0, 1].

    Features per coordinate: the mean, then ``(a_k, b_k)`` for ``k = 1..order`` of the least-
    squares fit ``x(t) ~ a_0 + sum a_k cos(k pi t) + b_k sin(k pi t)``.
    """

    name: ClassVar[str] = "fourier"

    def __init__(self, order: int = 1, n_samples: int = 64, space_dim: int = 2) -> None:
        super().__init__(n_samples, space_dim)
        if not 0 <= int(order) <= 20:
            raise ConfigError(f"order must be in [0, 20], got {order}")
        self.order = int(order)
        cols = [np.ones_like(self.t)]
        for k in range(1, self.order + 1):
            cols += [np.cos(k * np.pi * self.t), np.sin(k * np.pi * self.t)]
        self._solve = np.linalg.pinv(np.stack(cols, axis=1))

    @property
    def dim(self) -> int:
        return (2 * self.order + 1) * self.space_dim

    def _features(self, c: NDArray[np.float64]) -> NDArray[np.float64]:
        return (self._solve @ c).T.ravel()


def _points_all(**kw: Any) -> PointFeatures:
    n = int(kw.pop("n", 16))
    return PointFeatures(np.linspace(0.0, 1.0, n), **kw)


FEATURES: dict[str, Any] = {
    "points3": lambda **kw: PointFeatures((0.25, 0.5, 0.75), **kw),
    "bezier3": lambda **kw: BezierFeatures(3, keep=(0, 1, 2), **kw),
    "fourier1": lambda **kw: FourierFeatures(1, **kw),
    "points3d": lambda **kw: BezierFeatures(3, keep=(0, 1, 2), space_dim=3, scale=1000.0, **kw),
    "points": _points_all,
    "bezier": lambda **kw: BezierFeatures(int(kw.pop("degree", 3)), **kw),
    "fourier": lambda **kw: FourierFeatures(int(kw.pop("order", 2)), **kw),
}


def make_features(name: str, **params: Any) -> FeatureMap:
    """Build a feature map by name (see the module table)."""
    try:
        factory = FEATURES[name]
    except KeyError:
        raise ConfigError(
            f"unknown feature map {name!r}; expected one of {sorted(FEATURES)}"
        ) from None
    try:
        fmap: FeatureMap = factory(**params)
    except TypeError as exc:
        raise ConfigError(f"bad parameters for feature map {name!r}: {exc}") from None
    fmap.label = name
    return fmap
