"""The integral SMC: exact properties from paper-notes section 8."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from ctl_helpers import DT, make_smc, well_conditioned
from hypothesis import given, settings
from hypothesis import strategies as st

from shapeservo.control import ChatteringWarning, IntegralSMC, SMCConfig
from shapeservo.errors import ConfigError, ShapeError
from shapeservo.estimation import make_estimator
from shapeservo.plants import LinearPlant, NonlinearPlant
from shapeservo.robust import LEMMA1_DELTA, adaptive_gain_step, phi, robust_term


def run_linear(ctl: IntegralSMC, J: np.ndarray, s0: np.ndarray, n: int, d=None):
    plant = LinearPlant(J, s0, DT, disturbance=d)
    ctl.reset(s0, np.zeros(J.shape[0]), J)
    s = plant.reset()
    errs, sig, us = [s.copy()], [], []
    for _ in range(n):
        out = ctl.step(s)
        assert not out.fault
        us.append(out.u)
        sig.append(ctl.sigma1.copy())
        s = plant.step(out.u)
        errs.append(s.copy())
    return np.array(errs), np.array(sig), np.array(us)


def test_linear_plant_known_jacobian_is_exact() -> None:
    J = well_conditioned(6, 6)
    s0 = np.random.default_rng(3).normal(size=6)
    ctl = make_smc()
    e, sig, _ = run_linear(ctl, J, s0, 100)
    assert np.abs(sig).max() < 1e-13
    k = np.arange(101)[:, None]
    np.testing.assert_allclose(e, s0 * (1 - DT) ** k, atol=1e-13)


def test_zero_initial_jacobian_is_refused() -> None:
    # J0 = 0 has a zero pseudo-inverse: u = 0 forever, without any fault; refuse it
    ctl = make_smc()
    with pytest.raises(ShapeError, match="J0 is all zeros"):
        ctl.reset(np.ones(6), np.zeros(6), np.zeros((6, 6)))


def test_p_smaller_than_q() -> None:
    J = well_conditioned(3, 6, seed=2)
    s0 = np.array([1.0, -2.0, 0.5])
    e, sig, _ = run_linear(make_smc(p=3), J, s0, 60)
    assert np.abs(sig).max() < 1e-13
    np.testing.assert_allclose(e[-1], s0 * (1 - DT) ** 60, atol=1e-13)


def test_start_at_goal_gives_zero() -> None:
    ctl = make_smc(saturation="erf")
    J = well_conditioned(6, 6)
    s = np.ones(6)
    ctl.reset(s, s, J)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(10):
            out = ctl.step(s)
            assert np.all(out.u == 0.0) and not out.fault
            assert np.all(np.isfinite(ctl.theta1))


def test_constant_disturbance_rejected() -> None:
    J = well_conditioned(6, 6)
    s0 = np.ones(6)
    d = np.array([0.5, -0.3, 0.2, 0.0, 0.1, -0.4])
    e, _, _ = run_linear(make_smc(eta1_max=1.0), J, s0, 900, d=d)
    assert np.linalg.norm(e[-1]) < 1e-3 * np.linalg.norm(s0)


def test_lemma1_bound_and_tightness() -> None:
    eps = 0.3
    x = np.linspace(-10, 10, 200001)
    gap = np.abs(x) - x * np.tanh(x / eps)
    assert gap.min() >= 0.0
    assert gap.max() <= LEMMA1_DELTA * eps + 1e-15
    assert gap.max() == pytest.approx(LEMMA1_DELTA * eps, rel=1e-6)
    assert abs(x[np.argmax(gap)]) == pytest.approx(0.639 * eps, rel=2e-3)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=6),
    st.floats(0, 100, allow_subnormal=False),
    st.floats(1e-3, 10),
)
def test_robust_term_bounded(sigma: list[float], eta: float, eps: float) -> None:
    th = robust_term(np.array(sigma), eta, eps)
    assert np.all(np.isfinite(th))
    # relative to eta: for eta ~ 1e-158 the squares inside norm() are subnormal and lose digits
    assert (eta == 0.0 and np.all(th == 0.0)) or np.linalg.norm(th / eta) <= 1 + 1e-12


def test_robust_term_zero_at_zero() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.all(robust_term(np.zeros(4), 5.0, 0.1) == 0.0)
        assert phi(0.0, 0.1) == pytest.approx(10.0)
    # continuity of phi across the series switch
    eps = 0.2
    r = 1e-8 * eps
    assert phi(r * 1.0001, eps) == pytest.approx(phi(r * 0.9999, eps), rel=1e-9)


def test_adaptive_gain_exact_discretisation() -> None:
    gamma, eps, dt, r = 0.5, 0.05, 0.1, 0.3
    drive = np.tanh(r / eps) * r
    eta = 0.0
    for k in range(1, 40):
        eta = adaptive_gain_step(eta, r, gamma, eps, dt, 1e9)
        exact = drive / gamma * (1 - np.exp(-gamma * dt * k))
        assert eta == pytest.approx(exact, rel=1e-12)
    assert adaptive_gain_step(5.0, 10.0, gamma, eps, dt, 2.0) == 2.0


def overshoot_and_time(anti_windup: bool) -> tuple[float, float]:
    J = well_conditioned(6, 6, seed=4, scale=1.0)
    s0 = np.full(6, 2.0)
    # heavy saturation: the unconstrained command is ~10x the limit
    cfg = SMCConfig(u_min=(-0.05,) * 6, u_max=(0.08,) * 6, dt=DT, anti_windup=anti_windup)
    ctl = IntegralSMC(cfg, make_estimator("fixed", 6, 6, dt=DT))
    plant = LinearPlant(J, s0, DT)
    ctl.reset(s0, np.zeros(6), J)
    s = plant.reset()
    proj = []
    for _ in range(3000):
        out = ctl.step(s)
        s = plant.step(out.u)
        proj.append(float(s @ s0) / float(s0 @ s0))
    proj_a = np.array(proj)
    overshoot = max(0.0, -proj_a.min())
    settled = np.nonzero(np.abs(proj_a) > 0.02)[0]
    return overshoot, (settled[-1] + 1) * DT if settled.size else 0.0


def test_anti_windup_reduces_overshoot() -> None:
    os_aw, t_aw = overshoot_and_time(True)
    os_paper, t_paper = overshoot_and_time(False)
    assert os_aw < os_paper
    assert os_aw < 0.05
    assert t_aw < t_paper


def test_chattering_warning_and_condition() -> None:
    with pytest.warns(ChatteringWarning, match="chatter"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), dt=DT, eta1_max=10.0, eps1=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cfg = SMCConfig(u_min=(-1.0,), u_max=(1.0,), dt=DT)
    assert cfg.chattering_number <= 1.0


def total_variation(eta1_max: float, eps1: float) -> float:
    J = well_conditioned(6, 6, seed=5)
    s0 = np.ones(6)
    d = np.full(6, 0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ChatteringWarning)
        ctl = make_smc(
            lim=1.0, saturation="erf", eta1_max=eta1_max, eta1_0=eta1_max, eps1=eps1, gamma1=0.0
        )
    _, _, us = run_linear(ctl, J, s0, 600, d=d)
    return float(np.abs(np.diff(us[300:], axis=0)).sum())


def test_no_chattering_when_condition_holds() -> None:
    calm = total_variation(eta1_max=1.0, eps1=0.05)  # dt (k1 + eta/eps) = 0.7
    wild = total_variation(eta1_max=20.0, eps1=0.05)  # = 13.4
    assert calm < 1e-3
    assert wild > 100 * calm


def test_invalid_inputs_raise_clear_errors() -> None:
    with pytest.raises(ShapeError, match="p <= q"):
        make_smc(p=7, q=6)
    ctl = make_smc()
    J = well_conditioned(6, 6)
    with pytest.raises(ShapeError, match="s0 must have length 6"):
        ctl.reset(np.ones(5), np.zeros(6), J)
    with pytest.raises(ShapeError, match="s_d must be finite"):
        ctl.reset(np.ones(6), np.full(6, np.nan), J)
    with pytest.raises(ShapeError, match="J0 must have shape"):
        ctl.reset(np.ones(6), np.zeros(6), J[:5])
    with pytest.raises(ValueError, match="u_min"):
        SMCConfig(u_min=(0.1,) * 6, u_max=(1.0,) * 6)
    # an integer too large for a float (a JSON or YAML 10**400) is one clear error
    for bad in (10**400, "x", 1.5):
        with pytest.raises(ConfigError, match="pinv_threshold"):
            SMCConfig(u_min=(-1.0,) * 6, u_max=(1.0,) * 6, pinv_threshold=bad)


def test_step_never_raises_and_reports_faults() -> None:
    ctl = make_smc(lim=1.0, saturation="erf")
    out = ctl.step(np.ones(6))
    assert out.fault and "reset" in out.reason and np.all(out.u == 0)
    J = well_conditioned(6, 6)
    ctl.reset(np.ones(6), np.zeros(6), J)
    for bad, why in [
        (np.full(6, np.nan), "non-finite"),
        (np.ones(5), "shape"),
        ("abc", "numeric"),
        (np.array([1, 2, np.inf, 0, 0, 0.0]), "non-finite"),
    ]:
        out = ctl.step(bad)
        assert out.fault and why in out.reason
        assert np.all(out.u == 0.0)
    out = ctl.step(np.ones(6))
    assert not out.fault and np.all(np.isfinite(out.u))


def test_closed_loop_nonlinear_plant_estimated_jacobian() -> None:
    """SMC + the paper's law converges on the nonlinear plant under heavy saturation."""
    plant = NonlinearPlant(6, 6, dt=DT, seed=7)
    u_max = np.array([0.15, 0.15, 0.2, 0.25, 0.25, 0.3])
    u_min = -np.array([0.12, 0.2, 0.15, 0.22, 0.3, 0.25])
    cfg = SMCConfig(u_min=tuple(u_min), u_max=tuple(u_max), dt=DT, eps1=0.05)
    est = make_estimator("paper", 6, 6, dt=DT, lambda2=10.0, deadzone=0.005)
    ctl = IntegralSMC(cfg, est)
    q_goal = np.array([1.2, -1.0, 0.8, 1.5, -1.4, 1.0])
    target = plant.features(q_goal)
    s = plant.reset()
    J0 = plant.jacobian() + np.random.default_rng(0).normal(size=(6, 6)) * 1.5
    ctl.reset(s, target, J0)
    e0 = np.linalg.norm(s - target)
    saturated = 0
    n = 600
    for _ in range(n):
        out = ctl.step(s)
        assert not out.fault
        assert np.all(out.u <= u_max) and np.all(out.u >= u_min)
        saturated += bool(np.any(np.abs(out.v) > np.where(out.v >= 0, u_max, -u_min)))
        s = plant.step(out.u)
    assert np.linalg.norm(s - target) < 1e-3 * e0
    assert saturated / n > 0.25


