"""The safety rules between the controller and the arm: small rules, one job each, in order.

A rule takes the command proposed so far (rad/s) and the :class:`StepContext` of the step,
and returns an :class:`Outcome`: the command it lets through, an :class:`Event` worth
reporting (or ``None``) and its own per-step log columns. :func:`apply_rules` runs a list of
them in order, each on the previous one's output; :func:`default_rules` is the loop's list:

1. :class:`VelocityClip`: clip to the arm's velocity limits, whatever the controller
   returned; logs the violation it removed (``violation``, rad/s; 0 for a correct
   controller);
2. :class:`ZeroNonFinite`: a command that is not finite becomes zero (event
   ``non_finite_command``);
3. :class:`PositionLimit` (a world with position limits): near a joint position limit the
   speed towards it is capped (:func:`limit_position`); logs ``position_scaled`` (the rule
   changed the command: the controller plans inside the same box, so this is only ever a
   rounding-level safety net);
4. :class:`StallAtLimit` (a world with position limits): logs ``at_limit`` (joints whose
   designed command pushes into a reached limit) and the event ``stall_at_limit`` when such
   a push has not reduced the error by 5 % for ``stall_s``;
5. :class:`CondGuardEvents`: the event ``cond_guard`` when the controller's conditioning
   guard starts to act after a second without it.

An unusable frame never reaches these rules with a command of the controller: the loop
holds the arm (zero velocity) and the controller is not called (see
:func:`shapeservo.loop.run_episode`); stopping on a lost camera (the watchdog) and on
convergence are the loop's stop conditions, after the step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from shapeservo.joint_limits import position_box

__all__ = [
    "CondGuardEvents",
    "Event",
    "LimitBox",
    "Outcome",
    "PositionLimit",
    "Rule",
    "StallAtLimit",
    "StepContext",
    "VelocityClip",
    "ZeroNonFinite",
    "apply_rules",
    "default_rules",
    "limit_position",
]


@dataclass(frozen=True)
class StepContext:
    """What a rule may look at besides the proposed command.

    Attributes
    ----------
    t : float
        Servoing time of the step, s.
    q : ndarray (q,)
        Joint positions at the frame, rad.
    v : ndarray (q,)
        The controller's designed command (before its own saturation), rad/s; zeros when
        the arm is held.
    commanded : bool
        The controller computed the command from a usable frame, without a fault.
    error : float
        The error the run is judged by at the frame (px, or mm for 3-D runs); NaN unknown.
    estimator : str
        The estimator's note of the step (``"floored"``: the conditioning guard acted).
    cond : float
        Condition number of the ``J_hat`` the controller used.
    """

    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    commanded: bool = True
    error: float = math.nan
    estimator: str = ""
    cond: float = math.nan


@dataclass(frozen=True)
class Event:
    """Something a rule reports once: its ``name`` and the ``detail`` kept in the summary."""

    name: str
    detail: dict[str, Any] = field(default_factory=dict)


class Outcome(NamedTuple):
    """What a rule let through (``u``, rad/s), what it reports, and its log columns."""

    u: NDArray[np.float64]
    event: Event | None = None
    log: dict[str, Any] | None = None


class Rule(Protocol):
    """One safety rule: the proposed command and the step's context -> an :class:`Outcome`."""

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome: ...


