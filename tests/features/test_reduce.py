"""More features than joints: the projection on the range of the exploratory Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.features import make_features
from shapeservo.features.reduce import ProjectedFeatures, range_basis, reduce_to_range
from shapeservo.features.two_view import TwoViewFeatures, stack_views


def curve(n: int = 50, dim: int = 2, phase: float = 0.0) -> np.ndarray:
    t = np.linspace(0, 1, n)
    cols = [100 * t, 30 * np.sin(3 * t + phase), 10 * np.cos(2 * t)][:dim]
    return np.stack(cols, axis=1)


def test_points3d_is_nine_3d_numbers_in_mm() -> None:
    f = make_features("points3d")
    assert f.dim == 9 and f.three_d and f.space_dim == 3
    c = curve(dim=3) / 1000.0  # metres
    ctrl = f(c).reshape(3, 3)
    np.testing.assert_allclose(ctrl[0], 1000 * c[0], atol=3.0)  # first control point ~ the end


def test_projection_keeps_the_range_and_the_units() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(9, 6)) @ np.diag([100, 50, 20, 10, 5, 1.0])
    B = range_basis(J, 6)
    np.testing.assert_allclose(B.T @ B, np.eye(6), atol=1e-12)
    fmap, Jp = reduce_to_range(make_features("points3d"), J, 6)
    assert isinstance(fmap, ProjectedFeatures) and fmap.dim == 6 and fmap.three_d
    # the projected Jacobian is square with the singular values of J (same conditioning)
    np.testing.assert_allclose(
        np.linalg.svd(Jp, compute_uv=False), np.linalg.svd(J, compute_uv=False), rtol=1e-10
    )
    # a feature change the arm can make keeps its length (px or mm stay px or mm)
    c = curve(dim=3) / 1000.0
    base = make_features("points3d")
    dq = rng.normal(size=6)
    np.testing.assert_allclose(np.linalg.norm(fmap.basis.T @ (J @ dq)), np.linalg.norm(J @ dq))
    np.testing.assert_allclose(fmap(c), fmap.basis.T @ base(c))


def test_small_maps_are_left_alone_and_rank_deficiency_is_an_error() -> None:
    f = make_features("bezier3")
    J = np.eye(6)
    same, J0 = reduce_to_range(f, J, 6)
    assert same is f and np.array_equal(J0, J)
    with pytest.raises(ShapeError, match="rank"):
        range_basis(np.zeros((9, 6)), 6)
    with pytest.raises(ConfigError):
        range_basis(np.ones((9, 6)), 7)
    with pytest.raises(ConfigError, match="orthonormal"):
        ProjectedFeatures(make_features("points3d"), np.ones((9, 6)))


def test_two_views_side_by_side() -> None:
    f = TwoViewFeatures(make_features("bezier3"))
    a, b = curve(phase=0.0), curve(phase=0.5)
    s = f(stack_views(a, b))
    assert f.dim == 12 and f.three_d and s.shape == (12,)
    np.testing.assert_allclose(s[:6], make_features("bezier3")(a))
    np.testing.assert_allclose(s[6:], make_features("bezier3")(b))
    with pytest.raises(ShapeError):
        f(a)
    with pytest.raises(ConfigError):
        TwoViewFeatures(make_features("points3d"))
    with pytest.raises(ShapeError):
        stack_views(a, b[:10])