def test_k1_acts_only_on_the_model_error() -> None:
    """With anti-windup sigma1' = -k1 sigma1 + Theta1 + delta (the fourth round of issue 22,
    docs/robustness.md): with the exact model sigma1 stays 0 even with every step saturated,
    whatever k1; with a constant model error delta it settles at delta / k1, so k1 is the
    gain of the model-error feedback, not of the error's tail."""
    J = well_conditioned(6, 6, seed=2)
    s0 = 20.0 * np.random.default_rng(4).normal(size=6)
    for k1 in (0.5, 1.0, 2.0):
        _, sig, us = run_linear(make_smc(lim=0.05, k1=k1, lambda1=2.0), J, s0, 60)
        assert np.all(np.abs(us).max(axis=1) >= 0.05 - 1e-12)  # saturated every step
        assert np.abs(sig).max() < 1e-9
    d = np.full(6, 0.3)  # feature units / s the model does not know
    settled = {}
    for k1 in (0.5, 2.0):  # without the robust term (eta1_max = 0): sigma1 -> delta / k1
        _, sig, _ = run_linear(make_smc(k1=k1, lambda1=2.0, eta1_max=0.0), J, s0, 600, d=d)
        settled[k1] = np.linalg.norm(sig[-1])
        assert settled[k1] == pytest.approx(np.linalg.norm(d) / k1, rel=0.1)
    assert settled[0.5] > 3.0 * settled[2.0]
