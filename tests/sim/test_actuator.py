"""A real arm's actuators in the simulated world: latency, acceleration limit, lag; and
the benchmark disturbances that set them."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.experiments.scenario import parse_disturbance
from shapeservo.sim import CableWorld, WorldConfig
from shapeservo.sim.actuator import actuate

U = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])


def _moves(n: int = 6, **kw: float) -> np.ndarray:
    with CableWorld(WorldConfig(settle_time=0.3, **kw)) as w:
        q0 = w.q[0]
        out = []
        for _ in range(n):
            w.step(U)
            out.append(w.q[0] - q0)
    return np.array(out)


def test_latency_delays_the_command_by_whole_periods() -> None:
    ideal, late = _moves(), _moves(command_latency=2)
    assert np.allclose(late[:2], 0.0)
    assert np.allclose(late[2:], ideal[:-2])


def test_the_acceleration_limit_ramps_the_speed() -> None:
    dt = WorldConfig().dt
    got = _moves(accel_limit=1.0)
    t = dt * np.arange(1, 7)  # 0.2 rad/s is reached at 0.2 s, after the 6th period
    assert np.allclose(got, 0.5 * 1.0 * t**2, atol=1e-9)


def test_the_lag_follows_the_command_as_a_first_order_system() -> None:
    got = _moves(tracking_tau=0.1)
    ideal = _moves()
    assert np.all(got < ideal) and np.all(np.diff(got) > 0)
    dt, tau = WorldConfig().dt, 0.1
    t = 6 * dt  # q = u (t - tau (1 - exp(-t / tau))), within the substep quadrature
    assert got[-1] == pytest.approx(0.2 * (t - tau * (1 - np.exp(-t / tau))), rel=0.02)


def test_actuate_bounds_the_leading_axis_and_keeps_the_direction() -> None:
    v = actuate(np.zeros(2), np.array([1.0, 0.5]), 0.1, accel=2.0, tau=0.0)
    assert v == pytest.approx([0.2, 0.1])


def test_a_snapshot_keeps_the_actuator_state() -> None:
    # latency 2: the queue of commands is shifted in place, the snapshot keeps its own copy
    with CableWorld(WorldConfig(settle_time=0.3, command_latency=2, accel_limit=1.0)) as w:
        w.step(U)
        w.step(0.5 * U)
        snap = w.snapshot()
        for _ in range(3):
            w.step(-U)
        a = w.q
        for _ in range(2):  # the same future from the same snapshot, twice
            w.restore(snap)
            for _ in range(3):
                w.step(-U)
            assert np.array_equal(a, w.q)


def test_bad_actuator_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="command_latency"):
        WorldConfig(command_latency=1.5)
    with pytest.raises(ConfigError, match="accel_limit"):
        WorldConfig(accel_limit=-1.0)


def test_the_disturbances_set_the_actuators_and_combine() -> None:
    _, sc = parse_disturbance("latency=2+accel=1.5", seed=3)
    assert (sc.command_latency, sc.accel_limit, sc.seed) == (2, 1.5, 3)
    assert sc.actuators == {"command_latency": 2, "accel_limit": 1.5}
    assert parse_disturbance("lag=0.05")[1].tracking_tau == 0.05
    with pytest.raises(ConfigError, match="twice"):
        parse_disturbance("latency=1+latency=2")
    with pytest.raises(ConfigError, match="whole number"):
        parse_disturbance("latency=1.5")


def test_the_episode_worlds_carry_the_actuators() -> None:
    from shapeservo.episode.scenes import EpisodeScenes
    from shapeservo.experiments.config import RunConfig

    _, sc = parse_disturbance("latency=2+accel=1.5+stiffness=2")
    scenes = EpisodeScenes.of(RunConfig(disturbance=sc))
    for scene in (scenes.episode, scenes.target, scenes.explore):
        assert scene.command_latency == 2 and scene.accel_limit == 1.5
