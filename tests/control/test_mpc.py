"""The MPC baseline: convergence on a linear plant, hard limits, active constraints, failures."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, well_conditioned
from scipy.optimize import minimize

from shapeservo.control import make_controller
from shapeservo.control.mpc import MPCConfig, MPCController
from shapeservo.errors import ConfigError
from shapeservo.estimation import make_estimator
from shapeservo.plants import LinearPlant

U_MIN = np.array([-0.05, -0.07, -0.06, -0.1, -0.14, -0.12])
U_MAX = np.array([0.06, 0.06, 0.08, 0.12, 0.12, 0.15])


def make_mpc(estimator: str = "fixed", lim: tuple = (U_MIN, U_MAX), **kw: object) -> MPCController:
    cfg = MPCConfig(u_min=tuple(lim[0]), u_max=tuple(lim[1]), dt=DT, **kw)
    return MPCController(cfg, make_estimator(estimator, 6, 6, dt=DT))


def reference_u0(
    ctl: MPCController, J: np.ndarray, e0: np.ndarray, u_prev: np.ndarray
) -> np.ndarray:
    """The same QP solved independently: condensed cost, L-BFGS-B with the box as bounds."""
    c = ctl.config
    N, q = c.horizon, ctl.q
    w = np.ones(N)
    w[-1] = c.terminal_weight

    def cost(x: np.ndarray) -> tuple[float, np.ndarray]:
        U = x.reshape(N, q)
        E = e0 + np.cumsum(c.dt * U @ J.T, axis=0)
        dU = np.diff(np.vstack([u_prev, U]), axis=0)
        f = 0.5 * (
            c.q_weight * np.sum(w[:, None] * E**2)
            + c.r_weight * np.sum(U**2)
            + c.rate_weight * np.sum(dU**2)
        )
        gE = c.q_weight * w[:, None] * E  # dF/dE_i
        gU = c.dt * np.cumsum(gE[::-1], axis=0)[::-1] @ J  # E_i depends on U_j, j <= i
        gU += c.r_weight * U
        gD = c.rate_weight * dU
        gU += gD
        gU[:-1] -= gD[1:]
        return float(f), gU.ravel()

    bounds = list(zip(np.tile(ctl.u_min, N), np.tile(ctl.u_max, N), strict=True))
    res = minimize(
        cost, np.zeros(N * q), jac=True, method="L-BFGS-B", bounds=bounds,
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 20000},
    )  # fmt: skip
    return res.x[:q]


def run_linear(ctl: MPCController, J: np.ndarray, J0: np.ndarray, s0: np.ndarray, n: int):
    plant = LinearPlant(J, s0, DT)
    s = plant.reset()
    ctl.reset(s, np.zeros(6), J0)
    us, errs = [], [np.linalg.norm(s)]
    for _ in range(n):
        out = ctl.step(s)
        assert not out.fault
        us.append(out.u)
        s = plant.step(out.u)
        errs.append(np.linalg.norm(s))
    return np.array(us), np.array(errs)


def test_known_jacobian_converges_and_respects_limits() -> None:
    J = well_conditioned(6, 6, scale=50.0)
    s0 = np.array([10.0, -5.0, 3.0, 8.0, -2.0, 6.0])
    ctl = make_mpc()
    us, errs = run_linear(ctl, J, J, s0, 300)
    assert np.all(us <= U_MAX) and np.all(us >= U_MIN)
    assert errs[-1] < 1e-6 * errs[0]
    assert ctl.n_solver_failures == 0
    # saturated at the start (large error), not at the end
    at_limit = np.isclose(us, U_MAX, atol=1e-7) | np.isclose(us, U_MIN, atol=1e-7)
    assert at_limit[0].any()
    assert not at_limit[-50:].any()


def test_broyden_from_a_wrong_jacobian_converges() -> None:
    J = well_conditioned(6, 6, scale=50.0, seed=1)
    J0 = J + 0.2 * np.random.default_rng(2).normal(size=J.shape) * 50.0 / 6
    s0 = np.array([6.0, -4.0, 5.0, 3.0, -2.0, 1.0])
    ctl = make_mpc("broyden")
    us, errs = run_linear(ctl, J, J0, s0, 900)
    assert np.all(us <= U_MAX) and np.all(us >= U_MIN)
    assert errs[-1] < 1e-2 * errs[0]


@pytest.mark.parametrize("scale", [1.0, 200.0])
def test_first_input_is_the_qp_optimum(scale: float) -> None:
    """Small error: interior optimum; large error: constraints active. Both match L-BFGS-B."""
    J = well_conditioned(6, 6, scale=50.0, seed=4)
    e0 = scale * np.random.default_rng(5).normal(size=6) / 10
    u_prev = np.array([0.01, -0.02, 0.0, 0.03, 0.0, -0.01])
    ctl = make_mpc(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, polish=True)
    ctl.reset(e0, np.zeros(6), J)
    ctl.u_prev = u_prev
    ctl.k = 1  # as if one step had run: u_prev is the last applied input
    out = ctl.step(e0, u_applied=u_prev)
    ref = reference_u0(ctl, J, e0, u_prev)
    np.testing.assert_allclose(out.u, ref, atol=2e-5)
    active = np.isclose(out.u, U_MAX, atol=1e-7) | np.isclose(out.u, U_MIN, atol=1e-7)
    if scale == 1.0:
        assert not active.any()
    else:
        assert active.sum() >= 2


def test_asymmetric_limits_are_never_exceeded() -> None:
    rng = np.random.default_rng(7)
    J = well_conditioned(6, 6, scale=30.0, seed=8)
    ctl = make_mpc("broyden")
    ctl.reset(np.zeros(6), np.zeros(6), J)
    for _ in range(200):
        out = ctl.step(rng.normal(size=6) * rng.choice([0.01, 1.0, 1e4]))
        assert np.all(out.u <= U_MAX) and np.all(out.u >= U_MIN)
        assert np.all(np.isfinite(out.u))


def test_jacobian_update_keeps_the_sparsity_pattern() -> None:
    """J_hat with exact zeros at reset, dense later: the in-place A update is right."""
    J_sparse = np.diag(np.full(6, 40.0))
    J_dense = well_conditioned(6, 6, scale=40.0, seed=9)
    e0 = np.array([0.5, -0.2, 0.1, 0.3, 0.0, -0.4])
    a = make_mpc(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    a.reset(e0, np.zeros(6), J_sparse)
    a.estimator._J[:] = J_dense  # the estimator changed J_hat between steps
    b = make_mpc(eps_abs=1e-9, eps_rel=1e-9, max_iter=20000)
    b.reset(e0, np.zeros(6), J_dense)
    np.testing.assert_allclose(a.step(e0).u, b.step(e0).u, atol=1e-7)


def test_start_at_goal_gives_zero() -> None:
    ctl = make_mpc()
    J = well_conditioned(6, 6, scale=20.0)
    ctl.reset(np.ones(6), np.ones(6), J)
    out = ctl.step(np.ones(6))
    np.testing.assert_allclose(out.u, 0.0, atol=1e-8)


class _Failing:
    def __init__(self, inner: object, mode: str) -> None:
        self.inner, self.mode = inner, mode

    def update(self, **kw: object) -> None:
        self.inner.update(**kw)

    def solve(self, **kw: object) -> object:
        if self.mode == "raise":
            raise ValueError("boom")
        res = self.inner.solve(**kw)
        res.info.status_val = 7  # max iterations reached
        return res


@pytest.mark.parametrize("mode", ["raise", "status"])
def test_solver_failure_is_a_clean_zero_command(mode: str) -> None:
    ctl = make_mpc()
    J = well_conditioned(6, 6, scale=20.0)
    ctl.reset(np.ones(6), np.zeros(6), J)
    ctl._solver = _Failing(ctl._solver, mode)
    out = ctl.step(np.ones(6))
    assert not out.fault
    np.testing.assert_array_equal(out.u, np.zeros(6))
    assert ctl.n_solver_failures == 1


def test_factory_builds_mpc_and_validates() -> None:
    ctl = make_controller(
        "mpc", n_features=6, n_joints=6, dt=DT, u_min=tuple(U_MIN), u_max=tuple(U_MAX)
    )
    assert isinstance(ctl, MPCController) and ctl.config.horizon == 10
    assert ctl.config.saturation == "clip"
    assert ctl.horizon_s == pytest.approx(10 * DT)
    with pytest.raises(ConfigError, match="horizon"):
        MPCConfig(u_min=tuple(U_MIN), u_max=tuple(U_MAX), horizon=0)
    with pytest.raises(ConfigError, match="r_weight"):
        MPCConfig(u_min=tuple(U_MIN), u_max=tuple(U_MAX), r_weight=0.0)
    with pytest.raises(ConfigError, match="mpc"):
        make_controller(
            "mpc",
            n_features=6,
            n_joints=6,
            dt=DT,
            u_min=tuple(U_MIN),
            u_max=tuple(U_MAX),
            controller_params={"eps1": 1.0},
        )


def test_predict_matches_the_model() -> None:
    ctl = make_mpc(horizon=4)
    J = well_conditioned(6, 6, scale=20.0)
    ctl.reset(np.zeros(6), np.zeros(6), J)
    U = np.random.default_rng(1).normal(size=(4, 6)) * 0.01
    e0 = np.arange(6.0)
    E = ctl.predict(U, e0)
    np.testing.assert_allclose(E[-1], e0 + DT * J @ U.sum(axis=0))
