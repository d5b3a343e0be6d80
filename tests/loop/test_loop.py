"""The episode runner on a fake world: convergence, logging, safe behaviour."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Measurement, PerfectPerception, Start, Task, run_episode
from shapeservo.polyline import resample
from shapeservo.robot.interface import GroundTruthWorld
from shapeservo.testing import FakeWorld

Q_GOAL = np.array([0.5, -0.4, 0.3, -0.5, 0.4, 0.3])


def build(world: FakeWorld, name: str = "smc", **cp: float):
    lo, hi = world.velocity_limits()
    return make_controller(
        name,
        n_features=6,
        n_joints=6,
        dt=1 / 30,
        u_min=tuple(lo),
        u_max=tuple(hi),
        controller_params={"eps1": 1.0, "eta1_max": 1.0, **cp} if name.startswith("smc") else cp,
        estimator_params={"lambda2": 9.0, "k2": 0.0, "deadzone": 0.003}
        if name.startswith("smc")
        else {"alpha": 0.3},
    )


def test_fake_world_is_a_world() -> None:
    assert isinstance(FakeWorld(), GroundTruthWorld)


@pytest.mark.parametrize("name", ["smc", "smc-clip", "smc-paper", "classic"])
def test_converges_with_limits_held(name: str) -> None:
    w = FakeWorld()
    target = w.shape(Q_GOAL)
    cfg = LoopConfig(duration=25.0, perfect_perception=True, frame_every=5, explore_settle=0.0)
    ep = run_episode(w, Task(target, make_features("bezier3"), truth=w), build(w, name), None, cfg)
    s = ep.summary
    assert s["converged"], s
    assert s["final_rms_px"] <= 2.0
    assert s["max_limit_violation"] == 0.0
    assert s["saturated_fraction"] > 0.1
    assert s["stopped_by"] == "converged"
    applied = np.array(w.applied)
    assert np.all(applied >= w.u_min) and np.all(applied <= w.u_max)
    assert isinstance(ep.log, pd.DataFrame) and len(ep.log) == s["steps"]
    for col in ("t", "rms_px", "s_0", "s_d_5", "e1_0", "sigma1_0", "v_5", "u_5", "u_min_0", "cond"):
        assert col in ep.log.columns
    assert ep.frames and ep.start_image is not None


def test_the_hold_is_honoured_when_the_budget_ends() -> None:
    w = FakeWorld()
    target = w.shape(Q_GOAL)
    base = LoopConfig(duration=25.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    first = run_episode(
        w, Task(target, make_features("bezier3"), truth=w), build(w), None, base
    ).summary
    t_in = first["time_to_converge_s"]
    assert first["converged"] and t_in is not None
    # the same run, its budget ending 0.5 s after it entered the band: not held 1 s
    w = FakeWorld()
    short = LoopConfig(
        duration=t_in + 0.5, perfect_perception=True, frame_every=0, explore_settle=0.0
    )
    s = run_episode(
        w, Task(target, make_features("bezier3"), truth=w), build(w), None, short
    ).summary
    assert s["final_rms_px"] <= 2.0 and s["stopped_by"] == "time"
    assert not s["converged"] and s["time_to_converge_s"] is None, s
    assert s["success_metric"] == "px" and "image" in s["in_3d"]


def test_an_episode_does_not_stop_before_its_scheduled_event() -> None:
    """Converged and held before the event: the episode runs on, sees it, and its hold
    counts from after it."""
    w = FakeWorld()
    target = w.shape(Q_GOAL)
    cfg = LoopConfig(duration=40.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    fmap = make_features("bezier3")
    first = run_episode(w, Task(target, fmap, truth=w), build(w), None, cfg).summary
    assert first["stopped_by"] == "converged"
    t_event = first["sim_time_s"] + 2.0
    seen: list[float] = []
    w = FakeWorld()
    task = Task(target, fmap, truth=w, events=[(t_event, lambda world: seen.append(world.time))])
    s = run_episode(w, task, build(w), None, cfg).summary
    assert len(seen) == 1 and s["stopped_by"] == "converged"
    assert s["sim_time_s"] >= t_event + cfg.hold_s - 1e-9  # whole periods, rounded


class Flaky:
    """Perfect perception that fails on chosen steps."""

    needs_frame = False

    def __init__(self, bad: set[int] | None = None, fail_after: int | None = None) -> None:
        self.k = 0
        self.bad = bad or set()
        self.fail_after = fail_after
        self.inner = PerfectPerception(0, 32)

    def __call__(self, frame, world) -> Measurement:  # type: ignore[no-untyped-def]
        self.k += 1
        if self.k - 1 in self.bad or (self.fail_after is not None and self.k > self.fail_after):
            return Measurement(None, "no_object", 0.0)
        return self.inner(frame, world)


def test_failed_frames_hold_the_arm() -> None:
    w = FakeWorld()
    bad = set(range(40, 200, 7))
    cfg = LoopConfig(duration=25.0, frame_every=0, explore=False, hold_s=0.0)
    ctl = build(w)
    J0 = np.zeros((6, 6))
    # a crude initial Jacobian by finite differences of the analytic shape
    f = make_features("bezier3")
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = 1e-4
        J0[:, j] = (f(w.shape(dq)) - f(w.shape(-dq))) / 2e-4
    ep = run_episode(w, Task(w.shape(Q_GOAL), f, truth=w), ctl, Flaky(bad), cfg, start=Start(J0))
    log = ep.log
    held = log.status != "ok"
    assert held.sum() == len(bad)
    u = log[[f"u_{j}" for j in range(6)]].to_numpy()
    assert np.all(u[held.to_numpy()] == 0.0)
    assert log.loc[held, "reason"].str.startswith("hold").all()
    assert ep.summary["perception_failures"] == len(bad)
    assert ep.summary["final_rms_px"] < 2.0


def test_watchdog_stops_motion() -> None:
    w = FakeWorld()
    cfg = LoopConfig(duration=10.0, frame_every=0, explore_settle=0.0, watchdog_s=0.5)
    task = Task(w.shape(Q_GOAL), make_features("bezier3"))
    ep = run_episode(w, task, build(w), Flaky(fail_after=120), cfg)
    assert ep.summary["stopped_by"] == "watchdog"
    # exploration uses 24 + 1 frames; the watchdog fires 0.5 s after the last valid frame
    assert 0.5 <= ep.log.t.iloc[-1] - ep.log.t[ep.log.status == "ok"].iloc[-1] <= 0.5 + 2 / 30


def test_controller_limits_wider_than_arm_refused() -> None:
    w = FakeWorld()
    ctl = make_controller(
        "classic", n_features=6, n_joints=6, dt=1 / 30, u_min=(-1.0,) * 6, u_max=(1.0,) * 6
    )
    with pytest.raises(ConfigError, match="wider"):
        task = Task(w.shape(Q_GOAL), make_features("bezier3"))
        run_episode(w, task, ctl, None, LoopConfig(explore=False), start=Start(np.eye(6)))


def test_feature_dimension_mismatch_refused() -> None:
    w = FakeWorld()
    with pytest.raises(ConfigError, match="p=6"):
        run_episode(w, Task(w.shape(Q_GOAL), make_features("points", n=4)), build(w))


def test_bad_loop_config() -> None:
    with pytest.raises(ConfigError, match=r"loop\.duration"):
        LoopConfig(duration=-1.0)
    with pytest.raises(ConfigError, match="n_points"):
        LoopConfig(n_points=2)
    for name in ("n_points", "explore_frames", "frame_every"):  # never silently truncated
        with pytest.raises(ConfigError, match=rf"loop\.{name} must be an integer .* got 4\.9"):
            LoopConfig(**{name: 4.9})
    assert LoopConfig(n_points=np.int64(8)).n_points == 8


def test_lyapunov_check_with_production_settings_can_fail() -> None:
    """Library defaults (k2 = 0): the check covers sigma1 with rate min(2 k1, gamma1) > 0
    and the design bound eta1_max; it holds on a good run that converges and fails when a
    J0 with every column flipped makes the disturbance exceed it (that run need not
    converge within the budget: the check must fail either way)."""
    f = make_features("bezier3")
    cfg = LoopConfig(duration=15.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    results = {}
    for case in ("explored", "flipped"):
        w = FakeWorld()
        lo, hi = w.velocity_limits()
        ctl = make_controller(
            "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
        )
        J0 = None
        if case == "flipped":
            h, base = 1e-4, f(w.shape(np.zeros(6)))
            J = np.stack([(f(w.shape(h * e)) - base) / h for e in np.eye(6)], axis=1)
            J0 = -J  # every column with the wrong sign
        ep = run_episode(w, Task(w.shape(Q_GOAL), f, truth=w), ctl, None, cfg, start=Start(J0))
        assert ep.summary["converged"] or case == "flipped"
        assert ep.lyapunov.parts == "sigma1" and ep.lyapunov.a == pytest.approx(0.5)
        assert ep.summary["lyapunov_rate"] == pytest.approx(0.5)
        results[case] = (ep, ctl.eta1_max)
    good, eta_good = results["explored"]
    bad, eta_bad = results["flipped"]
    assert good.summary["lyapunov_bound_holds"] is True
    assert good.lyapunov.d1_max < eta_good
    assert bad.summary["lyapunov_bound_holds"] is False
    assert bad.lyapunov.d1_max > 2 * eta_bad


class Bridged:
    """Perfect perception whose frames after the ``first`` (counted from the first call, the
    exploration's included) are shifted by ``shift_px`` and come back as ``status`` (``gap``:
    partly inferred)."""

    needs_frame = False

    def __init__(self, first: int, shift_px: float = 0.0, status: str = "gap") -> None:
        self.k, self.first, self.shift, self.status = 0, first, shift_px, status
        self.inner = PerfectPerception(0, 32)

    def __call__(self, frame, world) -> Measurement:  # type: ignore[no-untyped-def]
        self.k += 1
        m = self.inner(frame, world)
        if self.k <= self.first:
            return m
        assert m.centreline is not None
        return replace(m, centreline=m.centreline + self.shift, status=self.status)


def test_bridged_frames_are_not_checked_by_the_lyapunov_monitor() -> None:
    """The loop tells the monitor which frames are a full measurement (status ``ok``). A
    jump of 10 px in the features is a disturbance of the check when the frames say ``ok``;
    said ``gap``, those frames are left out (``lyapunov_checked``, the bound NaN there) and
    the jump is not taken for one; a run with no measured frame has no check at all."""
    f = make_features("bezier3")
    cfg = LoopConfig(duration=6.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    eps = {}
    for case, perceiver in (
        ("ok", Bridged(125, 10.0, "ok")),
        ("gap", Bridged(125, 10.0)),
        ("none", Bridged(0)),
    ):
        w = FakeWorld()
        lo, hi = w.velocity_limits()
        ctl = make_controller(
            "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
        )
        eps[case] = run_episode(w, Task(w.shape(Q_GOAL), f, truth=w), ctl, perceiver, cfg)
    ok, part = eps["ok"], eps["gap"]
    # every step is checked but the first, where the bound starts
    assert ok.summary["lyapunov_checked"] == pytest.approx(1.0 - 1.0 / len(ok.log))
    gap = (part.log.status == "gap").to_numpy()
    assert 0 < gap.sum() < len(gap) and not gap[0] and gap[-1]  # one measured stretch
    assert part.summary["lyapunov_checked"] == pytest.approx((len(gap) - gap.sum() - 1) / len(gap))
    assert np.isnan(part.lyapunov.bound[gap]).all()
    assert np.isfinite(part.lyapunov.bound[~gap]).all()
    # the one-frame jump is a disturbance (d1 = ds / dt) only where it is taken as measured
    assert part.summary["lyapunov_d1_max"] < 20.0 < 40.0 < ok.summary["lyapunov_d1_max"]
    assert eps["none"].lyapunov is None and eps["none"].summary["lyapunov_bound_holds"] is None


class Jittery(Bridged):
    """Perfect perception with white noise of ``sigma`` px on every point from the
    ``first``-th frame on (still frames before it see none, as a simulated camera's)."""

    def __init__(self, first: int, sigma: float) -> None:
        super().__init__(first)
        self.sigma, self.rng = sigma, np.random.default_rng(0)

    def __call__(self, frame, world) -> Measurement:  # type: ignore[no-untyped-def]
        m = self.inner(frame, world)
        self.k += 1
        if self.k <= self.first or m.centreline is None:
            return m
        noise = self.rng.normal(0.0, self.sigma, m.centreline.shape)
        return replace(m, centreline=m.centreline + noise)


def test_the_estimator_is_told_the_noise_the_servo_measures() -> None:
    """The still frames of the exploration see no noise; the servo's frames carry 0.5 px on
    every point. The controller measures that on its own innovations and the estimator ends
    the run weighing its updates by it; without the noise it keeps the still frames' 0."""
    f = make_features("bezier3")
    cfg = LoopConfig(duration=4.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    noise = {}
    for sigma in (0.0, 0.5):
        w = FakeWorld()
        lo, hi = w.velocity_limits()
        ctl = make_controller(
            "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
        )
        perceiver = Jittery(70, sigma)  # the exploration takes 70 frames: those stay clean
        ep = run_episode(w, Task(w.shape(Q_GOAL), f, truth=w), ctl, perceiver, cfg)
        assert perceiver.k - len(ep.log) == 70
        assert not np.any(np.array(ep.summary["feature_noise"]) > 1e-9)  # the still frames'
        noise[sigma] = (np.array(ep.summary["feature_noise_servo"]), ctl.motion_noise2)
    assert np.all(noise[0.0][0] < 1e-9)  # the still frames' level: rounding only
    level, measured2 = noise[0.5]
    assert np.all(level > 0.05) and np.allclose(level, level[0])
    assert level[0] == pytest.approx(np.sqrt(measured2 / 6), rel=0.5)


class _Bare:
    """An arm without a renderer or a ground truth: only what a real robot gives."""

    def __init__(self, inner: FakeWorld) -> None:
        self.inner = inner

    @property
    def q(self) -> np.ndarray:
        return self.inner.q

    @property
    def time(self) -> float:
        return self.inner.time

    def step(self, u: np.ndarray, dt: float | None = None) -> None:
        self.inner.step(u, dt)

    def velocity_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.inner.velocity_limits()


class _Tracked:
    """A perceiver that is given tracked points (here: the fake world's shape)."""

    needs_frame = False

    def __init__(self, inner: FakeWorld) -> None:
        self.inner = inner

    def __call__(self, frame, world) -> Measurement:  # type: ignore[no-untyped-def]
        assert frame is None
        return Measurement(resample(self.inner.shape(self.inner.qpos), 32))


def test_runs_without_ground_truth_or_renderer() -> None:
    """No ``truth``: judged by what perception saw, true columns NaN; nothing is rendered."""
    inner = FakeWorld()
    w = _Bare(inner)
    cfg = LoopConfig(duration=25.0, frame_every=0, explore_settle=0.0)
    task = Task(inner.shape(Q_GOAL), make_features("bezier3"))
    ep = run_episode(w, task, build(inner), _Tracked(inner), cfg)
    s, log = ep.summary, ep.log
    assert log["rms_px_true"].isna().all() and log["rms_mm_true"].isna().all()
    assert s["converged"] and s["final_rms_px"] == log["rms_px"].iloc[-1] <= 2.0
    assert ep.start_image is None and ep.final_image is None and not ep.frames
    # the same run with the truth given: scored by it (equal here: the perceiver is exact)
    inner = FakeWorld()
    task = Task(inner.shape(Q_GOAL), make_features("bezier3"), truth=inner)
    ep2 = run_episode(inner, task, build(inner), _Tracked(inner), cfg)
    assert ep2.log["rms_px_true"].notna().all()
    np.testing.assert_allclose(ep2.log["rms_px_true"], ep2.log["rms_px"], atol=1e-9)
