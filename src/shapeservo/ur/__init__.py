"""Universal Robots arms through ur-rtde (``pip install "shapeservo[ur]"``).

- :mod:`.rtde`: what the adapter asks of ur-rtde's two interfaces, and :func:`connect`;
- :mod:`.config`: :class:`URConfig`, the arm's limits and the adapter's safety settings;
- :mod:`.world`: :class:`URWorld`, the arm as a :class:`~shapeservo.robot.interface.World`
  (``[world] factory = "ur"``);
- :mod:`.sim`: the same adapter on a simulated controller (``--world ur-sim``).

See ``docs/lab.md`` for the way from a new arm to the first run.
"""

from __future__ import annotations

from shapeservo.ur.config import URConfig
from shapeservo.ur.rtde import RobotConnectionError, RobotFault
from shapeservo.ur.world import URWorld

__all__ = ["RobotConnectionError", "RobotFault", "URConfig", "URWorld"]
