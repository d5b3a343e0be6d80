"""Issue 22: the box allocation, the Jacobi pseudo-inverse, the innovation gate (recovery
after a change J_hat cannot explain) and the robust term sized from measured quantities."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT, well_conditioned
from scipy.optimize import lsq_linear

from shapeservo._kernels import damped_pinv_kernel
from shapeservo.control import SMCConfig, make_controller
from shapeservo.control.allocation import allocate, box_lsq, jacobi_pinv
from shapeservo.control.base import MOTION_NOISE_FRAMES
from shapeservo.errors import ConfigError
from shapeservo.plants import LinearPlant


def _case(rng: np.random.Generator, p: int = 6, q: int = 6):  # type: ignore[no-untyped-def]
    J = rng.normal(size=(p, q)) * rng.uniform(1, 100)
    lo = -rng.uniform(0.01, 0.2, q)
    hi = rng.uniform(0.01, 0.2, q)
    v = rng.normal(size=q) * rng.uniform(0.01, 1.0)
    return J, lo, hi, v


def test_box_lsq_is_the_box_constrained_least_squares() -> None:
    """Against scipy's BVLS on 300 drawn square problems (some nearly singular, some with a
    joint pinned at 0): inside the box, and the same residual to 1e-9 relative."""
    rng = np.random.default_rng(0)
    for t in range(300):
        J, lo, hi, v = _case(rng)
        if t % 3 == 0:
            J[:, 0] = J[:, 1] * (1 + 1e-3 * rng.normal())
        if t % 5 == 0:
            lo[2] = 0.0
        w = J @ v
        u, ok = box_lsq(J, w, v, lo, hi, 0.0)
        assert ok
        assert np.all(u >= lo) and np.all(u <= hi)
        ref = lsq_linear(J, w, bounds=(lo, hi), method="bvls", tol=1e-14).x
        r_u, r_ref = np.sum((J @ u - w) ** 2), np.sum((J @ ref - w) ** 2)
        assert r_u <= r_ref * (1 + 1e-6) + 1e-9 * float(w @ w)


def test_allocation_runs_v_when_it_fits_and_beats_scaling_when_not() -> None:
    rng = np.random.default_rng(1)
    worse = 0
    for _ in range(300):
        J, lo, hi, v = _case(rng, p=int(rng.choice([3, 6])))
        u, ok, scale = allocate(J, 1e-3 * v * np.minimum(hi, -lo).min(), lo, hi, 0.0)
        assert ok and scale == 1.0  # inside: exactly the designed command
        u, ok, scale = allocate(J, v, lo, hi, 0.0)
        assert ok and np.all(u >= lo) and np.all(u <= hi)
        # direction-preserving scaling lets the most loaded joint set the pace
        r = np.max(np.abs(v) / np.where(v >= 0, hi, -lo))
        u_sc = v / max(r, 1.0)
        w = J @ v
        worse += np.sum((J @ u - w) ** 2) > np.sum((J @ u_sc - w) ** 2) * (1 + 1e-6) + 1e-12
    assert worse == 0


def test_jacobi_pinv_is_the_damped_svd_pinv() -> None:
    rng = np.random.default_rng(2)
    for t in range(200):
        p = 6 if t % 2 else 3
        J = rng.normal(size=(p, 6)) * rng.uniform(0.1, 100)
        if t % 4 == 0:
            J[1] = J[0] * (1 + 1e-6)  # rank deficient: damped
        ref, c_ref = damped_pinv_kernel(J, 1e-2)
        got, c = jacobi_pinv(J, 1e-2)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        assert c == pytest.approx(c_ref, rel=1e-6) or (c > 1e12 and c_ref > 1e12)
    got, c = jacobi_pinv(np.zeros((6, 6)), 1e-2)
    assert not np.any(got) and c == np.inf


def _jump_run(gate: float, seed: int) -> tuple[float, float, int]:
    """A linear plant; at step 20 (moving) every feature and the target jump by the same offset (a
    camera shift): the error does not change, the features do. Returns the relative error
    of J_hat after the jump, the integrated error after it (feature units s), and the jumps
    counted."""
    rng = np.random.default_rng(seed)
    J = well_conditioned(6, 6, seed=seed)
    plant = LinearPlant(J, np.zeros(6), DT)
    ctl = make_controller(
        "smc",
        n_features=6,
        n_joints=6,
        dt=DT,
        u_min=(-1.0,) * 6,
        u_max=(1.0,) * 6,
        estimator="paper",
        controller_params={"innovation_gate": gate},
        estimator_params={"window": 1},
    )
    s_d = rng.normal(size=6) * 20
    ctl.reset(plant.measure(), s_d, J)
    offset = rng.normal(size=6) * 40.0
    shift = np.zeros(6)
    integrated = 0.0
    for k in range(240):
        if k == 20:
            shift = offset
            ctl.set_target(s_d + shift)
        s = plant.measure() + shift
        out = ctl.step(s)
        plant.step(out.u)
        if k > 20:
            integrated += DT * float(np.linalg.norm(s - (s_d + shift)))
        if k == 22:
            j_err = float(np.linalg.norm(ctl.estimator.J - J) / np.linalg.norm(J))
    return j_err, integrated, ctl.n_jumps


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_innovation_gate_does_not_learn_a_jump(seed: int) -> None:
    """With the gate the jump is detected once and J_hat stays the true J; without it the
    estimator learns the jump as motion and the error grows after it."""
    j_gate, err_gate, n_gate = _jump_run(10.0, seed)
    j_free, err_free, n_free = _jump_run(0.0, seed)
    assert n_gate == 1 and n_free == 0
    assert j_gate < 1e-3 < 0.1 < j_free
    assert err_gate < err_free


def test_measured_robust_sizing_meets_the_chattering_condition() -> None:
    rng = np.random.default_rng(3)
    for hz in (30.0, 60.0, 120.0):
        dt = 1.0 / hz
        ctl = make_controller(
            "smc", n_features=6, n_joints=6, dt=dt, u_min=(-0.1,) * 6, u_max=(0.2,) * 6
        )
        assert ctl.config.robust == "measured"
        for scale, noise in ((10.0, 0.0), (300.0, 0.05), (30.0, 1.0)):
            ctl.estimator.set_feature_noise(noise)
            J0 = well_conditioned(6, 6, seed=int(rng.integers(100)), scale=scale)
            ctl.reset(np.zeros(6), np.ones(6), J0)
            c = ctl.config
            assert dt * (c.k1 + ctl.eta1_max / ctl.eps1) <= c.chattering_max + 1e-12
            assert ctl.eps1 >= 3.0 * np.sqrt(6) * noise - 1e-12
            rate = np.linalg.norm(J0, 2) * np.linalg.norm(np.full(6, 0.1))
            assert ctl.eta1_max >= c.model_error * rate
    fixed = SMCConfig(u_min=(-1.0,) * 6, u_max=(1.0,) * 6, robust="fixed")
    assert fixed.eta1_max == 1.0 and fixed.eps1 == 1.0
    with pytest.raises(ConfigError, match="chattering_max"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), robust="measured", k1=40.0)


def test_bad_allocation_and_gate_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="allocation"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), allocation="lsq")
    with pytest.raises(ConfigError, match="innovation_gate"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), innovation_gate=-1.0)
    with pytest.raises(ConfigError, match="allocation_damping"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), allocation_damping=-0.1)
    with pytest.raises(ConfigError, match="robust"):
        SMCConfig(u_min=(-1.0,), u_max=(1.0,), robust="adaptive")


@pytest.mark.parametrize("name", ["smc", "smc-vector", "classic"])
def test_the_gate_and_the_allocation_are_logged_where_they_act(name: str) -> None:
    """``innovation`` is reported by every controller with the gate on, the
    ``allocation_scale`` by every controller with the box allocation, whatever its law."""
    params = {} if name == "smc" else {"innovation_gate": 10.0}
    ctl = make_controller(
        name,
        n_features=6,
        n_joints=6,
        dt=DT,
        u_min=(-0.1,) * 6,
        u_max=(0.2,) * 6,
        controller_params=params,
    )
    J = well_conditioned(6, 6, seed=1)
    ctl.reset(np.zeros(6), np.full(6, 30.0), J)
    s = np.zeros(6)
    for _ in range(10):
        s = s + DT * (J @ ctl.step(s).u)
    d = ctl.diagnostics()
    assert np.isfinite(d["innovation"])
    assert ("allocation_scale" in d) == (ctl.config.allocation == "box-lsq")
    if "allocation_scale" in d:
        assert 0.0 < d["allocation_scale"] < 1.0  # the target is far: the box binds


def _noisy_servo(  # type: ignore[no-untyped-def]
    sigma: float, model_gain: float, seed: int, steps: int = 600, sway: float = 0.0
):
    """The default ``smc`` with a fixed ``J_hat = model_gain * J`` on a linear plant whose
    features are measured with white noise of ``sigma`` per feature (feature units) and,
    with ``sway``, a slow oscillation of that amplitude (a swaying cable: not noise); the
    target moves every 2 s, so the arm keeps moving and the model error stays in the
    innovation. Returns the controller, the naive noise estimate ``E||nu||^2 / 2`` and the
    robust term's cap ``eta1_max`` as sized at the start."""
    rng = np.random.default_rng(seed)
    J = well_conditioned(6, 6, seed=seed, scale=300.0)
    ctl = make_controller(
        "smc",
        n_features=6,
        n_joints=6,
        dt=DT,
        u_min=(-0.1,) * 6,
        u_max=(0.15,) * 6,
        estimator="fixed",
    )
    ctl.estimator.set_feature_noise(0.0)  # still frames that saw no noise
    plant = LinearPlant(J, np.zeros(6), DT)
    ctl.reset(plant.measure(), rng.normal(size=6) * 40.0, model_gain * J)
    sized = ctl.eta1_max
    phase = rng.uniform(0, 2 * np.pi, 6)
    nu2, s_last, u = [], None, np.zeros(6)
    for k in range(steps):
        if k and k % 60 == 0:
            ctl.set_target(rng.normal(size=6) * 40.0)
        s = plant.measure() + rng.normal(size=6) * sigma
        s = s + sway * np.sin(2 * np.pi * 1.5 * k * DT + phase)  # 1.5 Hz
        if s_last is not None:
            nu = s - s_last - DT * (ctl.estimator._J @ u)
            nu2.append(float(nu @ nu))
        s_last = s
        u = ctl.step(s).u
        plant.step(u)
    return ctl, 0.5 * float(np.mean(nu2)), sized


