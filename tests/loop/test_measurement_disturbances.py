"""Measurement disturbances and the position-limit rule of the loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from test_loop import Q_GOAL, build

from shapeservo.errors import ConfigError
from shapeservo.features import make_features
from shapeservo.loop import (
    LoopConfig,
    Measurement,
    PerfectPerception,
    Task,
    limit_position,
    run_episode,
)
from shapeservo.perception.disturbed import DisturbedPerception, MeasurementDisturbance
from shapeservo.testing import FakeWorld


class Constant:
    needs_frame = False

    def __init__(self) -> None:
        self.k = 0

    def __call__(self, frame, world) -> Measurement:  # type: ignore[no-untyped-def]
        self.k += 1
        return Measurement(np.full((10, 2), float(self.k)))


def test_noise_statistics_and_determinism() -> None:
    d = MeasurementDisturbance(noise_px=1.5, seed=3)
    a = DisturbedPerception(Constant(), d)
    b = DisturbedPerception(Constant(), d)
    xs = np.array([a(None, None).centreline - (k + 1) for k in range(2000)])
    ys = np.array([b(None, None).centreline - (k + 1) for k in range(2000)])
    np.testing.assert_array_equal(xs, ys)
    assert xs.std() == pytest.approx(1.5, rel=0.02)
    assert abs(xs.mean()) < 0.02


def test_drop_failure_rates_and_delay() -> None:
    p = DisturbedPerception(
        Constant(), MeasurementDisturbance(drop_prob=0.2, failure_prob=0.1, delay_frames=3, seed=1)
    )
    out = [p(None, None) for _ in range(5000)]
    status = np.array([m.status for m in out])
    assert np.all(status[:3] == "delayed")
    assert np.mean(status[3:] == "dropped") == pytest.approx(0.2, abs=0.02)
    assert np.mean(status[3:] == "failure") == pytest.approx(0.8 * 0.1, abs=0.015)
    ok = [(k, m) for k, m in enumerate(out) if m.status == "ok"]
    k, m = ok[0]
    assert m.centreline[0, 0] == k + 1 - 3  # three frames late


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"noise_px": -1.0}, "noise_px"),
        ({"drop_prob": 1.0}, r"drop_prob must be in \[0, 1\)"),
        ({"delay_frames": -2}, "delay_frames must be >= 0"),
        ({"delay_frames": 1.5}, "delay_frames must be an integer"),
    ],
)
def test_bad_disturbance(kw: dict, msg: str) -> None:
    with pytest.raises(ConfigError, match=msg):
        MeasurementDisturbance(**kw)


@settings(max_examples=300, deadline=None)
@given(
    u=arrays(np.float64, 6, elements=st.floats(-2, 2)),
    frac=arrays(np.float64, 6, elements=st.floats(0, 1)),
)
def test_limit_position_never_crosses(u: np.ndarray, frac: np.ndarray) -> None:
    q_min, q_max = -np.ones(6), np.ones(6)
    margin, dt = 0.02, 1 / 30
    q = q_min + margin + frac * (q_max - q_min - 2 * margin)
    out = limit_position(u, q, q_min, q_max, dt, margin, 0.15)
    assert np.all(np.abs(out) <= np.abs(u) + 1e-15)
    assert np.all(np.sign(out) * np.sign(u) >= 0)
    q_next = q + out * dt
    assert np.all(q_next <= q_max - margin + 1e-12) and np.all(q_next >= q_min + margin - 1e-12)


def test_limit_position_leaves_free_motion_alone() -> None:
    u = np.array([0.3, -0.3])
    out = limit_position(u, np.zeros(2), -np.ones(2), np.ones(2), 1 / 30, 0.02, 0.15)
    np.testing.assert_array_equal(out, u)


class LimitedWorld(FakeWorld):
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return np.full(6, -0.3), np.full(6, 0.3)


def test_loop_respects_position_limits() -> None:
    w = LimitedWorld()
    cfg = LoopConfig(duration=10.0, perfect_perception=True, frame_every=0, explore_settle=0.0)
    ep = run_episode(
        w, Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w), build(w), None, cfg
    )
    q = ep.log[[f"q_{j}" for j in range(6)]].to_numpy()
    assert np.all(np.abs(q) <= 0.3 - 0.02 + 1e-9)
    # the goal lies beyond the limits: the controller plans inside the position box, so the
    # loop's rule has nothing left to change, and the stall is an event
    assert ep.log["at_limit"].sum() > 0
    assert ep.summary["position_scaled_fraction"] == 0.0
    assert ep.summary["stall_events"] >= 1
    stalls = [e for e in ep.summary["events"] if e["event"] == "stall_at_limit"]
    assert len(stalls) == ep.summary["stall_events"] and stalls[0]["joints"]
    assert ep.log["event"].str.contains("stall_at_limit").sum() == ep.summary["stall_events"]


def test_loop_converges_with_noise_and_drops() -> None:
    w = FakeWorld()
    d = MeasurementDisturbance(noise_px=0.3, drop_prob=0.1, seed=0)
    cfg = LoopConfig(
        duration=25.0, perfect_perception=True, frame_every=0, explore_settle=0.0, hold_s=0.0
    )
    task = Task(w.shape(Q_GOAL), make_features("bezier3"), truth=w)
    ep = run_episode(w, task, build(w), d.wrap(PerfectPerception(0, 32)), cfg)
    s = ep.summary
    assert s["perception_failures"] > 0
    assert s["final_rms_px"] < 2.0, s
    assert s["max_limit_violation"] == 0.0
