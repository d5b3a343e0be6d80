"""What the UR adapter asks of ur-rtde, and connecting to a controller.

:class:`RTDEControl` and :class:`RTDEReceive` list the methods of ur-rtde's
``rtde_control.RTDEControlInterface`` and ``rtde_receive.RTDEReceiveInterface`` that
:class:`~shapeservo.ur.world.URWorld` calls, with ur-rtde's own names and signatures, so the
real interfaces and the simulated double (:mod:`shapeservo.sim.rtde_double`) both fit (a
test compares the double's signatures with the installed library's).

:func:`connect` opens both interfaces with a bounded wait: it first checks within
``timeout_s`` that the controller answers on the RTDE port (ur-rtde itself would wait for a
silent host for as long as the operating system lets a TCP connect hang), then builds the
interfaces; every failure is one :class:`RobotConnectionError` line naming the host.
"""

from __future__ import annotations

import socket
from typing import Any, Protocol, runtime_checkable

from shapeservo.errors import ConfigError, ShapeServoError

__all__ = [
    "ROBOT_MODE_RUNNING",
    "RTDE_PORT",
    "SAFETY_MODE_NORMAL",
    "RTDEControl",
    "RTDEReceive",
    "RobotConnectionError",
    "RobotFault",
    "connect",
]

#: The controller's RTDE port.
RTDE_PORT = 30004
#: ``getRobotMode()`` while the arm is powered, released and running.
ROBOT_MODE_RUNNING = 7
#: ``getSafetyMode()`` in normal operation (2 reduced, 3 protective stop, 7 emergency, ...).
SAFETY_MODE_NORMAL = 1
#: Names of the robot modes (``getRobotMode()``), for messages.
ROBOT_MODES = {
    -1: "no controller",
    0: "disconnected",
    1: "confirm safety",
    2: "booting",
    3: "power off",
    4: "power on",
    5: "idle",
    6: "backdrive",
    7: "running",
    8: "updating firmware",
}
#: Names of the safety modes (``getSafetyMode()``), for messages.
SAFETY_MODES = {
    1: "normal",
    2: "reduced",
    3: "protective stop",
    4: "recovery",
    5: "safeguard stop",
    6: "system emergency stop",
    7: "robot emergency stop",
    8: "violation",
    9: "fault",
    10: "validate joint id",
    11: "undefined",
    12: "automatic mode safeguard stop",
    13: "system three-position enabling stop",
}


class RobotConnectionError(ShapeServoError, ConnectionError):
    """The robot controller cannot be reached, or stopped answering."""


class RobotFault(ShapeServoError, RuntimeError):
    """The robot left normal operation (protective or emergency stop, not running) or
    refused a command; the arm has been told to stop."""


@runtime_checkable
class RTDEControl(Protocol):
    """The part of ``rtde_control.RTDEControlInterface`` the adapter uses."""

    def speedJ(self, qd: list[float], acceleration: float = 0.5, time: float = 0.0) -> bool:
        """Accelerate (``acceleration`` rad/s^2, leading axis) to joint speeds ``qd``
        (rad/s) and keep them."""
        ...

    def speedStop(self, a: float = 10.0) -> bool:
        """Decelerate (``a`` rad/s^2, leading axis) to rest and leave speed mode."""
        ...

    def moveJ(
        self,
        q: list[float],
        speed: float = 1.05,
        acceleration: float = 1.4,
        asynchronous: bool = False,
    ) -> bool:
        """Move linearly in joint space to ``q`` (rad); blocks unless ``asynchronous``."""
        ...

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        """Stop the arm when no input update arrives for ``1 / min_frequency`` s."""
        ...

    def kickWatchdog(self) -> bool:
        """An input update for the watchdog."""
        ...

    def stopScript(self) -> None:
        """End the control script on the controller."""
        ...

    def isConnected(self) -> bool:
        """The RTDE connection is up."""
        ...

    def isProgramRunning(self) -> bool:
        """The control script runs on the controller."""
        ...

    def disconnect(self) -> None:
        """Close the connection."""
        ...


@runtime_checkable
class RTDEReceive(Protocol):
    """The part of ``rtde_receive.RTDEReceiveInterface`` the adapter uses."""

    def getActualQ(self) -> list[float]:
        """Joint positions, rad."""
        ...

    def getActualTCPPose(self) -> list[float]:
        """Tool pose ``(x, y, z, rx, ry, rz)``: m, rotation vector rad, base frame."""
        ...

    def getRobotMode(self) -> int:
        """Robot mode (7: running), see :data:`ROBOT_MODES`."""
        ...

    def getSafetyMode(self) -> int:
        """Safety mode (1: normal), see :data:`SAFETY_MODES`."""
        ...

    def getTimestamp(self) -> float:
        """Time since the controller started, s (advances with every RTDE packet)."""
        ...

    def isConnected(self) -> bool:
        """The RTDE connection is up."""
        ...

    def disconnect(self) -> None:
        """Close the connection."""
        ...


def _probe(host: str, port: int, timeout_s: float) -> None:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except TimeoutError:
        raise RobotConnectionError(
            f"no answer from the UR controller at {host}:{port} within {timeout_s:g} s "
            "(is it on, on this network, and is world.host right?)"
        ) from None
    except OSError as exc:
        raise RobotConnectionError(
            f"cannot reach the UR controller at {host}:{port}: {exc.strerror or exc} "
            "(is it on, in remote control, and is world.host right?)"
        ) from None


def connect(
    host: str, control: bool = True, frequency: float = -1.0, timeout_s: float = 2.0
) -> tuple[Any, Any]:
    """``(control, receive)``: ur-rtde's interfaces to the controller at ``host``.

    Parameters
    ----------
    host : str
        Controller's address.
    control : bool
        Open the control interface too (it uploads ur-rtde's script); ``False``: only the
        receive interface (``control`` is then ``None``), for a dry run.
    frequency : float
        RTDE update rate, Hz (-1: the controller's default, 500 Hz on e-Series).
    timeout_s : float
        Longest wait for the controller to answer, s.

    Raises
    ------
    ConfigError
        If ur-rtde is not installed (``pip install "shapeservo[ur]"``).
    RobotConnectionError
        If the controller does not answer within ``timeout_s`` or refuses the connection.
    """
    try:
        import rtde_control
        import rtde_receive
    except ImportError as exc:
        raise ConfigError(
            f"the UR world needs ur-rtde ({exc}); install it with: pip install 'shapeservo[ur]'"
        ) from None
    _probe(host, RTDE_PORT, timeout_s)
    receive = None
    try:
        receive = rtde_receive.RTDEReceiveInterface(host, frequency)
        ctl = rtde_control.RTDEControlInterface(host, frequency) if control else None
    except RuntimeError as exc:
        if receive is not None:
            receive.disconnect()
        first = " ".join(str(exc).split()) or type(exc).__name__
        raise RobotConnectionError(f"ur-rtde could not connect to {host}: {first}") from None
    return ctl, receive
