"""The estimators fit the feature noise they are told: the "auto" window, the offline score,
the sliding least-squares reference."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, well_conditioned

from shapeservo.errors import ConfigError
from shapeservo.estimation import make_estimator
from shapeservo.estimation.offline import one_step_error, one_step_predictions


def drive(seed: int, n: int = 900, p: int = 6, q: int = 6) -> tuple:
    """A linear plant moved by inputs whose speed changes every second over 1.5 decades
    (slow stretches are where noise matters), still one second in four."""
    rng = np.random.default_rng(seed)
    J = well_conditioned(p, q, seed=seed)
    U = np.zeros((n, q))
    for k in range(n):
        if k % 30 == 0:
            d = rng.normal(size=q)
            d *= 10.0 ** rng.uniform(-1.5, 0.0) * 0.3 / np.linalg.norm(d)
        if (k // 30) % 4 != 3:
            U[k] = d + 0.02 * rng.normal(size=q) * np.linalg.norm(d)
    S = np.vstack([np.zeros(p), np.cumsum(DT * U[:-1] @ J.T, axis=0)])
    return J, S, U


def noisy(S: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    return S + np.random.default_rng(seed).normal(0.0, sigma, S.shape)


def test_offline_score_is_one_for_no_change_and_zero_for_the_truth() -> None:
    J, S, U = drive(0)
    fixed = make_estimator("fixed", 6, 6, dt=DT)
    assert one_step_error(fixed, S, U, J) == pytest.approx(0.0, abs=1e-12)
    assert one_step_error(fixed, S, U, np.zeros_like(J)) == pytest.approx(1.0)
    pred = one_step_predictions(fixed, S, U, J)
    assert pred.shape == (len(S) - 1, 6)
    with pytest.raises(ConfigError, match="columns"):
        one_step_error(fixed, S[:, :4], U, J)


def test_auto_window_without_noise_is_the_frame_to_frame_pairing() -> None:
    J, S, U = drive(1)
    J0 = J + 0.3 * np.random.default_rng(1).normal(size=J.shape) * np.abs(J).mean()
    auto = make_estimator("paper", 6, 6, dt=DT, window="auto")
    one = make_estimator("paper", 6, 6, dt=DT, window=1)
    assert auto.auto_window
    np.testing.assert_array_equal(
        one_step_predictions(auto, S, U, J0), one_step_predictions(one, S, U, J0)
    )
    assert auto.diagnostics()["window"] == 1.0


def test_auto_window_grows_as_the_motion_slows_against_the_noise() -> None:
    J = well_conditioned(6, 6, seed=2)
    est = make_estimator("broyden", 6, 6, dt=DT, feature_noise=0.5, window="auto", window_max=8)
    est.reset(J)
    s = np.zeros(6)
    est.update(s, None)
    chosen = []
    for speed in (0.3, 0.3, 0.3, 0.003, 0.003, 0.003, 0.003, 0.003, 0.003, 0.003, 0.003):
        u = np.full(6, speed / np.sqrt(6))
        s = s + DT * J @ u
        est.update(s, u)
        chosen.append(est.diagnostics()["window"])
        need = 3.0 * np.sqrt(2 * 6 * 0.5**2) / (DT * np.linalg.norm(J @ u))
        assert est.last_window == min(8, max(1, int(np.ceil(need))), len(chosen))
    assert chosen[0] == 1 and chosen[-1] == 8


@pytest.mark.parametrize("name", ["paper", "kalman"])
def test_auto_window_fits_clean_and_noisy_features(name: str) -> None:
    """Over 5 drives: without noise "auto" predicts as well as 1 frame (better than 5);
    with noise it beats 1 frame and is no worse than 5 (within 5 %) on average."""
    res: dict[str, list[float]] = {"auto": [], "1": [], "5": []}
    res_noisy: dict[str, list[float]] = {"auto": [], "1": [], "5": []}
    for seed in range(5):
        J, S, U = drive(10 + seed)
        J0 = J * (1.0 + 0.3 * np.random.default_rng(seed).normal(size=J.shape))
        Sn = noisy(S, 0.05, seed)
        for key, kw in (("auto", {"window": "auto"}), ("1", {"window": 1}), ("5", {"window": 5})):
            est = make_estimator(name, 6, 6, dt=DT, **kw)
            res[key].append(one_step_error(est, S, U, J0, skip=30))
            est = make_estimator(name, 6, 6, dt=DT, feature_noise=0.05, **kw)
            res_noisy[key].append(one_step_error(est, Sn, U, J0, s_true=S, skip=30))
    clean = {k: float(np.mean(v)) for k, v in res.items()}
    dirty = {k: float(np.mean(v)) for k, v in res_noisy.items()}
    assert clean["auto"] == pytest.approx(clean["1"]) and clean["auto"] < clean["5"], clean
    assert dirty["auto"] < dirty["1"] and dirty["auto"] <= 1.05 * dirty["5"], dirty


def test_sliding_least_squares_recovers_a_linear_plant_and_forgets() -> None:
    J = well_conditioned(6, 6, seed=3)
    est = make_estimator("sliding-ls", 6, 6, dt=DT, horizon=1.0)
    est.reset(np.zeros_like(J))
    s = np.zeros(6)
    est.update(s, None)
    rng = np.random.default_rng(0)
    for plant in (J, -J):  # then a changed plant: learnt again within the horizon
        for _ in range(40):
            u = rng.uniform(-0.3, 0.3, 6)
            s = s + DT * plant @ u
            est.update(s, u)
        assert np.linalg.norm(est.J - plant) < 1e-2 * np.linalg.norm(plant)  # ridge 1e-3


def test_window_arguments_are_checked() -> None:
    for bad in ({"window": "wide"}, {"window": 0}, {"window_max": 0}, {"window_snr": -1.0}):
        with pytest.raises(ConfigError):
            make_estimator("paper", 6, 6, dt=DT, **bad)
    counts = make_estimator("kalman", 6, 6, dt=DT).counters()
    assert set(counts) >= {"n_updates", "n_deadzone", "n_rejected", "n_noise", "n_floored"}
