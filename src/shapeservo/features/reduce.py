"""More features than joints: project them on the directions the arm can move them.

The paper's controller needs ``p <= q`` (``J J^+ = I``). A shape described by more numbers
than the arm has joints (the 3-D Bezier control points, ``p = 9``; two cameras' image
features, ``p = 12``) is brought to ``p = q`` *by construction*: with the exploratory
Jacobian ``J0`` (``p_raw x q``, measured by small moves of each joint) and its thin SVD
``J0 = U S V^T``, the features become ``s = U^T f(c)``, the coordinates of ``f`` in the
``q``-dimensional range of ``J0``. ``U`` is orthonormal, so units (px, mm) and the gains tuned
for them carry over, and ``U^T J0 = S V^T`` is square and as well conditioned as ``J0``
itself. Locally, driving ``U^T (f - f_d)`` to zero is the least-squares (Gauss-Newton) step
on the full ``f - f_d``: the part of the error outside the range is the part no joint
motion can change. Nothing of the camera's calibration is used; ``U`` comes from the same
exploratory moves that give the initial estimate.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix
from shapeservo.errors import ConfigError, ShapeError
from shapeservo.features import FeatureMap

__all__ = ["ProjectedFeatures", "range_basis", "reduce_to_range"]


def range_basis(J: ArrayLike, k: int) -> NDArray[np.float64]:
    """Orthonormal basis (p, k) of the ``k`` leading left singular vectors of ``J`` (p, q)."""
    Jm = as_matrix(J, "J", (None, None))
    if not 1 <= int(k) <= min(Jm.shape):
        raise ConfigError(f"k must be in [1, {min(Jm.shape)}] for J of shape {Jm.shape}, got {k}")
    u, sv, _ = np.linalg.svd(Jm, full_matrices=False)
    if not sv[int(k) - 1] > 1e-9 * max(sv[0], 1e-300):
        raise ShapeError(
            f"J has rank < {k} (singular values {np.round(sv, 6).tolist()}): the exploratory "
            "moves did not change the features in enough directions"
        )
    # sign convention: the largest entry of each column positive, for reproducible features
    u = u[:, : int(k)]
    flip = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(u.shape[1])])
    return u * flip


class ProjectedFeatures(FeatureMap):
    """``s = B^T f(c)``: the features ``f`` in the coordinates of an orthonormal basis ``B``.

    Parameters
    ----------
    base : FeatureMap
        The full feature map (``base.dim = p_raw``).
    basis : array_like (p_raw, p)
        Orthonormal columns (see :func:`range_basis`).
    """

    def __init__(self, base: FeatureMap, basis: ArrayLike) -> None:
        B = as_matrix(basis, "basis", (base.dim, None))
        if not np.allclose(B.T @ B, np.eye(B.shape[1]), atol=1e-8):
            raise ConfigError("basis must have orthonormal columns")
        self.base = base
        self.basis = B
        self.label = base.label
        self.space_dim = base.space_dim
        self.n_samples = base.n_samples
        self.scale = 1.0

    @property
    def dim(self) -> int:
        return int(self.basis.shape[1])

    @property
    def three_d(self) -> bool:
        return self.base.three_d

    def __call__(self, centreline: ArrayLike) -> NDArray[np.float64]:
        return self.basis.T @ self.base(centreline)

    def __repr__(self) -> str:
        return f"ProjectedFeatures({self.base!r} -> dim={self.dim})"


def reduce_to_range(
    fmap: FeatureMap, J0: ArrayLike, q: int
) -> tuple[FeatureMap, NDArray[np.float64]]:
    """``(features, J0)`` with at most ``q`` features: ``fmap`` itself when ``fmap.dim <= q``,
    else :class:`ProjectedFeatures` on the range of ``J0`` and the projected ``U^T J0``."""
    Jm = as_matrix(J0, "J0", (fmap.dim, q))
    if fmap.dim <= q:
        return fmap, Jm
    B = range_basis(Jm, q)
    return ProjectedFeatures(fmap, B), B.T @ Jm