def test_motion_noise_is_measured_on_the_servos_own_frames_and_never_overestimated() -> None:
    """The noise only motion makes (the still frames before the servoing saw none) is
    measured from the innovation's lag-1 covariance: within 20 % of the true ``||sigma||^2``
    on 4 of 4 seeds with the exact model; with a 50 % model error in ``J_hat`` or a swaying
    cable at most 10 % above it (a lower bound but for the sampling), where half the
    innovation's mean square (the naive estimate) counts them as noise."""
    true2 = 6 * 0.5**2
    for seed in range(4):
        exact, _, _ = _noisy_servo(0.5, 1.0, seed)
        assert abs(exact.motion_noise2 / true2 - 1.0) < 0.2, (seed, exact.motion_noise2)
        for gain, sway in ((0.5, 0.0), (1.0, 3.0)):
            ctl, naive2, _ = _noisy_servo(0.5, gain, seed, sway=sway)
            assert ctl.motion_noise2 < 1.1 * true2, (seed, gain, sway, ctl.motion_noise2)
            assert naive2 > 1.2 * true2, (seed, gain, sway, naive2)


def test_the_estimator_is_given_the_noise_measured_while_servoing() -> None:
    """Once ``MOTION_NOISE_FRAMES`` innovation pairs measure more noise than the still
    frames did, the estimator's ``feature_noise`` is that level in every feature; a quiet
    servo leaves it alone, the robust term's sizing (from the still frames, before the run)
    does not move, and ``reset`` gives the estimator its earlier noise back, so a reused
    controller sizes the next run as the first."""
    quiet, _, _ = _noisy_servo(0.0, 1.0, 0, steps=120)
    assert quiet.motion_noise2 < 1e-12 and not np.any(quiet.estimator.feature_noise)
    ctl, _, sized = _noisy_servo(0.5, 1.0, 0, steps=120)
    np.testing.assert_allclose(
        ctl.estimator.feature_noise, np.sqrt(ctl.motion_noise2 / 6), rtol=0.2
    )
    assert 0.4 < ctl.estimator.feature_noise[0] < 0.65
    assert ctl.eta1_max == sized
    ctl.reset(np.zeros(6), np.ones(6), np.eye(6) * 300.0)
    assert not np.any(ctl.estimator.feature_noise)
    # the first frame's innovation needs a frame before it: steps - 2 pairs
    short, _, _ = _noisy_servo(0.5, 1.0, 0, steps=MOTION_NOISE_FRAMES + 1)
    assert not np.any(short.estimator.feature_noise)
    enough, _, _ = _noisy_servo(0.5, 1.0, 0, steps=MOTION_NOISE_FRAMES + 2)
    assert np.all(enough.estimator.feature_noise > 0.0)
