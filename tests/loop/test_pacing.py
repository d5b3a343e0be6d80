"""The pacer keeps periods on a clock and counts deadline misses."""

from __future__ import annotations

import time

import pytest

from shapeservo.errors import ConfigError
from shapeservo.loop.pacing import Pacer, SimClock, WallClock


def test_on_time_periods_sleep_to_each_deadline() -> None:
    clock = SimClock()
    p = Pacer(clock, 0.1)
    for k in range(1, 6):
        clock.advance(0.03)  # the work of the period
        assert p.wait() == 0.0
        assert clock.now() == pytest.approx(0.1 * k)
    assert p.n_periods == 5 and p.n_misses == 0 and not p.overrun


def test_a_late_period_is_a_miss_and_the_schedule_restarts_from_now() -> None:
    clock = SimClock()
    p = Pacer(clock, 0.1, max_late_s=0.05)
    clock.advance(0.13)
    assert p.wait() == pytest.approx(0.03)
    assert p.n_misses == 1 and not p.overrun and clock.now() == pytest.approx(0.13)
    assert p.wait() == 0.0 and clock.now() == pytest.approx(0.23)  # no burst to catch up
    clock.advance(0.2)
    p.wait()
    assert p.overrun and p.worst_late_s == pytest.approx(0.1)


def test_a_pause_begins_a_new_period_instead_of_a_miss() -> None:
    clock = SimClock()
    p = Pacer(clock, 0.1)
    clock.advance(5.0)  # a blocking move
    p.begin_period()
    clock.advance(0.02)
    assert p.wait() == 0.0 and p.n_misses == 0


def test_the_wall_clock_pacer_holds_the_period() -> None:
    p = Pacer(WallClock(), 0.02)
    t0 = time.monotonic()
    late = 0.0
    for _ in range(10):
        late += p.wait()
    elapsed = time.monotonic() - t0
    # a loaded machine oversleeps: each miss restarts the schedule from its late wake-up,
    # which the pacer measures; only the last wake-up is not measured
    assert 0.19 <= elapsed < 0.19 + late + 0.02 * max(p.n_misses, 1) + 0.05


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="period"):
        Pacer(SimClock(), 0.0)
    with pytest.raises(ConfigError, match="seconds"):
        SimClock().advance(-1.0)
