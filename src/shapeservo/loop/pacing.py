"""Keeping a loop at its control period: clocks and the pacer.

A simulated world advances its own time, so the loop runs as fast as the CPU allows. A
real arm lives on the wall clock: each period the command must leave on time, and a
period whose work overran its deadline is a *deadline miss*, counted and logged. The
same code serves both through a :class:`Clock`:

- :class:`WallClock`: ``time.monotonic``, sleeping for real;
- :class:`SimClock`: a clock that only moves when slept on, so a simulated arm behind a
  real-arm adapter (``--world ur-sim``) runs the real-time code path deterministically and
  as fast as the CPU allows.

:class:`Pacer` schedules the periods on a clock: :meth:`Pacer.wait` sleeps until the end
of the current period and says how late it was. A world that executes commands in real
time (:class:`shapeservo.ur.world.URWorld`) owns a pacer and waits on it at the end of each
``step``, as ur-rtde's ``initPeriod``/``waitPeriod`` do; the loop reads the world's pacer
(``world.pacer``) to log the lateness per step and to stop the episode (``stopped_by =
"deadline"``) when one step overran its deadline by more than :attr:`Pacer.max_late_s`.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

from shapeservo._validate import check_positive

__all__ = ["Clock", "Pacer", "SimClock", "WallClock"]


@runtime_checkable
class Clock(Protocol):
    """A monotonic clock (s) that can be slept on."""

    def now(self) -> float:
        """The time, s (monotonic; the origin is arbitrary)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at time ``t`` (s) or at once when it has passed."""
        ...


class WallClock:
    """The wall clock: ``time.monotonic`` and real sleeps."""

    #: The last stretch (s) before a deadline is spun, not slept (sleeps overshoot ~0.1 ms).
    spin_s = 2e-4

    def now(self) -> float:
        """``time.monotonic()``, s."""
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        """Sleep until ``t`` (s, monotonic), spinning the last :attr:`spin_s`."""
        while True:
            left = t - time.monotonic()
            if left <= 0.0:
                return
            if left > self.spin_s:
                time.sleep(left - self.spin_s)


class SimClock:
    """A clock that moves only when slept on (or :meth:`advance`\\ d): simulated time, s."""

    def __init__(self, t0: float = 0.0) -> None:
        self._t = float(t0)

    def now(self) -> float:
        """The simulated time, s."""
        return self._t

    def sleep_until(self, t: float) -> None:
        """Jump to ``t`` (s) when it lies ahead."""
        self._t = max(self._t, float(t))

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` (>= 0) pass, e.g. a stalled computation in a test."""
        self._t += check_positive(seconds, "seconds", allow_zero=True)


class Pacer:
    """Periods of ``period`` seconds on ``clock``, with deadline misses counted.

    Parameters
    ----------
    clock : Clock
        Where time comes from.
    period : float
        The control period, s.
    max_late_s : float
        A step that ends more than this late (s) sets :attr:`overrun` (the loop then stops
        the episode); ``inf``: never.
    tolerance_s : float
        Lateness up to this (s) is not a miss (the scheduler's jitter).

    Attributes
    ----------
    n_periods, n_misses : int
        Periods waited for and those whose deadline had passed when waited for.
    late_s, worst_late_s : float
        Lateness of the last period and the largest so far, s (0 when on time).
    overrun : bool
        Some period ended more than ``max_late_s`` late.
    """

    def __init__(
        self, clock: Clock, period: float, max_late_s: float = math.inf, tolerance_s: float = 1e-3
    ) -> None:
        self.clock = clock
        self.period = check_positive(period, "period")
        self.max_late_s = (
            math.inf if max_late_s == math.inf else check_positive(max_late_s, "max_late_s")
        )
        self.tolerance_s = check_positive(tolerance_s, "tolerance_s", allow_zero=True)
        self.restart()

    def restart(self) -> None:
        """Start the schedule now: the first period ends one period from now; counters to 0."""
        self.deadline = self.clock.now() + self.period
        self.n_periods = self.n_misses = 0
        self.late_s = self.worst_late_s = 0.0
        self.overrun = False

    def wait(self) -> float:
        """Sleep until the end of the current period; return how late it was, s.

        On a miss the schedule restarts from now (late periods are not made up by a burst
        of short ones).
        """
        now = self.clock.now()
        late = now - self.deadline
        self.n_periods += 1
        if late > self.tolerance_s:
            self.n_misses += 1
            self.late_s = late
            self.worst_late_s = max(self.worst_late_s, late)
            self.overrun = self.overrun or late > self.max_late_s
            start = now
        else:
            self.late_s = 0.0
            self.clock.sleep_until(self.deadline)
            start = self.deadline
        self.deadline = start + self.period
        return max(late, 0.0)

    def begin_period(self) -> None:
        """Start a new period now when the current one has long ended (after a pause: a
        blocking move, a reset), so the pause is not counted as a miss."""
        now = self.clock.now()
        if now > self.deadline:
            self.deadline = now + self.period
