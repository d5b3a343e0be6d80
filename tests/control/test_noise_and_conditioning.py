"""Noise-aware Jacobian updates, the conditioning guard and adaptive exploration."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, make_smc, well_conditioned

from shapeservo.errors import ConfigError
from shapeservo.estimation import explore_jacobian, make_estimator
from shapeservo.plants import LinearPlant


def test_feature_noise_validation() -> None:
    est = make_estimator("broyden", 3, 6, dt=DT)
    est.set_feature_noise(0.5)
    np.testing.assert_array_equal(est.feature_noise, [0.5] * 3)
    for bad in (-1.0, [1.0, 2.0], np.nan):
        with pytest.raises(ConfigError, match="feature_noise"):
            est.set_feature_noise(bad)
    with pytest.raises(ConfigError, match="cond_max"):
        make_estimator("broyden", 3, 6, dt=DT, cond_max=0.5)


def test_update_below_the_noise_is_skipped_and_the_rest_is_shrunk() -> None:
    J = well_conditioned(3, 6, seed=1)
    u = np.array([0.01, 0, 0, 0, 0, 0])
    y = J @ u + np.array([1.0, -1.0, 0.5])  # measured rate with a model error
    a = make_estimator("broyden", 3, 6, dt=DT, alpha=1.0, deadzone=0.0)
    b = make_estimator("broyden", 3, 6, dt=DT, alpha=1.0, deadzone=0.0, noise_snr=1.0)
    for est in (a, b):
        est.reset(J)
        est.update(np.zeros(3), None)
    s1 = DT * y
    # the signal J u dt is ~1e-3 feature units: far below noise of 0.1 -> skipped
    b.set_feature_noise(0.1)
    assert b.update(s1, u).reason == "noise"
    np.testing.assert_array_equal(b.J, J)
    assert b.n_noise == 1
    # with tiny noise the update is (almost) the plain one, shrunk by snr^2 / (1 + snr^2)
    c = make_estimator("broyden", 3, 6, dt=DT, alpha=1.0, deadzone=0.0, feature_noise=1e-6)
    c.reset(J)
    c.update(np.zeros(3), None)
    assert a.update(s1, u).updated and c.update(s1, u).updated
    np.testing.assert_allclose(c.J, a.J, rtol=1e-6)
    d = make_estimator("broyden", 3, 6, dt=DT, alpha=1.0, deadzone=0.0, feature_noise=3e-4)
    d.reset(J)
    d.update(np.zeros(3), None)
    d.update(s1, u)
    step_a, step_d = np.linalg.norm(a.J - J), np.linalg.norm(d.J - J)
    assert 0.0 < step_d < step_a


def test_noise_weighting_learns_better_under_noise() -> None:
    """Broyden on a linear plant with 0.5 feature-unit noise: weighting helps."""
    rng_j = np.random.default_rng(0)
    J = well_conditioned(6, 6, seed=2, scale=300.0)
    J0 = J + 60.0 * rng_j.normal(size=J.shape)
    errs = {}
    for name, sigma in (("plain", 0.0), ("weighted", 0.5)):
        rng = np.random.default_rng(1)
        est = make_estimator(
            "broyden", 6, 6, dt=DT, alpha=0.3, deadzone=0.003, window=5, feature_noise=sigma
        )
        est.reset(J0)
        plant = LinearPlant(J, np.zeros(6), DT)
        est.update(plant.measure() + 0.5 * rng.normal(size=6), None)
        for k in range(900):
            u = 0.05 * np.sin(0.3 * k * np.arange(1, 7) * DT + np.arange(6)) * (k % 90 < 60)
            plant.step(u)
            est.update(plant.measure() + 0.5 * rng.normal(size=6), u)
        errs[name] = np.linalg.norm(est.J - J) / np.linalg.norm(J)
    assert errs["weighted"] < errs["plain"]


def test_floor_singular_values_keeps_directions() -> None:
    est = make_estimator("fixed", 3, 3, dt=DT, cond_max=100.0)
    U, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    J = U @ np.diag([10.0, 1.0, 1e-5]) @ U.T
    est.reset(J)
    assert est.floor_singular_values() == pytest.approx(1e6)
    s = np.linalg.svd(est.J, compute_uv=False)
    np.testing.assert_allclose(s, [10.0, 1.0, 0.1])
    np.testing.assert_allclose(est.J @ U[:, 0], 10.0 * U[:, 0], atol=1e-12)


def test_controller_guard_floors_a_runaway_estimate() -> None:
    ctl = make_smc(p=3, q=3, estimator="fixed")
    ctl.estimator.cond_max = 100.0
    J = np.diag([10.0, 1.0, 1e-6])
    ctl.reset(np.zeros(3), np.ones(3), J)
    out = ctl.step(np.zeros(3))
    assert out.estimator == "floored" and out.cond == pytest.approx(100.0)
    assert ctl.estimator.n_floored == 1
    assert ctl.step(np.zeros(3)).estimator != "floored"  # floored once, it stays usable


def test_adaptive_exploration_scales_the_weak_columns() -> None:
    J = well_conditioned(4, 6, seed=5) * np.array([1, 1, 1, 1, 0.02, 50])  # weak and strong
    lo, hi = -np.full(6, 0.3), np.full(6, 0.5)
    moves: list[np.ndarray] = []

    def run(target: float | None) -> np.ndarray:
        plant = LinearPlant(J, np.ones(4), DT)
        moves.clear()

        def apply(u: np.ndarray, t: float) -> None:
            moves.append(u.copy())
            plant.step(u, t)

        J0 = explore_jacobian(apply, plant.measure, lo, hi, duration=0.2, target_response=target)
        np.testing.assert_allclose(plant.measure(), np.ones(4), atol=1e-9)  # back home
        return J0

    np.testing.assert_allclose(run(None), J, atol=1e-9)
    assert len(moves) == 18  # three moves per joint
    resp = np.linalg.norm(J, axis=0) * 2 * 0.3 * 0.3 * 0.2
    target = float(np.median(resp))
    np.testing.assert_allclose(run(target), J, atol=1e-9)
    # distinct speeds of each joint, in the order they were used
    speeds = {j: list(dict.fromkeys(abs(m[j]) for m in moves if m[j] != 0.0)) for j in range(6)}
    assert len(speeds[4]) == 2 and speeds[4][1] > speeds[4][0]  # weak column: faster again
    assert len(speeds[5]) == 2 and speeds[5][1] < speeds[5][0]  # strong column: slower
    assert all(len(speeds[j]) == 1 for j in range(4))
    assert max(max(v) for v in speeds.values()) <= 0.3 + 1e-12
