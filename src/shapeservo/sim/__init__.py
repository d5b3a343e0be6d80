"""The simulated world: a UR5e-like arm holding an elastic cable in MuJoCo, with cameras.

Importing this package selects headless EGL rendering when there is no display (set
``MUJOCO_GL`` yourself to override, e.g. ``osmesa``).

Main names: :class:`WorldConfig`, :class:`CableConfig`, :class:`CameraConfig`,
:class:`CableWorld`; disturbances (:class:`OccluderConfig`, :class:`CameraMoveConfig`,
:func:`perturbed`, :func:`occluder_hiding`) in :mod:`shapeservo.sim.disturbances`; targets
live in :mod:`shapeservo.sim.targets`, the benchmark in :mod:`shapeservo.perf.world`.
"""

from __future__ import annotations

import os

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

from shapeservo.sim.config import (
    CableConfig,
    CameraConfig,
    CameraMoveConfig,
    OccluderConfig,
    WorldConfig,
)
from shapeservo.sim.disturbances import occluder_hiding, perturbed
from shapeservo.sim.world import CableWorld

__all__ = [
    "CableConfig",
    "CableWorld",
    "CameraConfig",
    "CameraMoveConfig",
    "OccluderConfig",
    "WorldConfig",
    "occluder_hiding",
    "perturbed",
]
