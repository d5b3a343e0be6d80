"""Properties of the saturation models (paper-notes section 2 and 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shapeservo.errors import LimitError
from shapeservo.saturation import (
    SATURATIONS,
    ErfSaturation,
    HardClip,
    ScaledClip,
    TanhSaturation,
    VectorErf,
    make_saturation,
)

LO = np.array([-6.0, -0.2, -1.5])
HI = np.array([5.0, 0.3, 1.0])
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize("name", sorted(SATURATIONS))
@settings(max_examples=200, deadline=None)
@given(v=arrays(np.float64, 3, elements=finite))
def test_never_outside_limits(name: str, v: np.ndarray) -> None:
    g = make_saturation(name, LO, HI)
    u = g(v)
    assert np.all(u >= LO) and np.all(u <= HI)
    assert np.all(np.abs(u) <= np.abs(v) + 1e-12)


def test_regression_paper_typo() -> None:
    g = ErfSaturation([-6.0], [5.0])
    assert g(np.array([100.0]))[0] == 5.0
    assert g(np.array([-100.0]))[0] == -6.0
    # the paper's printed level would give a symmetric limiter at +-0.5
    assert g(np.array([3.0]))[0] > 0.5


@pytest.mark.parametrize("cls", [ErfSaturation, TanhSaturation])
def test_smooth_models_monotone_with_unit_slope_at_zero(cls: type) -> None:
    g = cls([-6.0], [5.0])
    v = np.linspace(-40, 40, 20001)
    u = g._numpy(v[:, None])[:, 0]
    assert np.all(np.diff(u) > 0) or np.all(np.diff(u) >= 0)
    assert np.all(np.diff(u)[np.abs(v[1:]) < 20] > 0)
    h = 1e-7
    for side in (+1, -1):
        slope = g(np.array([side * h]))[0] / (side * h)
        assert slope == pytest.approx(1.0, abs=1e-9)
    assert g.derivative(np.array([0.0]))[0] == 1.0


def test_erf_derivative_matches_finite_difference() -> None:
    g = ErfSaturation(LO, HI)
    rng = np.random.default_rng(1)
    for _ in range(50):
        v = rng.normal(size=3) * 3
        h = 1e-6
        fd = (g(v + h) - g(v - h)) / (2 * h)
        np.testing.assert_allclose(g.derivative(v), fd, rtol=1e-5, atol=1e-8)


def test_erf_max_gap_to_hard_clip() -> None:
    m = 5.0
    g, c = ErfSaturation([-m], [m]), HardClip([-m], [m])
    v = np.linspace(0, 5 * m, 200001)[:, None]
    gap = np.abs(c._numpy(v) - g._numpy(v))[:, 0]
    assert gap.max() == pytest.approx((1 - math.erf(math.sqrt(math.pi) / 2)) * m, rel=1e-6)
    assert gap.max() == pytest.approx(0.210091 * m, rel=1e-5)
    assert v[np.argmax(gap), 0] == pytest.approx(m, rel=1e-3)


def test_erf_small_signal_cubic() -> None:
    g = ErfSaturation([-6.0], [5.0])
    for v, m in [(0.1, 5.0), (-0.1, 6.0), (0.5, 5.0)]:
        u = g(np.array([v]))[0]
        cubic = v - math.pi * v**3 / (12 * m * m)
        assert abs(u - cubic) <= math.pi**2 * abs(v) ** 5 / (80 * m**4) + 1e-15
        assert abs(u) <= abs(v)


def test_kernel_and_reference_agree() -> None:
    rng = np.random.default_rng(0)
    for name in ("clip", "erf", "tanh"):
        g = make_saturation(name, LO, HI)
        for _ in range(100):
            v = rng.normal(size=3) * 4
            np.testing.assert_allclose(g(v), g._numpy(v), rtol=1e-14, atol=1e-15)


def test_scaled_clip_keeps_direction_and_jacobian() -> None:
    g = ScaledClip(LO, HI)
    v = np.array([12.0, -0.1, 0.5])
    u = g(v)
    assert np.all(u >= LO) and np.all(u <= HI)
    np.testing.assert_allclose(u / np.linalg.norm(u), v / np.linalg.norm(v))
    h = 1e-7
    fd = np.stack([(g(v + h * e) - g(v - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(g.jacobian(v), fd, atol=1e-6)
    np.testing.assert_array_equal(g(np.array([0.1, 0.1, 0.1])), [0.1, 0.1, 0.1])


@pytest.mark.parametrize(
    ("lo", "hi"),
    [([0.0], [1.0]), ([-1.0], [0.0]), ([1.0], [2.0]), ([-1.0, -1.0], [1.0]), ([np.nan], [1.0])],
)
def test_bad_limits_rejected(lo: list[float], hi: list[float]) -> None:
    with pytest.raises((LimitError, ValueError), match="u_m"):
        HardClip(lo, hi)


def test_unknown_name() -> None:
    with pytest.raises(ValueError, match="unknown saturation 'cubic'"):
        make_saturation("cubic", LO, HI)


# ------------------------------------------------------ direction-preserving erf (eq. 23)
def _cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@settings(max_examples=200, deadline=None)
@given(v=arrays(np.float64, 3, elements=finite))
def test_vector_erf_keeps_the_direction(v: np.ndarray) -> None:
    u = VectorErf(LO, HI)(v)
    if np.any(v != 0.0):
        c = np.abs(u).sum() / np.abs(v).sum()
        assert 0.0 <= c <= 1.0
        np.testing.assert_allclose(u, c * v, rtol=1e-12, atol=1e-300)


def test_per_joint_models_bend_the_direction_vector_erf_does_not() -> None:
    v = np.array([30.0, 0.25, -0.5])  # joint 0 far beyond its limit, the others inside
    for name in ("erf", "clip", "tanh"):
        assert _cos(make_saturation(name, LO, HI)(v), v) < 0.999
    assert _cos(VectorErf(LO, HI)(v), v) == pytest.approx(1.0, abs=1e-15)
    assert _cos(ScaledClip(LO, HI)(v), v) == pytest.approx(1.0, abs=1e-15)


def test_vector_erf_is_eq23_for_one_joint_and_identity_at_zero() -> None:
    g1, g = ErfSaturation([-6.0], [5.0]), VectorErf([-6.0], [5.0])
    for x in np.linspace(-40, 40, 401):
        assert g(np.array([x]))[0] == pytest.approx(g1(np.array([x]))[0], rel=1e-13, abs=1e-15)
    np.testing.assert_array_equal(g(np.zeros(1)), np.zeros(1))
    np.testing.assert_allclose(g.jacobian(np.zeros(3)), np.eye(3))
    # the binding joint sees the same 0.79 compression at r = 1
    v = np.array([5.0, 0.1, 0.2])
    assert VectorErf(LO, HI)(v)[0] == pytest.approx(5.0 * math.erf(math.sqrt(math.pi) / 2))


def test_vector_erf_numpy_matches_kernel_and_jacobian_matches_fd() -> None:
    g = VectorErf(LO, HI)
    rng = np.random.default_rng(2)
    for _ in range(50):
        v = rng.normal(size=3) * 3
        np.testing.assert_allclose(g._numpy(v), g(v), rtol=1e-13)
        h = 1e-6
        fd = np.stack([(g(v + h * e) - g(v - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        np.testing.assert_allclose(g.jacobian(v), fd, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("name", sorted(SATURATIONS))
@settings(max_examples=100, deadline=None)
@given(
    v=arrays(np.float64, 3, elements=finite),
    f_lo=arrays(np.float64, 3, elements=st.floats(0, 1)),
    f_hi=arrays(np.float64, 3, elements=st.floats(0, 1)),
)
def test_within_a_narrower_box_never_leaves_it(
    name: str, v: np.ndarray, f_lo: np.ndarray, f_hi: np.ndarray
) -> None:
    lo, hi = LO * f_lo, HI * f_hi  # may touch 0: a joint that must not move that way
    u = make_saturation(name, LO, HI).within(v, lo, hi)
    assert np.all(np.isfinite(u))
    assert np.all(u >= lo) and np.all(u <= hi)
