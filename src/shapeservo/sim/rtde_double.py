"""A simulated UR controller behind ur-rtde's interfaces, driven by a simulated world.

:class:`SimulatedUR` plays the robot controller: it holds the joint speed the last
``speedJ`` asked for, ramps the arm towards it at that command's acceleration (leading
axis, every joint arriving together, as URScript's ``speedj``), and moves the simulated
arm (any :class:`~shapeservo.sim.arm_world.ArmWorld`: MuJoCo or PyElastica) accordingly.
Its time is a clock shared with the adapter (``now()``); the simulation catches up with
the clock lazily, whenever an interface is called, in pieces of at most one physics
timestep. It keeps the controller's safety behaviour:

- the RTDE watchdog (``setWatchdog``): no input update for ``1 / min_frequency`` s and the
  control script stops, the arm decelerating at 10 rad/s^2; later commands are refused;
- ``triggerProtectiveStop``: safety mode 3, the arm stops, the script ends;
- ``speedStop(a)``: decelerate at ``a`` and leave speed mode.

Every stop is recorded in :attr:`SimulatedUR.stops` as ``(time s, reason)``, which the fault
tests read. :class:`RTDEControlDouble` and :class:`RTDEReceiveDouble` are the two interfaces,
with ur-rtde's method names and signatures (a test compares them with the installed
library's).
"""

from __future__ import annotations

import math
import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from shapeservo.robot.ur5e import UR5E
from shapeservo.sim.actuator import actuate

__all__ = ["RTDEControlDouble", "RTDEReceiveDouble", "SimulatedUR"]

Array = NDArray[np.float64]

#: The deceleration (rad/s^2) of the stop the watchdog and a protective stop make.
WATCHDOG_DECELERATION = 10.0


class _Clock(Protocol):
    def now(self) -> float: ...

    def sleep_until(self, t: float) -> None: ...


