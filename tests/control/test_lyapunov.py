"""The Lyapunov monitor on logged runs."""

from __future__ import annotations

import numpy as np
import pytest
from ctl_helpers import DT

from shapeservo.control import IntegralSMC, SMCConfig
from shapeservo.estimation import make_estimator
from shapeservo.lyapunov import LyapunovMonitor
from shapeservo.plants import NonlinearPlant
from shapeservo.robust import phi


def logged_run(seed: int, n: int = 450) -> LyapunovMonitor:
    plant = NonlinearPlant(6, 6, dt=DT, seed=seed)
    cfg = SMCConfig(u_min=(-0.3,) * 6, u_max=(0.4,) * 6, dt=DT)
    est = make_estimator("paper", 6, 6, dt=DT, lambda2=5.0)
    ctl = IntegralSMC(cfg, est)
    mon = LyapunovMonitor(
        DT, k1=cfg.k1, gamma1=cfg.gamma1, eps1=cfg.eps1, k2=est.k2, gamma2=est.gamma2, eps2=est.eps2
    )
    s = plant.reset()
    ctl.reset(s, plant.features(np.full(6, 0.5)), plant.jacobian())
    for _ in range(n):
        out = ctl.step(s)
        mon.record(ctl.sigma1, ctl.eta1, est.sigma2, est.eta2)
        s = plant.step(out.u)
    return mon


def test_bound_holds_on_logged_runs() -> None:
    for seed in range(3):
        chk = logged_run(seed).check()
        assert chk.holds, (seed, chk.margin)
        assert chk.V.shape == chk.bound.shape == chk.t.shape
        assert chk.eta1 > 0.0


def test_bound_detects_violation() -> None:
    """An adaptive gain that grows while sigma stays 0 is inconsistent with the dynamics."""
    mon = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=0.05)
    for k in range(200):
        mon.record(np.zeros(3), 0.05 * k)
    chk = mon.check()
    assert len(mon) == 200
    assert chk.eta1 == 0.0
    assert not chk.holds and chk.margin < 0


def test_zero_rate_part_is_left_out_and_design_bound_can_fail() -> None:
    """k2 = 0 (the default law): sigma2 is not in V, a = min(2 k1, gamma1) > 0."""
    mon = LyapunovMonitor(
        DT, k1=1.0, gamma1=0.5, eps1=1.0, k2=0.0, gamma2=0.5, eps2=1.0, eta1_bound=1.0
    )
    for k in range(300):  # sigma1 driven by a disturbance of 20 units/s, far over the design
        mon.record(np.full(2, 20.0 * (1 - np.exp(-k * DT))), 1.0, np.zeros(2), 0.0)
    chk = mon.check()
    assert chk.parts == "sigma1" and chk.a == 0.5
    assert chk.eta1 == 1.0 and chk.d1_max > 19.0
    assert not chk.holds
    # the same run within the design: holds
    ok = LyapunovMonitor(
        DT, k1=1.0, gamma1=0.5, eps1=1.0, k2=0.0, gamma2=0.5, eps2=1.0, eta1_bound=1.0
    )
    for k in range(300):
        ok.record(np.full(2, 0.2 * (1 - np.exp(-k * DT))), 1.0, np.zeros(2), 0.0)
    assert ok.check().holds


def _noisy_record(
    drift: float, noise_sd: float, innovations: bool, seed: int = 0
) -> LyapunovMonitor:
    """sigma1 = z + (n_k - n_0): a surface z driven by a disturbance of ``drift`` units/s
    (design bound 1) seen through white feature noise, the way a camera sees it."""
    rng = np.random.default_rng(seed)
    mon = LyapunovMonitor(
        DT, k1=1.0, gamma1=0.5, eps1=1.0, k2=0.0, gamma2=0.5, eps2=1.0, eta1_bound=1.0
    )
    n = rng.normal(0.0, noise_sd, (301, 2))
    for k in range(300):
        z = np.full(2, drift * (1 - np.exp(-k * DT)))
        nu = n[k + 1] - n[k] + DT * drift * np.exp(-k * DT)  # differenced noise + model part
        mon.record(z + n[k] - n[0], 1.0, np.zeros(2), 0.0, innovation=nu if innovations else None)
    return mon