def limit_position(
    u: NDArray[np.float64],
    q: NDArray[np.float64],
    q_min: NDArray[np.float64],
    q_max: NDArray[np.float64],
    dt: float,
    margin: float,
    band: float,
    u_min: NDArray[np.float64] | None = None,
    u_max: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Cap joint velocities ``u`` (rad/s) near the position limits ``q_min, q_max`` (rad).

    The speed towards a limit is at most ``level * clip((d - margin) / band, 0, 1)``, ``d``
    the distance to that limit, and one period of length ``dt`` never crosses
    ``limit -+ margin``; ``level`` is the velocity limit in that direction (``u_min``,
    ``u_max``), or the speed ``|u_i|`` itself when they are not given (then motion towards a
    limit is scaled down linearly). Motion away from a limit is untouched;
    ``|result| <= |u|``. The rule is :func:`shapeservo.joint_limits.position_box`.
    """
    a = np.abs(u)
    lo, hi, _, _ = position_box(
        q,
        q_min,
        q_max,
        a if u_min is None else -np.asarray(u_min),
        a if u_max is None else np.asarray(u_max),
        dt,
        margin,
        band,
    )
    return np.minimum(np.maximum(u, lo), hi)


@dataclass(frozen=True, eq=False)
class LimitBox:
    """An arm's joint-position limits (rad) and velocity limits (rad/s), and the band.

    ``margin`` (rad): joints stop this far from their limits; ``band`` (rad): the width
    before the margin where motion towards a limit is scaled down; ``dt`` (s): the period.
    """

    q_min: NDArray[np.float64]
    q_max: NDArray[np.float64]
    u_min: NDArray[np.float64]
    u_max: NDArray[np.float64]
    dt: float
    margin: float
    band: float

    def pushing(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> list[int]:
        """Joints whose command ``v`` moves towards a limit they have (nearly) reached."""
        _, _, h_lo, h_hi = position_box(
            q, self.q_min, self.q_max, -self.u_min, self.u_max, self.dt, self.margin, self.band
        )
        h_v = np.where(v >= 0.0, h_hi, h_lo)
        return [int(j) for j in np.flatnonzero((h_v < 0.1) & (v != 0.0))]


@dataclass(frozen=True, eq=False)
class VelocityClip:
    """Clip the command to the arm's velocity limits ``u_min, u_max`` (rad/s)."""

    u_min: NDArray[np.float64]
    u_max: NDArray[np.float64]

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome:
        safe = np.minimum(np.maximum(u, self.u_min), self.u_max)
        violation = float(max(0.0, np.max(u - self.u_max), np.max(self.u_min - u)))
        return Outcome(safe, log={"violation": violation})


class ZeroNonFinite:
    """A command with a NaN or an infinity becomes zero (the arm holds)."""

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome:
        if np.all(np.isfinite(u)):
            return Outcome(u)
        return Outcome(np.zeros(u.size), Event("non_finite_command"))


@dataclass(frozen=True, eq=False)
class PositionLimit:
    """Cap the speed towards a position limit near it (:func:`limit_position`)."""

    box: LimitBox

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome:
        b = self.box
        safe = limit_position(u, ctx.q, b.q_min, b.q_max, b.dt, b.margin, b.band, b.u_min, b.u_max)
        return Outcome(safe, log={"position_scaled": bool(np.any(np.abs(safe - u) > 1e-12))})


class StallAtLimit:
    """Report a stall at a position limit; the command passes unchanged.

    A stall: for ``stall_s`` (s) the controller's design pushed a joint into a limit it had
    reached (:meth:`LimitBox.pushing`) and the error did not fall by 5 %, while above the
    convergence ``threshold``. One event per stall; it ends when no joint pushes.
    """

    def __init__(self, box: LimitBox, stall_s: float, threshold: float) -> None:
        self.box, self.stall_s, self.threshold = box, float(stall_s), float(threshold)
        self._since: float | None = None  # when the error last fell by 5 % while pushing
        self._error = math.inf
        self._open = False  # this stall has been reported

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome:
        pushing = self.box.pushing(ctx.q, ctx.v) if ctx.commanded else []
        event = None
        err = ctx.error
        if pushing and math.isfinite(err):
            if self._since is None or err < 0.95 * self._error:
                self._since, self._error = ctx.t, err
            elif not self._open and ctx.t - self._since >= self.stall_s and err > self.threshold:
                self._open = True
                event = Event("stall_at_limit", {"joints": pushing, "rms_px": err})
        else:
            self._since, self._open = None, False
        return Outcome(u, event, {"at_limit": len(pushing)})


class CondGuardEvents:
    """Report the conditioning guard starting to act after ``quiet_s`` (s) without it.

    The guard then often acts every few steps while ``J_hat`` keeps drifting back; those
    are the estimator's ``n_floored``, not events. The command passes unchanged.
    """

    def __init__(self, quiet_s: float = 1.0) -> None:
        self.quiet_s = float(quiet_s)
        self._last = -math.inf

    def __call__(self, u: NDArray[np.float64], ctx: StepContext) -> Outcome:
        if ctx.estimator != "floored":
            return Outcome(u)
        event = None
        if ctx.t - self._last > self.quiet_s:
            event = Event("cond_guard", {"cond": ctx.cond, "rms_px": ctx.error})
        self._last = ctx.t
        return Outcome(u, event)


def default_rules(
    u_min: NDArray[np.float64],
    u_max: NDArray[np.float64],
    box: LimitBox | None,
    stall_s: float,
    threshold: float,
) -> list[Rule]:
    """The loop's rules, in order: velocity clip, non-finite, position limit, stall, guard.

    ``box`` ``None`` (a world without position limits) leaves out the two position rules.
    """
    rules: list[Rule] = [VelocityClip(u_min, u_max), ZeroNonFinite()]
    if box is not None:
        rules += [PositionLimit(box), StallAtLimit(box, stall_s, threshold)]
    rules.append(CondGuardEvents())
    return rules


def apply_rules(
    rules: Sequence[Rule], u: NDArray[np.float64], ctx: StepContext
) -> tuple[NDArray[np.float64], list[Event], dict[str, Any]]:
    """Run ``rules`` in order on the command ``u``: ``(safe u, events, log columns)``."""
    events: list[Event] = []
    log: dict[str, Any] = {}
    for rule in rules:
        out = rule(u, ctx)
        u = out.u
        if out.event is not None:
            events.append(out.event)
        if out.log:
            log.update(out.log)
    return u, events, log
