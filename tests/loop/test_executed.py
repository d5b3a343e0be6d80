"""``loop.executed``: the controller learns from what the arm did, not from what it was sent."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Task, run_episode
from shapeservo.testing import FakeWorld

Q_GOAL = np.array([0.5, -0.4, 0.3, -0.5, 0.4, 0.3])


class LateArm(FakeWorld):
    """A fake arm that executes every command ``latency`` periods late (a real arm's
    command latency); records the velocities it really executed (rad/s)."""

    def __init__(self, latency: int = 2, seed: int = 0) -> None:
        super().__init__(seed=seed)
        self.queue = [np.zeros(6)] * latency
        self.sent: list[np.ndarray] = []
        self.executed: list[np.ndarray] = []

    def step(self, u: np.ndarray, dt: float | None = None) -> None:
        self.sent.append(np.asarray(u, dtype=float).copy())
        self.queue.append(self.sent[-1])
        late = self.queue.pop(0)
        self.executed.append(late)
        super().step(late, dt)


class Spy:
    """Wraps a controller; records the executed input it was told before each update."""

    def __init__(self, ctl) -> None:  # type: ignore[no-untyped-def]
        self.ctl, self.told = ctl, []

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        return getattr(self.ctl, name)

    def estimate(self, s, s_d_dot=None, u_applied=None):  # type: ignore[no-untyped-def]
        self.told.append(None if u_applied is None else np.array(u_applied))
        return self.ctl.estimate(s, s_d_dot, u_applied)


def _run(executed: str, latency: int = 2, seed: int = 0, duration: float = 4.0):
    w = LateArm(latency, seed)
    lo, hi = w.velocity_limits()
    ctl = make_controller(
        "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
    )
    spy = Spy(ctl)
    cfg = LoopConfig(
        duration=duration,
        perfect_perception=True,
        frame_every=0,
        explore_settle=0.0,
        executed=executed,
        hold_s=0.0,
    )
    task = Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w)
    ep = run_episode(w, task, spy, None, cfg)  # type: ignore[arg-type]
    return w, spy, ep


def test_motion_tells_the_controller_what_the_arm_executed() -> None:
    w, spy, ep = _run("motion")
    n_explore = len(w.executed) - ep.summary["steps"]
    executed = w.executed[n_explore:]
    # step k is told the motion over period k-1 (the first step has none to report)
    told = spy.told[1:]
    assert len(told) >= 50
    for k, u in enumerate(told):
        np.testing.assert_allclose(u, executed[k], atol=1e-9)
    # not vacuous: under the latency the arm did not execute what it was sent
    sent = np.array(w.sent[n_explore:][: len(told)])
    assert np.max(np.abs(sent - np.array(executed[: len(told)]))) > 0.05
    assert ep.summary["executed_fallbacks"] == 0


class StaleArm(LateArm):
    """An arm whose joint reading updates only every third period (a slow joint feed)."""

    def __init__(self) -> None:
        super().__init__(latency=0)
        self.n_reads = 0
        self.shown = np.zeros(6)

    @property
    def q(self) -> np.ndarray:
        self.n_reads += 1
        if self.n_reads % 3 == 0:
            self.shown = self.qpos.copy()
        return self.shown.copy()


def test_an_implausible_motion_falls_back_to_the_command_and_is_counted() -> None:
    """A stale reading shows no motion, then three periods at once: beyond 1.5 times the
    limits over one period, so the command is told instead, and counted."""
    w = StaleArm()
    lo, hi = w.velocity_limits()
    ctl = make_controller(
        "smc", n_features=6, n_joints=6, dt=1 / 30, u_min=tuple(lo), u_max=tuple(hi)
    )
    spy = Spy(ctl)
    cfg = LoopConfig(duration=3.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    task = Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w)
    ep = run_episode(w, task, spy, None, cfg)  # type: ignore[arg-type]
    assert ep.summary["executed_fallbacks"] > 0
    told = np.array([u for u in spy.told if u is not None])
    assert np.all(told <= 1.5 * hi + 1e-12) and np.all(told >= 1.5 * lo - 1e-12)


def test_a_recording_from_before_executed_replays_with_the_command_and_the_old_law() -> None:
    from shapeservo.episode.replay import _as_recorded

    old = {"controller": "smc", "loop": {"duration": 5.0}}
    assert _as_recorded(old) == {
        "controller": "smc-vector",
        "loop": {"duration": 5.0, "executed": "command"},
    }
    new = {"controller": "smc", "loop": {"executed": "motion"}}
    assert _as_recorded(new) == new
    other = {"controller": "classic", "loop": {}}
    assert _as_recorded(other)["controller"] == "classic"


def test_command_tells_the_controller_what_was_sent() -> None:
    w, spy, ep = _run("command")
    sent = np.array(w.sent[len(w.sent) - ep.summary["steps"] :])
    told = np.array(spy.told[1:])
    np.testing.assert_allclose(told, sent[: len(told)], atol=0.0)
    # and under the latency that is not what the arm did
    n_explore = len(w.executed) - ep.summary["steps"]
    executed = np.array(w.executed[n_explore:][: len(told)])
    assert np.max(np.abs(told - executed)) > 0.05


def test_an_unknown_executed_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"loop\.executed"):
        LoopConfig(executed="sent")