class SimulatedUR:
    """The simulated controller (see the module docstring).

    Parameters
    ----------
    world : ArmWorld
        The simulated arm and cable; stepped by this controller only.
    clock : object with ``now()`` and ``sleep_until(t)``
        The time shared with the adapter, s.
    min_step : float
        The simulation catches up only when at least this much time (s) has passed, so
        back-to-back calls on a wall clock do not step the physics by microseconds.
    """

    def __init__(self, world: Any, clock: _Clock, min_step: float = 1e-3) -> None:
        self.world, self.clock = world, clock
        self.h = float(world.config.timestep)
        self.min_step = float(min_step)
        self.tool = np.eye(4)
        self.tool[2, 3] = float(world.config.tool_length)
        self.v = np.zeros(6)
        self.target = np.zeros(6)
        self.accel = 1.0
        self.t = clock.now()
        self.t_start = self.t
        self.watchdog_s: float | None = None
        self.last_input = self.t
        self.running = True
        self.connected = True
        self.frozen = False
        self.safety_mode = 1
        self.robot_mode = 7
        self.stops: list[tuple[float, str]] = []
        self.n_speedj = 0
        self.t_frozen = 0.0

    # ------------------------------------------------------------- physics
    def sync(self) -> None:
        """Let the simulated arm catch up with the clock."""
        now = self.clock.now()
        if now - self.t < self.min_step:
            return
        spent = time.perf_counter()
        while self.t < now - 1e-12:
            h = min(self.h, now - self.t)
            if self.running and self.watchdog_s is not None:
                due = self.last_input + self.watchdog_s
                if self.t >= due - 1e-12:
                    self._halt("watchdog", WATCHDOG_DECELERATION)
                else:
                    h = min(h, due - self.t)
            v0 = self.v
            self.v = self._ramp(v0, h)
            self.world.step(0.5 * (v0 + self.v), h)
            self.t += h
        self._hide(time.perf_counter() - spent)

    def _hide(self, seconds: float) -> None:
        """Tell a clock that can hide it (``hide(s)``) how long the simulation took: a
        real controller costs the loop nothing."""
        hide = getattr(self.clock, "hide", None)
        if hide is not None:
            hide(seconds)

    def _ramp(self, v: Array, h: float) -> Array:
        """The speed ``h`` s on, towards the target at ``accel`` on the leading axis: the
        simulator's actuator model without lag (:func:`~shapeservo.sim.actuator.actuate`);
        a non-positive acceleration holds the speed."""
        if self.accel <= 0.0:
            return v.copy()
        return actuate(v, self.target, h, self.accel, 0.0)

    def _halt(self, reason: str, deceleration: float) -> None:
        self.target = np.zeros(6)
        self.accel = float(deceleration)
        self.stops.append((self.t, reason))
        if reason in ("watchdog", "protective stop"):
            self.running = False

    def command(self) -> bool:
        """Sync, then whether a command is accepted now (connected, script running)."""
        self.sync()
        return self.connected and self.running

    def input_update(self) -> None:
        self.last_input = self.t

    def move_to(self, q: Array, speed: float) -> None:
        """A blocking straight joint-space move at ``speed`` (rad/s, leading axis, within the
        velocity limits); the clock waits for its duration."""
        spent = time.perf_counter()
        self.v = np.zeros(6)
        self.target = np.zeros(6)
        dq = q - self.world.q
        lo, hi = self.world.velocity_limits()
        lim = np.where(dq >= 0, hi, -lo)
        duration = max(float(np.max(np.abs(dq))) / speed, float(np.max(np.abs(dq) / lim)))
        if duration > 0.0:
            u = dq / duration
            n_full = int(duration // self.h)
            for _ in range(n_full):
                self.world.step(u, self.h)
            if duration - n_full * self.h > 1e-12:
                self.world.step(u, duration - n_full * self.h)
        self._hide(time.perf_counter() - spent)
        self.clock.sleep_until(self.t + duration)
        self.t = max(self.t + duration, self.clock.now())
        self.last_input = self.t

    # ----------------------------------------------------------- readings
    def q(self) -> Array:
        self.sync()
        return self.world.q

    def tcp_pose(self) -> list[float]:
        T = UR5E.fk(self.q(), self.tool)
        return [*T[:3, 3].tolist(), *Rotation.from_matrix(T[:3, :3]).as_rotvec().tolist()]

    def timestamp(self) -> float:
        self.sync()
        return self.t_frozen if self.frozen else self.t - self.t_start

    def freeze(self) -> None:
        """The controller stops sending data (a cut cable): timestamps stop advancing."""
        self.sync()
        self.t_frozen = self.t - self.t_start
        self.frozen = True


class _Connection:
    """The connection calls both ur-rtde interfaces have, on a :class:`SimulatedUR`."""

    def __init__(self, robot: SimulatedUR) -> None:
        self.robot = robot

    def isConnected(self) -> bool:
        """Whether the connection is up."""
        return self.robot.connected

    def disconnect(self) -> None:
        """Close the connection."""
        self.robot.connected = False

    def reconnect(self) -> bool:
        """Open the connection again."""
        self.robot.connected = True
        return True


class RTDEControlDouble(_Connection):
    """``rtde_control.RTDEControlInterface`` on a :class:`SimulatedUR`."""

    def speedJ(self, qd: list[float], acceleration: float = 0.5, time: float = 0.0) -> bool:
        """Ramp to joint speeds ``qd`` (rad/s) at ``acceleration`` (rad/s^2, leading axis)."""
        r = self.robot
        if not r.command():
            return False
        v = np.asarray(qd, dtype=np.float64)
        if v.shape != (6,) or not np.all(np.isfinite(v)) or not math.isfinite(acceleration):
            raise RuntimeError(f"speedJ: bad arguments qd={qd!r}, acceleration={acceleration!r}")
        r.target, r.accel = v.copy(), float(acceleration)
        r.n_speedj += 1
        r.input_update()
        return True

    def speedStop(self, a: float = 10.0) -> bool:
        """Decelerate to rest at ``a`` rad/s^2 (leading axis)."""
        r = self.robot
        r.sync()
        if not r.connected:
            return False
        r._halt("speedStop", a)
        r.input_update()
        return True

    def moveJ(
        self,
        q: list[float],
        speed: float = 1.05,
        acceleration: float = 1.4,
        asynchronous: bool = False,
    ) -> bool:
        """Move linearly in joint space to ``q`` (rad) at ``speed`` (constant, blocking)."""
        r = self.robot
        if not r.command() or asynchronous:
            return False
        r.move_to(np.asarray(q, dtype=np.float64), float(speed))
        return True

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        """Stop the script when no input update arrives for ``1 / min_frequency`` s."""
        r = self.robot
        if not r.command() or not min_frequency > 0:
            return False
        r.watchdog_s = 1.0 / float(min_frequency)
        r.input_update()
        return True

    def kickWatchdog(self) -> bool:
        """An input update."""
        r = self.robot
        if not r.command():
            return False
        r.input_update()
        return True

    def triggerProtectiveStop(self) -> bool:
        """A protective stop: safety mode 3, the arm stops, the script ends."""
        r = self.robot
        r.sync()
        r.safety_mode = 3
        r._halt("protective stop", WATCHDOG_DECELERATION)
        return True

    def stopScript(self) -> None:
        """End the control script (the arm decelerates to rest)."""
        r = self.robot
        r.sync()
        if r.running:
            r._halt("stopScript", WATCHDOG_DECELERATION)
            r.running = False

    def isProgramRunning(self) -> bool:
        """Whether the control script runs."""
        self.robot.sync()
        return self.robot.running

    def isSteady(self) -> bool:
        """Whether the arm is at rest."""
        self.robot.sync()
        return not np.any(self.robot.v)


class RTDEReceiveDouble(_Connection):
    """``rtde_receive.RTDEReceiveInterface`` on a :class:`SimulatedUR`."""

    def getActualQ(self) -> list[float]:
        """Joint positions, rad."""
        return self.robot.q().tolist()

    def getActualQd(self) -> list[float]:
        """Joint speeds, rad/s."""
        self.robot.sync()
        return self.robot.v.tolist()

    def getActualTCPPose(self) -> list[float]:
        """Tool pose ``(x, y, z, rx, ry, rz)`` (m, rotation vector rad), base frame."""
        return self.robot.tcp_pose()

    def getRobotMode(self) -> int:
        """7: running."""
        self.robot.sync()
        return self.robot.robot_mode

    def getSafetyMode(self) -> int:
        """1: normal, 3: protective stop."""
        self.robot.sync()
        return self.robot.safety_mode

    def getSafetyStatusBits(self) -> int:
        """Bit 0 normal mode, bit 2 protective stop."""
        self.robot.sync()
        return {1: 1, 3: 4}.get(self.robot.safety_mode, 0)

    def isProtectiveStopped(self) -> bool:
        """Whether the arm is in a protective stop."""
        return self.robot.safety_mode == 3

    def isEmergencyStopped(self) -> bool:
        """Whether the arm is emergency stopped (never, in simulation)."""
        return False

    def getTimestamp(self) -> float:
        """Time since the controller started, s."""
        return self.robot.timestamp()
