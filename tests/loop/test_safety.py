"""Each safety rule of the loop alone, then the list in order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shapeservo.loop.safety import (
    CondGuardEvents,
    LimitBox,
    PositionLimit,
    StallAtLimit,
    StepContext,
    VelocityClip,
    ZeroNonFinite,
    apply_rules,
    default_rules,
    limit_position,
)

U_MIN = np.array([-0.2, -0.3])
U_MAX = np.array([0.25, 0.3])
DT = 1 / 30


def ctx(**kw: object) -> StepContext:
    base: dict[str, object] = {"t": 0.0, "q": np.zeros(2), "v": np.zeros(2)}
    return StepContext(**{**base, **kw})  # type: ignore[arg-type]


def box(lo: float = -1.0, hi: float = 1.0) -> LimitBox:
    return LimitBox(np.full(2, lo), np.full(2, hi), U_MIN, U_MAX, DT, 0.02, 0.15)


def test_velocity_clip_clips_and_reports_the_violation() -> None:
    rule = VelocityClip(U_MIN, U_MAX)
    out = rule(np.array([0.5, -0.1]), ctx())
    np.testing.assert_array_equal(out.u, [0.25, -0.1])
    assert out.log == {"violation": pytest.approx(0.25)} and out.event is None
    inside = np.array([0.1, -0.3])
    out = rule(inside, ctx())
    np.testing.assert_array_equal(out.u, inside)
    assert out.log == {"violation": 0.0}
    out = rule(np.array([-1.0, 0.0]), ctx())  # the larger side counts: below u_min by 0.8
    assert out.log == {"violation": pytest.approx(0.8)}


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_zero_non_finite_holds_the_arm_and_says_why(bad: float) -> None:
    rule = ZeroNonFinite()
    out = rule(np.array([0.1, bad]), ctx())
    np.testing.assert_array_equal(out.u, [0.0, 0.0])
    assert out.event is not None and out.event.name == "non_finite_command"
    fine = np.array([0.1, -0.2])
    out = rule(fine, ctx())
    assert out.u is fine and out.event is None


def test_position_limit_brakes_towards_a_near_limit_only() -> None:
    rule = PositionLimit(box())
    free = rule(np.array([0.2, -0.2]), ctx(q=np.zeros(2)))
    np.testing.assert_array_equal(free.u, [0.2, -0.2])
    assert free.log == {"position_scaled": False}
    q = np.array([0.9, 0.9])  # 0.08 rad before the margin of the upper limits
    out = rule(np.array([0.2, -0.2]), ctx(q=q))
    assert 0.0 < out.u[0] < 0.2  # towards the limit: scaled down
    assert out.u[1] == -0.2  # away from it: untouched
    assert out.log == {"position_scaled": True}
    at = rule(np.array([0.2, 0.0]), ctx(q=np.array([0.98, 0.0])))  # at the margin: stops
    assert at.u[0] == pytest.approx(0.0, abs=1e-12)
    lo, hi = -np.ones(2), np.ones(2)
    expected = limit_position(np.array([0.2, -0.2]), q, lo, hi, DT, 0.02, 0.15, U_MIN, U_MAX)
    np.testing.assert_array_equal(out.u, expected)  # the rule is limit_position's


def test_stall_at_limit_is_one_event_after_stall_s_without_progress() -> None:
    rule = StallAtLimit(box(), stall_s=1.0, threshold=2.0)
    q, v = np.array([0.98, 0.0]), np.array([0.2, 0.0])  # joint 0 pushes into its limit
    events = []
    for k in range(90):
        out = rule(np.zeros(2), ctx(t=k * DT, q=q, v=v, error=10.0))
        assert out.log == {"at_limit": 1}
        events += [(k, out.event)] if out.event else []
    assert len(events) == 1
    k, ev = events[0]
    assert k * DT == pytest.approx(1.0, abs=DT) and ev.name == "stall_at_limit"
    assert ev.detail == {"joints": [0], "rms_px": 10.0}
    # no push (or no command of the controller) ends the stall: a later one is a new event
    assert rule(np.zeros(2), ctx(t=3.0, q=q, v=v, commanded=False, error=10.0)).log == {
        "at_limit": 0
    }
    fired = [rule(np.zeros(2), ctx(t=3.0 + k * DT, q=q, v=v, error=10.0)).event for k in range(40)]
    assert sum(e is not None for e in fired) == 1


def test_stall_needs_a_stuck_error_above_the_threshold() -> None:
    q, v = np.array([0.98, 0.0]), np.array([0.2, 0.0])
    falling = StallAtLimit(box(), stall_s=0.5, threshold=2.0)
    assert not any(
        falling(np.zeros(2), ctx(t=k * DT, q=q, v=v, error=10.0 * 0.9**k)).event for k in range(60)
    )
    converged = StallAtLimit(box(), stall_s=0.5, threshold=2.0)
    assert not any(
        converged(np.zeros(2), ctx(t=k * DT, q=q, v=v, error=1.0)).event for k in range(60)
    )


def test_the_monitoring_rules_pass_the_command_unchanged() -> None:
    u = np.array([0.1, -0.1])
    assert StallAtLimit(box(), 1.0, 2.0)(u, ctx(v=u)).u is u
    assert CondGuardEvents()(u, ctx(estimator="floored")).u is u


def test_cond_guard_event_after_a_quiet_second() -> None:
    rule = CondGuardEvents(quiet_s=1.0)
    acts = [0.0, 0.1, 0.5, 1.4, 2.6]  # 1.4: 0.9 s after 0.5, not quiet; 2.6: 1.2 s after
    fired = [t for t in acts if rule(np.zeros(2), ctx(t=t, estimator="floored", cond=3e3)).event]
    assert fired == [0.0, 2.6]
    assert rule(np.zeros(2), ctx(t=9.0, estimator="ok")).event is None
    ev = CondGuardEvents()(np.zeros(2), ctx(estimator="floored", cond=3e3, error=4.0)).event
    assert ev is not None and ev.name == "cond_guard" and ev.detail == {"cond": 3e3, "rms_px": 4.0}


def test_rules_apply_in_order() -> None:
    rules = default_rules(U_MIN, U_MAX, box(), stall_s=1.0, threshold=2.0)
    assert [type(r).__name__ for r in rules] == [
        "VelocityClip",
        "ZeroNonFinite",
        "PositionLimit",
        "StallAtLimit",
        "CondGuardEvents",
    ]
    assert [type(r).__name__ for r in default_rules(U_MIN, U_MAX, None, 1.0, 2.0)] == [
        "VelocityClip",
        "ZeroNonFinite",
        "CondGuardEvents",
    ]
    q = np.array([0.9, 0.0])
    u, events, log = apply_rules(rules, np.array([9.0, -9.0]), ctx(q=q))
    # clipped to the velocity limits first, then braked towards the near limit
    assert 0.0 < u[0] < U_MAX[0] and u[1] == U_MIN[1]
    assert log == {"violation": pytest.approx(8.75), "position_scaled": True, "at_limit": 0}
    assert events == []
    u, events, _ = apply_rules(rules, np.array([math.nan, 0.1]), ctx(estimator="floored"))
    np.testing.assert_array_equal(u, [0.0, 0.0])
    assert [e.name for e in events] == ["non_finite_command", "cond_guard"]
