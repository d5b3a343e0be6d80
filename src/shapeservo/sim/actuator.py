"""How a real arm executes a joint velocity command, for the simulated worlds.

The paper's execution model (and the default) executes the command exactly, at once. A
real arm does not: the command reaches the joints some periods late, the speed changes at
a bounded acceleration, and the joint servos track it with a lag. Three settings of
:class:`~shapeservo.sim.config.WorldConfig` model this, each off by default, and the
benchmark disturbances ``latency=k``, ``accel=a`` and ``lag=tau`` set them for every
controller (:mod:`shapeservo.experiments.scenario`):

- ``command_latency`` (whole periods): the command of period ``k`` acts during period
  ``k + latency`` (zero velocity before);
- ``accel_limit`` (rad/s^2): the joint speed moves towards the (delayed) command at most
  this fast, the leading axis at the limit and every joint arriving together, as a UR
  controller's ``speedj`` does;
- ``tracking_tau`` (s): the joint speed follows the command as a first-order lag of this
  time constant.

:func:`actuate` is one physics substep of the last two; the world keeps the state (the
actual joint speed and the queue of pending commands) and resets it with the episode.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["actuate"]


def actuate(
    v: NDArray[np.float64], command: NDArray[np.float64], h: float, accel: float, tau: float
) -> NDArray[np.float64]:
    """The joint speed (rad/s) ``h`` s after ``v`` under ``command`` (rad/s): a first-order
    lag of ``tau`` s (0: none), then at most ``accel`` rad/s^2 on the leading axis
    (0: unbounded)."""
    want = command + (v - command) * math.exp(-h / tau) if tau > 0.0 else command
    if accel > 0.0:
        gap = want - v
        lead = float(np.max(np.abs(gap)))
        if lead > accel * h:
            return v + gap * (accel * h / lead)
    return np.array(want, dtype=np.float64)
