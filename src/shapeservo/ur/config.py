"""Settings of a Universal Robots arm driven through ur-rtde (the ``[world]`` table of
``factory = "ur"``), frozen and checked when built."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from shapeservo._validate import check_limits, check_positive
from shapeservo.errors import ConfigError

__all__ = ["URConfig"]


def _six(value: Any, name: str, size: int = 6) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be {size} finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class URConfig:
    """A UR arm's limits and the adapter's safety settings.

    Nothing that bounds the arm's motion has a default: the joint position limits, the
    tool box and home must be written for the cell the arm stands in.

    Parameters
    ----------
    q_home : 6 floats
        Where :meth:`~shapeservo.ur.world.URWorld.reset` brings the arm (rad), inside the
        position limits.
    q_min, q_max : 6 floats
        Joint position limits (rad): no command is sent that would carry a joint past them,
        counting the distance the arm needs to stop.
    tool_box_min, tool_box_max : 3 floats
        The box (m, robot base frame) the tool point must stay in: a command that would
        take it out (within one period and the stopping distance) is replaced by zero.
    host : str
        The controller's address (not used by a simulated arm).
    dt : float
        Control period, s: one ``speedJ`` per period.
    u_min, u_max : 6 floats
        Joint velocity limits, rad/s (``u_min < 0 < u_max``), the controller's limits.
    acceleration : float
        ``speedJ``'s acceleration of the leading axis, rad/s^2.
    stop_deceleration : float
        ``speedStop``'s deceleration of the leading axis, rad/s^2. The limit checks count
        on the smaller of this and ``acceleration`` (a zero ``speedJ`` stops at the latter).
    tool_length : float
        The tool point lies this far (m) along the flange's ``z`` axis (the TCP offset set
        on the controller must match, checked at connection within ``fk_tolerance_m``).
    fk_tolerance_m : float
        Largest distance (m) between this package's UR5e kinematics at the connection's
        ``q`` and the controller's TCP position before the connection is refused.
    move_speed, move_acceleration : float
        ``moveJ``'s speed (rad/s) and acceleration (rad/s^2) of the leading axis for the
        moves to home and to joint positions.
    settle_s : float
        Wait after such a move for the cable to come to rest, s.
    watchdog_periods : float
        The controller's RTDE watchdog stops the arm when no command arrives for this many
        control periods (a stalled loop, a dead process).
    max_late_periods : float
        A period whose work overran its deadline by more than this many periods stops the
        episode (``stopped_by = "deadline"``) and the arm. Keep it below
        ``watchdog_periods - 1`` (a period starts with a watchdog kick, its command
        follows its work), else the watchdog stops a late loop first.
    connect_timeout_s : float
        Longest wait for the controller to answer when connecting, s.
    read_timeout_s : float
        Longest time without a new RTDE packet (``getTimestamp`` frozen) before the
        connection counts as lost, s.
    dry_run : bool
        Send nothing that moves the arm: the camera and perception run, and each command
        that would have been sent is logged (:attr:`~shapeservo.ur.world.URWorld.commands`
        and the ``shapeservo.ur`` logger).
    """

    q_home: tuple[float, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    tool_box_min: tuple[float, ...]
    tool_box_max: tuple[float, ...]
    host: str = ""
    dt: float = 1.0 / 30.0
    u_min: tuple[float, ...] = (-0.25, -0.35, -0.3, -0.45, -0.55, -0.5)
    u_max: tuple[float, ...] = (0.3, 0.3, 0.35, 0.5, 0.5, 0.6)
    acceleration: float = 1.5
    stop_deceleration: float = 3.0
    tool_length: float = 0.0
    fk_tolerance_m: float = 0.01
    move_speed: float = 0.3
    move_acceleration: float = 0.5
    settle_s: float = 2.0
    watchdog_periods: float = 2.0
    max_late_periods: float = 0.5
    connect_timeout_s: float = 2.0
    read_timeout_s: float = 0.5
    dry_run: bool = False

    def __post_init__(self) -> None:
        for name in ("q_home", "q_min", "q_max"):
            object.__setattr__(self, name, _six(getattr(self, name), name))
        for name in ("tool_box_min", "tool_box_max"):
            object.__setattr__(self, name, _six(getattr(self, name), name, 3))
        lo, hi = check_limits(self.u_min, self.u_max)
        if lo.size != 6:
            raise ConfigError(f"u_min/u_max must have 6 entries (one per joint), got {lo.size}")
        object.__setattr__(self, "u_min", tuple(float(v) for v in lo))
        object.__setattr__(self, "u_max", tuple(float(v) for v in hi))
        for i in range(6):
            lo_q, hi_q, home = self.q_min[i], self.q_max[i], self.q_home[i]
            if not lo_q < hi_q:
                raise ConfigError(f"q_min[{i}] = {lo_q} must be < q_max[{i}] = {hi_q} (rad)")
            if not lo_q <= home <= hi_q:
                raise ConfigError(
                    f"q_home[{i}] = {home} rad must lie within [q_min, q_max] = [{lo_q}, {hi_q}]"
                )
        for i in range(3):
            if not self.tool_box_min[i] < self.tool_box_max[i]:
                raise ConfigError(
                    f"tool_box_min[{i}] = {self.tool_box_min[i]} must be < tool_box_max[{i}] = "
                    f"{self.tool_box_max[i]} (m)"
                )
        if not isinstance(self.host, str):
            raise ConfigError(
                f"host must be a string (the controller's address), got {self.host!r}"
            )
        for name in (
            "dt",
            "acceleration",
            "stop_deceleration",
            "fk_tolerance_m",
            "move_speed",
            "move_acceleration",
            "watchdog_periods",
            "max_late_periods",
            "connect_timeout_s",
            "read_timeout_s",
        ):
            object.__setattr__(self, name, check_positive(getattr(self, name), name))
        for name in ("tool_length", "settle_s"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name, True))
        if self.watchdog_periods < 1.0:
            raise ConfigError(
                f"watchdog_periods = {self.watchdog_periods} must be >= 1: the watchdog would "
                "stop the arm between two on-time commands"
            )
        if not isinstance(self.dry_run, bool):
            raise ConfigError(f"dry_run must be true or false, got {self.dry_run!r}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> URConfig:
        """From a ``[world]`` table; unknown keys and missing limits are errors."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise ConfigError(
                f"unknown key(s) in [world] of the UR arm: {bad}; expected some of {sorted(known)}"
            )
        need = ("q_home", "q_min", "q_max", "tool_box_min", "tool_box_max")
        missing = [k for k in need if k not in d]
        if missing:
            raise ConfigError(
                f"the UR arm's [world] table must set {missing}: the limits of the cell "
                "(rad; tool box in m, base frame) have no defaults"
            )
        return cls(**dict(d))
