"""Feature maps: dimensions, invariance to sampling, exactness on known curves."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.features import FEATURES, BezierFeatures, FourierFeatures, make_features
from shapeservo.polyline import resample


def curve(n: int = 50, d: int = 2) -> np.ndarray:
    t = np.linspace(0, 1, n)
    pts = [200 * t + 50, 40 * np.sin(3 * t) + 100]
    if d == 3:
        pts.append(0.1 * t**2)
    return np.stack(pts, axis=1)


@pytest.mark.parametrize("name", sorted(FEATURES))
def test_dimension_and_finite(name: str) -> None:
    f = make_features(name)
    s = f(curve(d=f.space_dim))
    assert s.shape == (f.dim,)
    assert np.all(np.isfinite(s))
    assert f.label == name


@pytest.mark.parametrize("name", ["points3", "bezier3", "fourier1"])
def test_reduced_maps_fit_the_paper_controller(name: str) -> None:
    assert make_features(name).dim <= 6


@pytest.mark.parametrize("name", ["points3", "bezier3", "fourier1", "points3d"])
def test_independent_of_point_spacing(name: str) -> None:
    f = make_features(name)
    c = resample(curve(400, f.space_dim), 400)
    # same curve, sampled unevenly
    idx = np.unique(np.concatenate(([0, 399], np.sort(np.random.default_rng(0).choice(400, 120)))))
    np.testing.assert_allclose(f(c[idx]) / f.scale, f(c) / f.scale, atol=0.6)


def test_bezier_fit_reproduces_the_curve() -> None:
    """The least-squares cubic (arc-length parameter) reproduces a smooth curve closely."""
    f = BezierFeatures(3, n_samples=400)
    c = resample(curve(300), 400)
    ctrl = f(c).reshape(4, 2)
    t = f.t[:, None]
    fit = (
        (1 - t) ** 3 * ctrl[0]
        + 3 * (1 - t) ** 2 * t * ctrl[1]
        + 3 * (1 - t) * t**2 * ctrl[2]
        + t**3 * ctrl[3]
    )
    rms = np.sqrt(np.mean(np.sum((fit - c) ** 2, axis=1)))
    assert rms < 1.0  # px, for a ~230 px long curve
    # a straight segment is fitted exactly, control points on the line
    line = np.stack([np.linspace(0, 90, 10), np.linspace(0, 30, 10)], axis=1)
    np.testing.assert_allclose(
        f(line).reshape(4, 2), [[0, 0], [30, 10], [60, 20], [90, 30]], atol=1e-9
    )


def test_fourier_mean_is_centroid_of_uniform_samples() -> None:
    c = curve(300)
    f = FourierFeatures(0, n_samples=300)
    np.testing.assert_allclose(f(c), resample(c, 300).mean(axis=0), atol=1e-9)


def test_points_at_ends() -> None:
    f = make_features("points", n=2)
    c = curve()
    np.testing.assert_allclose(f(c), np.concatenate([c[0], c[-1]]), atol=1e-9)


def test_bad_input() -> None:
    f = make_features("bezier3")
    with pytest.raises(ShapeError, match=r"shape \(N >= 2, 2\)"):
        f(np.zeros((10, 3)))
    with pytest.raises(ShapeError, match="finite"):
        f(np.full((10, 2), np.nan))
    with pytest.raises(ConfigError, match="unknown feature map 'wavelet'"):
        make_features("wavelet")
    with pytest.raises(ConfigError, match="bad parameters"):
        make_features("points3", foo=1)
