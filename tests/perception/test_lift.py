"""3-D lifting: depth back-projection and two-view triangulation."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ShapeError
from shapeservo.perception import (
    fundamental_from_projections,
    lift_depth,
    match_epipolar,
    project,
    resample,
    triangulate,
)

K = np.array([[500.0, 0.0, 320.0], [0.0, 480.0, 240.0], [0.0, 0.0, 1.0]])


def _curve_3d(n: int = 400) -> np.ndarray:
    t = np.linspace(0, 1, n)
    return np.stack([-0.25 + 0.5 * t, 0.08 * np.sin(6 * t), 1.2 + 0.2 * np.cos(3 * t)], 1)


def test_lift_depth_inverts_projection() -> None:
    x = _curve_3d(50)
    px = project(x, K @ np.hstack([np.eye(3), np.zeros((3, 1))]))
    depth = np.zeros((480, 640), np.float32)
    # a depth image that is locally constant around each pixel (like a surface)
    for p, z in zip(px, x[:, 2], strict=True):
        c, r = round(p[0]), round(p[1])
        depth[r - 2 : r + 3, c - 2 : c + 3] = z
    out = lift_depth(px, depth, K)
    assert np.allclose(out, x, atol=1e-5)


def test_lift_depth_ignores_invalid_and_gives_nan() -> None:
    depth = np.full((480, 640), 2.0, np.float32)
    depth[100, 100] = 0.0
    depth[101, 100] = np.nan
    depth[102, 100] = 50.0
    out = lift_depth([[100, 101], [600, 400]], depth, K, radius_px=2, depth_max=10.0)
    assert np.allclose(out[:, 2], 2.0)
    depth[:] = 0.0
    out = lift_depth([[100, 101], [np.nan, 3.0], [-50, -50]], depth, K)
    assert np.isnan(out).all()


def test_lift_depth_validation() -> None:
    with pytest.raises(ShapeError, match="K"):
        lift_depth([[1, 2]], np.ones((4, 4)), np.eye(2))
    with pytest.raises(ShapeError, match="float"):
        lift_depth([[1, 2]], np.ones((4, 4), np.uint16), K)
    with pytest.raises(ShapeError, match="points_px"):
        lift_depth([[1, 2, 3]], np.ones((4, 4)), K)


def _cameras():
    def look(c: np.ndarray) -> np.ndarray:
        z = np.array([0.0, 0.0, 1.2]) - c
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        r = np.stack([x, y, z])
        return K @ np.hstack([r, (-r @ c)[:, None]])

    return look(np.array([-0.3, -0.1, 0.0])), look(np.array([0.35, 0.05, 0.1]))


def test_triangulate_recovers_points() -> None:
    pa, pb = _cameras()
    x = _curve_3d(30)
    out = triangulate(project(x, pa), project(x, pb), pa, pb)
    assert np.allclose(out, x, atol=1e-9)
    a = project(x, pa)
    a[3] = np.nan
    out = triangulate(a, project(x, pb), pa, pb)
    assert np.isnan(out[3]).all() and np.allclose(out[4:], x[4:], atol=1e-9)


def test_epipolar_matching_of_two_ordered_centrelines() -> None:
    pa, pb = _cameras()
    dense = _curve_3d(2000)
    # each view extracts its own N points equally spaced in *its* image: not corresponding
    a = resample(project(dense, pa), 32)
    b_line = resample(project(dense, pb), 200)
    naive = triangulate(a, resample(project(dense, pb), 32), pa, pb)
    f = fundamental_from_projections(pa, pb)
    b = match_epipolar(a, b_line, f)
    out = triangulate(a, b, pa, pb)
    from scipy.spatial import cKDTree

    err = cKDTree(dense).query(out[np.isfinite(out).all(1)])[0]
    err_naive = cKDTree(dense).query(naive)[0]
    assert np.isfinite(out).all(1).mean() > 0.75  # grazing intersections are dropped
    assert err.max() < 2e-3 and err.mean() < err_naive.mean() / 3


def test_triangulate_validation() -> None:
    pa, pb = _cameras()
    with pytest.raises(ShapeError, match="same shape"):
        triangulate(np.zeros((3, 2)), np.zeros((4, 2)), pa, pb)
    with pytest.raises(ShapeError, match="P_a"):
        triangulate(np.zeros((3, 2)), np.zeros((3, 2)), np.eye(3), pb)
