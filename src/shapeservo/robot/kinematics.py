"""Standard Denavit-Hartenberg kinematics in pure numpy.

Conventions
-----------
Standard (distal) DH: the transform from frame ``i-1`` to frame ``i`` is

    A_i(theta_i) = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)

and joint ``i`` rotates about ``z_{i-1}``. Frame 0 is the robot base frame, frame ``n`` the
flange. An optional constant ``tool`` transform (4x4, flange -> tool) is appended. Lengths are
metres, angles radians. The geometric Jacobian maps joint velocities to the tool-point linear
velocity (rows 0-2, m/s) and the angular velocity (rows 3-5, rad/s), both expressed in the base
frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix, as_vector
from shapeservo.errors import ConfigError, ShapeError


def dh_transform(theta: float, d: float, a: float, alpha: float) -> NDArray[np.float64]:
    """Return the standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (4x4).

    Parameters
    ----------
    theta : float
        Joint angle (rad).
    d, a : float
        Link offset along ``z`` and link length along ``x`` (m).
    alpha : float
        Link twist about ``x`` (rad).
    """
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass(frozen=True)
class DHChain:
    """A serial chain of revolute joints described by standard DH parameters.

    Parameters
    ----------
    d, a : tuple of float
        Link offsets and lengths (m), one per joint.
    alpha : tuple of float
        Link twists (rad), one per joint.
    """

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.d)
        if n == 0 or len(self.a) != n or len(self.alpha) != n:
            raise ConfigError(
                "DH parameters d, a, alpha must be non-empty and of equal length, got lengths "
                f"{len(self.d)}, {len(self.a)}, {len(self.alpha)}"
            )
        for name in ("d", "a", "alpha"):
            vals = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(vals)):
                raise ConfigError(f"DH parameter {name} must be finite, got {vals}")
            object.__setattr__(self, name, tuple(float(v) for v in vals))

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.d)

    def _q(self, q: ArrayLike) -> NDArray[np.float64]:
        return as_vector(q, "q", size=self.n_joints)

    def frames(self, q: ArrayLike, tool: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return all frames ``T_0 ... T_n`` (and the tool frame) in the base frame.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad).
        tool : array_like, shape (4, 4), optional
            Constant flange -> tool transform.

        Returns
        -------
        ndarray, shape (n + 1, 4, 4) or (n + 2, 4, 4)
            ``T[0]`` is the identity (base), ``T[i]`` frame ``i``; with ``tool`` the last entry
            is the tool frame.
        """
        qv = self._q(q)
        out = [np.eye(4)]
        for i in range(self.n_joints):
            out.append(out[-1] @ dh_transform(qv[i], self.d[i], self.a[i], self.alpha[i]))
        if tool is not None:
            out.append(out[-1] @ _tool(tool))
        return np.stack(out)

    def fk(self, q: ArrayLike, tool: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the flange (or tool) pose in the base frame, a 4x4 homogeneous transform."""
        return self.frames(q, tool)[-1]

    def jacobian(self, q: ArrayLike, tool: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the geometric Jacobian (6 x n) of the flange (or tool) point.

        Rows 0-2 give the linear velocity of the tool point (m/s per rad/s), rows 3-5 the
        angular velocity (rad/s per rad/s), both in the base frame:
        ``J[:, i] = [z_{i-1} x (p - p_{i-1}); z_{i-1}]``.
        """
        T = self.frames(q, tool)
        p = T[-1, :3, 3]
        J = np.zeros((6, self.n_joints))
        for i in range(self.n_joints):
            z = T[i, :3, 2]
            J[:3, i] = np.cross(z, p - T[i, :3, 3])
            J[3:, i] = z
        return J


def _tool(tool: ArrayLike) -> NDArray[np.float64]:
    T = as_matrix(tool, "tool", shape=(4, 4))
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ShapeError(f"tool must be a homogeneous transform (last row 0 0 0 1), got {T[3]}")
    return T


def rotation_log(R: ArrayLike) -> NDArray[np.float64]:
    """Return the rotation vector (axis * angle, rad) of a rotation matrix ``R`` (3x3)."""
    Rm = as_matrix(R, "R", shape=(3, 3))
    cos = np.clip((np.trace(Rm) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    w = np.array([Rm[2, 1] - Rm[1, 2], Rm[0, 2] - Rm[2, 0], Rm[1, 0] - Rm[0, 1]])
    if angle < 1e-9:
        return 0.5 * w
    if np.pi - angle < 1e-6:
        # Near pi: axis from the symmetric part.
        B = (Rm + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / np.sqrt(B[k, k])
        return angle * axis / np.linalg.norm(axis)
    return angle * w / (2.0 * np.sin(angle))


def numeric_jacobian(
    chain: DHChain, q: ArrayLike, tool: ArrayLike | None = None, eps: float = 1e-6
) -> NDArray[np.float64]:
    """Central finite-difference Jacobian of the tool pose (for tests and checks).

    Linear rows differentiate the tool position; angular rows use the rotation vector of
    ``R(q + eps e_i) R(q - eps e_i)^T / (2 eps)`` expressed in the base frame.
    """
    qv = as_vector(q, "q", size=chain.n_joints)
    J = np.zeros((6, chain.n_joints))
    for i in range(chain.n_joints):
        dq = np.zeros_like(qv)
        dq[i] = eps
        Tp, Tm = chain.fk(qv + dq, tool), chain.fk(qv - dq, tool)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * eps)
        J[3:, i] = rotation_log(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * eps)
    return J
