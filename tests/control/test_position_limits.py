"""Joint-position limits inside the controller, and the executed input fed back to it."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, make_smc, well_conditioned
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError
from shapeservo.joint_limits import PositionLimits, position_box
from shapeservo.loop import limit_position
from shapeservo.plants import LinearPlant, NonlinearPlant

LIM = 0.3
Q_MIN, Q_MAX = np.full(6, -LIM), np.full(6, LIM)
U_MAX = np.full(6, 0.3)
U_MIN = -0.8 * U_MAX


def test_anti_windup_integrates_the_executed_input() -> None:
    """A safety rule after the controller changes u: the integral must use what ran."""
    J = well_conditioned(6, 6, seed=3)
    ctl = make_smc(lim=0.2, saturation="erf-vector", eps1=1.0, eta1_max=0.0)
    plant = LinearPlant(J, np.zeros(6), DT)
    s_d = np.full(6, 5.0)
    ctl.reset(plant.measure(), s_d, J)
    done = np.zeros(6)  # sum over finished periods of dt (e1 - J (u_executed - v))
    u_exec = np.zeros(6)
    for k in range(120):
        s = plant.measure()
        out = ctl.step(s, u_applied=u_exec)
        if k > 0:
            np.testing.assert_array_equal(ctl.u_executed, u_exec)
        e1 = s - s_d
        # after step k the integral holds the finished periods plus this one's returned u
        np.testing.assert_allclose(
            ctl.I1, done + DT * (e1 - J @ (out.u - out.v)), rtol=1e-10, atol=1e-12
        )
        u_exec = out.u.copy()
        u_exec[0] *= 0.5  # the "arm" only executes half of joint 0's command
        u_exec[3] = 0.0  # and holds joint 3
        done = done + DT * (e1 - J @ (u_exec - out.v))
        plant.step(u_exec)


def _box(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi, _, _ = position_box(q, Q_MIN, Q_MAX, -U_MIN, U_MAX, DT, 0.02, 0.15)
    return lo, hi


@pytest.mark.parametrize("name", ["smc", "smc-erf-joint", "smc-scaled", "classic", "mpc"])
@settings(max_examples=30, deadline=None)
@given(
    frac=arrays(np.float64, 6, elements=st.floats(0, 1)),
    e=arrays(np.float64, 6, elements=st.floats(-50, 50)),
    seed=st.integers(0, 5),
)
def test_output_inside_the_position_box(
    name: str, frac: np.ndarray, e: np.ndarray, seed: int
) -> None:
    q = Q_MIN + frac * (Q_MAX - Q_MIN)
    ctl = make_controller(
        name,
        n_features=6,
        n_joints=6,
        dt=DT,
        u_min=tuple(U_MIN),
        u_max=tuple(U_MAX),
        estimator="fixed",
    )
    ctl.set_position_limits(PositionLimits.of(Q_MIN, Q_MAX))
    J = well_conditioned(6, 6, seed=seed)
    ctl.reset(np.zeros(6), -e, J)
    out = ctl.step(np.zeros(6), q=q)
    lo, hi = _box(q)
    assert not out.fault
    assert np.all(out.u >= lo - 1e-12) and np.all(out.u <= hi + 1e-12)
    assert np.all(out.u >= U_MIN) and np.all(out.u <= U_MAX)


def test_position_limits_must_match_the_joints() -> None:
    ctl = make_smc()
    with pytest.raises(ConfigError, match="6"):
        ctl.set_position_limits(PositionLimits.of([-1.0] * 5, [1.0] * 5))
    with pytest.raises(ConfigError, match="q_min < q_max"):
        PositionLimits.of([1.0] * 6, [-1.0] * 6)


def _episode(seed: int, inside: bool, name: str = "smc", T: float = 20.0) -> tuple[float, float]:
    """NonlinearPlant with tight position limits and a rough J0 (learnt online).

    ``inside``: the controller knows the limits and the joint positions; otherwise (the
    behaviour before) the loop's rule scaled each joint's speed down after the controller.
    Returns (final, initial) feature error.
    """
    rng = np.random.default_rng(seed + 100)
    q0 = rng.uniform(-LIM + 0.05, LIM - 0.05, 6)
    plant = NonlinearPlant(6, 6, DT, seed=seed, nonlinearity=1.0, q0=q0)
    s_d = plant.features(rng.uniform(-LIM + 0.05, LIM - 0.05, 6))
    s0 = plant.reset()
    ctl = make_controller(
        name if inside else "smc-erf-joint",
        n_features=6,
        n_joints=6,
        dt=DT,
        u_min=tuple(U_MIN),
        u_max=tuple(U_MAX),
        estimator="paper",
        controller_params={"eps1": 1.0},
        estimator_params={"window": 1},  # the frame-to-frame pairing
    )
    if inside:
        ctl.set_position_limits(PositionLimits.of(Q_MIN, Q_MAX))
    J = plant.jacobian()
    J0 = J + 0.6 * np.linalg.norm(J) / 6 * np.random.default_rng(seed).normal(size=(6, 6))
    ctl.reset(s0, s_d, J0)
    u, s = np.zeros(6), s0
    for _ in range(round(T / DT)):
        out = ctl.step(s, u_applied=u, q=plant.qpos)
        if inside:
            u = limit_position(out.u, plant.qpos, Q_MIN, Q_MAX, DT, 0.02, 0.15, U_MIN, U_MAX)
            assert np.array_equal(u, out.u)  # planned inside the box: the rule changes nothing
        else:
            u = limit_position(out.u, plant.qpos, Q_MIN, Q_MAX, DT, 0.02, 0.15)
        s = plant.step(u)
        assert np.all(plant.qpos <= Q_MAX - 0.02 + 1e-12)
        assert np.all(plant.qpos >= Q_MIN + 0.02 - 1e-12)
    return float(np.linalg.norm(s - s_d)), float(np.linalg.norm(s0 - s_d))


def test_stall_at_a_limit_is_escaped() -> None:
    """Seed 53 (of 60 drawn): per-joint erf + scaling after the controller stalls at a
    position limit with a reachable target (error ~11.6 of 13.9 at 10 s and at 20 s); with
    the limits inside the controller it converges."""
    before, e0 = _episode(53, inside=False)
    assert before > 0.5 * e0
    after, _ = _episode(53, inside=True)
    assert after < 1e-2 * e0


@pytest.mark.parametrize("seed", [0, 7])
def test_limits_inside_the_controller_converge_on_ordinary_targets(seed: int) -> None:
    final, e0 = _episode(seed, inside=True)
    assert final < 1e-2 * e0
