"""Coordinate frames: world points (m) expressed in a camera's frame."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["world_to_camera"]


def world_to_camera(points: ArrayLike, T_world_cam: ArrayLike) -> NDArray[np.float64]:
    """Express world points (N, 3, m) in the frame of a camera with pose ``T_world_cam`` (4x4)."""
    P = np.asarray(points, dtype=np.float64)
    T = np.asarray(T_world_cam, dtype=np.float64)
    return (P - T[:3, 3]) @ T[:3, :3]