def test_white_noise_is_measured_from_the_innovations() -> None:
    """Differenced white noise: lag-1 covariance -E||n||^2; a smooth model error adds a
    positive part and can only lower the estimate."""
    rng = np.random.default_rng(3)
    n = rng.normal(0.0, 0.5, (3001, 3))
    white = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0)
    smooth = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0)
    mixed = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0)
    for k in range(3000):
        drift = np.full(3, 0.3 * np.sin(0.01 * k))
        white.record(np.zeros(3), 0.0, innovation=n[k + 1] - n[k])
        smooth.record(np.zeros(3), 0.0, innovation=drift)
        mixed.record(np.zeros(3), 0.0, innovation=n[k + 1] - n[k] + drift)
    true = 0.5 * np.sqrt(3.0)  # RMS of ||n||
    assert white.noise() == pytest.approx(true, rel=0.1)
    assert smooth.noise() == 0.0
    assert mixed.noise() <= white.noise() + 1e-12
    assert LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0).noise() == 0.0


def test_noise_allowance_keeps_a_good_run_and_still_catches_a_bad_one() -> None:
    """Feature noise of 0.3 units on a run within the design: the section-6 bound alone is
    violated by the noise from the first frames; with the innovations the check allows for
    it and holds. A run 20 times over the design fails either way."""
    for seed in range(3):
        assert not _noisy_record(0.2, 0.3, innovations=False, seed=seed).check().holds
        chk = _noisy_record(0.2, 0.3, innovations=True, seed=seed).check()
        assert chk.holds and chk.noise > 0.3
        assert not _noisy_record(20.0, 0.3, innovations=True, seed=seed).check().holds


def _jump_record(jump: float, measured: bool, drift: float = 0.2) -> LyapunovMonitor:
    """``sigma1`` of the surface's own dynamics ``sigma1' = -k1 sigma1 + Theta1 + d`` (Euler,
    ``k1 = 1``, ``eta1_hat = 1``, a disturbance of ``drift`` units/s against the design 1),
    whose features jump by ``jump`` units at frame 100 (a stretch bridged under an occluder,
    frames 100-109), recorded as measured or not."""
    mon = LyapunovMonitor(
        DT, k1=1.0, gamma1=0.5, eps1=1.0, k2=0.0, gamma2=0.5, eps2=1.0, eta1_bound=1.0
    )
    sig = np.zeros(2)
    d = np.full(2, drift / np.sqrt(2.0))
    for k in range(300):
        if k == 100:
            sig = sig + jump
        bridged = 100 <= k < 110
        mon.record(sig, 1.0, np.zeros(2), 0.0, measured=measured or not bridged)
        theta = -phi(float(np.linalg.norm(sig)), 1.0) * sig
        sig = sig + DT * (-sig + theta + d)
    return mon


def test_frames_not_measured_are_not_checked_and_the_bound_restarts_after_them() -> None:
    """A jump fails the check when taken as measured. Marked as not measured, its frames
    are left out and the bound starts again at the next measured frame (``bound = V``
    there; without the restart the shifted features would break the old bound), that
    first frame is not counted as checked, and a run over the design still fails on its
    measured frames."""
    assert not _jump_record(15.0, measured=True).check().holds
    chk = _jump_record(15.0, measured=False).check()
    assert chk.holds and chk.checked == pytest.approx(288 / 300)  # less 2 stretch starts
    assert np.isnan(chk.bound[100:110]).all() and np.isfinite(chk.bound[110:]).all()
    assert chk.bound[110] == chk.V[110] and chk.V[110] > 100.0  # the restart
    assert chk.V[110] > chk.bound[99] + 100.0  # far above the bound before the jump
    assert chk.d1_max < 1.0  # the jump is not taken for a disturbance
    assert not _jump_record(15.0, measured=False, drift=20.0).check().holds
    # measured frames one at a time between bridged ones: nothing is checked
    alt = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0, eta1_bound=1.0)
    for k in range(100):
        alt.record(np.full(2, 20.0 * k * DT), 1.0, measured=k % 2 == 0)
    assert alt.check().checked == 0.0
    # an innovation across a frame not measured is not used for the noise
    mon = LyapunovMonitor(DT, k1=1.0, gamma1=0.5, eps1=1.0)
    for k in range(6):
        mon.record(np.zeros(2), 0.0, innovation=np.full(2, (-1.0) ** k), measured=k != 3)
    nu = np.array(mon._nu)
    assert np.isnan(nu[[0, 3, 4]]).all() and np.isfinite(nu[[1, 2, 5]]).all()
