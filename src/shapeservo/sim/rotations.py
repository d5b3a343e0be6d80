"""Small rotation helpers (degrees at the API, rotation matrices inside).

Conventions: a rotation vector is the unit axis times the angle (right-handed); Euler angles
``(a, b, c)`` are intrinsic rotations about x, then the new y, then the new z, i.e.
``R = Rx(a) @ Ry(b) @ Rz(c)`` (MuJoCo's ``eulerseq="xyz"``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation


def rotvec_deg_to_matrix(rotvec_deg: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix (3x3) of a rotation vector given in degrees."""
    return Rotation.from_rotvec(np.asarray(rotvec_deg, dtype=float), degrees=True).as_matrix()


def euler_xyz_deg_to_matrix(euler_deg: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix (3x3) of intrinsic x-y-z Euler angles (degrees)."""
    return Rotation.from_euler("XYZ", np.asarray(euler_deg, dtype=float), degrees=True).as_matrix()


def matrix_to_euler_xyz_deg(R: ArrayLike) -> NDArray[np.float64]:
    """Intrinsic x-y-z Euler angles (degrees) of a rotation matrix (3x3)."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler("XYZ", degrees=True)


def matrix_to_quat(R: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``(w, x, y, z)`` (MuJoCo order) of a rotation matrix (3x3)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    q = np.array([w, x, y, z])
    return q if w >= 0 else -q
