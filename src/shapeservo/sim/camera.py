"""Pinhole camera model of the simulated cameras (ground truth only).

Conventions
-----------
* Intrinsics ``K`` (3x3, pixels): ``fx = fy = (H / 2) / tan(fovy / 2)``, principal point at
  the image centre ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``.
* Pixel coordinates ``(x, y) = (column, row)``, origin top-left, ``(0, 0)`` is the *centre* of
  the top-left pixel (OpenCV convention), so ``image[int(round(y)), int(round(x))]`` is the
  pixel a point projects into.
* Camera pose ``T_world_cam`` (4x4): OpenCV camera axes (``x`` right, ``y`` down, ``z``
  forward) expressed in the world frame. MuJoCo cameras look along their ``-z`` with ``y``
  up; the conversion is ``R_cv = R_mj diag(1, -1, -1)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix
from shapeservo.frames import world_to_camera


def intrinsics(width: int, height: int, fovy_deg: float) -> NDArray[np.float64]:
    """Return the 3x3 intrinsic matrix of a MuJoCo camera (see module conventions)."""
    f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def pose_from_mujoco(pos: ArrayLike, xmat: ArrayLike) -> NDArray[np.float64]:
    """OpenCV-convention ``T_world_cam`` from MuJoCo's ``cam_xpos`` and ``cam_xmat``."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat, dtype=float).reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = np.asarray(pos, dtype=float)
    return T


def project(
    points: ArrayLike, K: ArrayLike, T_world_cam: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project world points (N x 3, m) to pixels.

    Returns
    -------
    px : ndarray, shape (N, 2)
        ``(x, y) = (column, row)`` subpixel coordinates.
    depth : ndarray, shape (N,)
        Depth along the optical axis (m); points with ``depth <= 0`` are behind the camera.
    """
    P = as_matrix(points, "points", shape=(None, 3))
    Km = as_matrix(K, "K", shape=(3, 3))
    T = as_matrix(T_world_cam, "T_world_cam", shape=(4, 4))
    Pc = world_to_camera(P, T)
    z = Pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (Pc @ Km.T)[:, :2] / z[:, None]
    return uv, z


def backproject(
    px: ArrayLike, depth: ArrayLike, K: ArrayLike, T_world_cam: ArrayLike
) -> NDArray[np.float64]:
    """Lift pixels (N x 2) with depths (N,, m along the optical axis) to world points (N x 3)."""
    uv = as_matrix(px, "px", shape=(None, 2))
    z = np.asarray(depth, dtype=float).reshape(-1)
    Km = as_matrix(K, "K", shape=(3, 3))
    T = as_matrix(T_world_cam, "T_world_cam", shape=(4, 4))
    x = (uv[:, 0] - Km[0, 2]) / Km[0, 0] * z
    y = (uv[:, 1] - Km[1, 2]) / Km[1, 1] * z
    Pc = np.stack([x, y, z], axis=1)
    return Pc @ T[:3, :3].T + T[:3, 3]
