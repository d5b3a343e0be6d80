"""The UR5e arm: published standard DH parameters, forward kinematics and Jacobian.

The numbers are Universal Robots' published DH parameters of the UR5e (standard DH). The
base frame is the robot base (``z`` up); frame 6 is the tool flange.

Examples
--------
>>> import numpy as np
>>> from shapeservo.robot.ur5e import UR5E
>>> T = UR5E.fk(np.zeros(6))
>>> T.shape
(4, 4)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.robot.kinematics import DHChain, dh_transform

#: Link offsets d_i (m).
UR5E_D: tuple[float, ...] = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
#: Link lengths a_i (m).
UR5E_A: tuple[float, ...] = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
#: Link twists alpha_i (rad).
UR5E_ALPHA: tuple[float, ...] = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)

#: The UR5e as a standard-DH chain.
UR5E = DHChain(d=UR5E_D, a=UR5E_A, alpha=UR5E_ALPHA)

#: Joint names, base to wrist.
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)


def fk(q: ArrayLike, tool: ArrayLike | None = None) -> NDArray[np.float64]:
    """Flange (or tool) pose of the UR5e in its base frame (4x4), ``q`` in rad."""
    return UR5E.fk(q, tool)


def jacobian(q: ArrayLike, tool: ArrayLike | None = None) -> NDArray[np.float64]:
    """Geometric Jacobian J_r (6x6) of the UR5e flange (or tool) point in the base frame.

    Rows 0-2: linear velocity (m/s), rows 3-5: angular velocity (rad/s), per joint rad/s.
    """
    return UR5E.jacobian(q, tool)


def tool_position(q: NDArray[np.float64], tool_length: float) -> NDArray[np.float64]:
    """Fast (unvalidated) UR5e forward kinematics of the tool point (m, base frame): the
    flange origin moved ``tool_length`` m along the flange's ``z`` axis; ``q`` in rad."""
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(q[i], UR5E.d[i], UR5E.a[i], UR5E.alpha[i])
    return T[:3, 3] + tool_length * T[:3, 2]
