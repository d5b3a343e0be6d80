"""Jacobian estimators: rank one, secant, dead-zone, convergence on a linear plant."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, well_conditioned
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.estimation import ESTIMATORS, explore_jacobian, make_estimator
from shapeservo.plants import LinearPlant, NonlinearPlant

LEARNERS = ["paper", "broyden", "rls", "kalman"]


def exciting_run(name: str, n: int = 600, seed: int = 0, **params: float) -> float:
    """Relative error of J_hat after n steps of random exciting inputs on a linear plant."""
    J = well_conditioned(4, 6, seed=seed)
    plant = LinearPlant(J, np.zeros(4), DT)
    # frame-to-frame pairing and no dead-zone: the inputs change every period
    est = make_estimator(name, 4, 6, dt=DT, **{"window": 1, "deadzone": 1e-3, **params})
    est.reset(np.zeros((4, 6)))
    rng = np.random.default_rng(seed)
    s = plant.reset()
    est.update(s, None)
    for _ in range(n):
        u = rng.uniform(-0.5, 0.5, size=6)
        s = plant.step(u)
        est.update(s, u)
    return float(np.linalg.norm(est.J - J) / np.linalg.norm(J))


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("broyden", {"alpha": 0.5}),
        ("rls", {"forgetting": 0.99}),
        ("kalman", {"process_var": 1e-4, "meas_var": 1e-2}),
        ("paper", {"lambda2": 12.0, "k2": 0.0, "eta2_max": 0.0}),
    ],
)
def test_learners_converge_on_linear_plant(name: str, params: dict) -> None:
    assert exciting_run(name, **params) < 1e-2


def test_paper_law_with_sliding_terms_converges_more_slowly() -> None:
    """A measured result: the k2 sigma2 and robust terms slow learning versus Broyden."""
    plain = exciting_run("paper", lambda2=15.0, k2=0.0, eta2_max=0.0)
    full_600 = exciting_run("paper", lambda2=15.0)
    full_3000 = exciting_run("paper", n=3000, lambda2=15.0)
    assert full_3000 < full_600 < 0.2
    assert plain < full_3000


@pytest.mark.parametrize("name", ["paper", "broyden"])
def test_rank_one_update(name: str) -> None:
    rng = np.random.default_rng(1)
    est = make_estimator(name, 5, 6, dt=DT)
    J0 = rng.normal(size=(5, 6))
    est.reset(J0)
    est.update(rng.normal(size=5), None)
    u = rng.normal(size=6)
    est.update(rng.normal(size=5), u)
    dJ = est.J - J0
    assert np.linalg.matrix_rank(dJ, tol=1e-10) == 1
    w = rng.normal(size=6)
    w -= (w @ u) / (u @ u) * u  # orthogonal to u
    np.testing.assert_allclose(dJ @ w, 0, atol=1e-12)


def test_broyden_gain_one_secant() -> None:
    rng = np.random.default_rng(2)
    est = make_estimator("broyden", 4, 6, dt=DT, alpha=1.0)
    est.reset(rng.normal(size=(4, 6)))
    s0, s1, u = rng.normal(size=4), rng.normal(size=4), rng.normal(size=6)
    est.update(s0, None)
    est.update(s1, u)
    np.testing.assert_allclose(est.J @ (u * DT), s1 - s0, atol=1e-12)


def test_paper_law_without_robust_term_is_broyden() -> None:
    rng = np.random.default_rng(3)
    J0 = rng.normal(size=(3, 6))
    a = make_estimator("paper", 3, 6, dt=DT, lambda2=6.0, k2=0.0, eta2_max=0.0)
    b = make_estimator("broyden", 3, 6, dt=DT, alpha=6.0 * DT)
    for e in (a, b):
        e.reset(J0)
    s = rng.normal(size=3)
    a.update(s, None)
    b.update(s, None)
    for _ in range(20):
        s, u = rng.normal(size=3), rng.normal(size=6)
        a.update(s, u)
        b.update(s, u)
    np.testing.assert_allclose(a.J, b.J, atol=1e-12)


def test_paper_sigma2_starts_at_zero() -> None:
    est = make_estimator("paper", 3, 6, dt=DT)
    est.reset(np.zeros((3, 6)))
    est.update(np.zeros(3), None)
    est.update(np.ones(3), np.ones(6))
    assert np.all(est.sigma2 == 0.0)


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_deadzone_leaves_everything_unchanged(name: str) -> None:
    rng = np.random.default_rng(4)
    est = make_estimator(name, 3, 6, dt=DT, deadzone=0.01)
    J0 = rng.normal(size=(3, 6))
    est.reset(J0)
    est.update(rng.normal(size=3), None)
    before = {k: np.copy(v) for k, v in vars(est).items() if isinstance(v, np.ndarray | float)}
    info = est.update(rng.normal(size=3), np.full(6, 0.001))
    assert info.reason == "deadzone" and not info.updated
    np.testing.assert_array_equal(est.J, J0)
    for k, v in before.items():
        if k != "_s_prev":
            np.testing.assert_array_equal(getattr(est, k), v)


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
@settings(max_examples=60, deadline=None)
@given(
    s=arrays(np.float64, 3, elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
    u=arrays(np.float64, 6, elements=st.floats(allow_nan=True, allow_infinity=True, width=64)),
)
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fuzz_update_keeps_estimate_finite(name: str, s: np.ndarray, u: np.ndarray) -> None:
    est = make_estimator(name, 3, 6, dt=DT, frobenius_cap=100.0)
    est.reset(np.ones((3, 6)))
    est.update(np.zeros(3), None)
    est.update(s, u)
    assert np.all(np.isfinite(est.J))
    assert np.linalg.norm(est.J) <= 100.0 * (1 + 1e-12)


def test_frobenius_cap() -> None:
    est = make_estimator("broyden", 2, 2, dt=DT, alpha=1.0, frobenius_cap=5.0)
    est.reset(np.zeros((2, 2)))
    est.update(np.zeros(2), None)
    info = est.update(np.array([100.0, 0.0]), np.array([1.0, 0.0]))
    assert info.reason == "capped"
    assert np.linalg.norm(est.J) == pytest.approx(5.0)


def test_rls_trace_bound_without_excitation() -> None:
    est = make_estimator("rls", 2, 3, dt=DT, forgetting=0.9, trace_max=50.0, deadzone=0.0)
    est.reset(np.zeros((2, 3)))
    est.update(np.zeros(2), None)
    for _ in range(500):
        est.update(np.zeros(2), np.array([1e-6, 0.0, 0.0]))
    assert np.trace(est.P) <= 50.0 + 1e-9


def test_explore_jacobian_linear_exact_and_returns_home() -> None:
    J = well_conditioned(4, 6, seed=5)
    plant = LinearPlant(J, np.ones(4), DT)
    lo, hi = -np.full(6, 0.3), np.full(6, 0.5)
    J0 = explore_jacobian(lambda u, t: plant.step(u, t), plant.measure, lo, hi)
    np.testing.assert_allclose(J0, J, atol=1e-12)
    np.testing.assert_allclose(plant.measure(), np.ones(4), atol=1e-12)


def test_explore_jacobian_nonlinear_close() -> None:
    plant = NonlinearPlant(6, 6, dt=DT, seed=1)
    J0 = explore_jacobian(
        lambda u, t: plant.step(u, t), plant.measure, -np.full(6, 0.2), np.full(6, 0.2)
    )
    J = plant.jacobian()
    assert np.linalg.norm(J0 - J) / np.linalg.norm(J) < 1e-3


def test_bad_configuration() -> None:
    with pytest.raises(ConfigError, match="unknown estimator 'newton'"):
        make_estimator("newton", 3, 6, dt=DT)
    with pytest.raises(ConfigError, match="alpha must be in"):
        make_estimator("broyden", 3, 6, dt=DT, alpha=2.0)
    with pytest.raises(ConfigError, match="bad parameters"):
        make_estimator("rls", 3, 6, dt=DT, alpha=0.5)
    with pytest.raises(ConfigError, match="dt must be finite and > 0"):
        make_estimator("kalman", 3, 6, dt=0.0)
    est = make_estimator("broyden", 3, 6, dt=DT)
    with pytest.raises(ShapeError, match=r"J0 must have shape \(3, 6\)"):
        est.reset(np.zeros((6, 3)))
