"""What one episode is asked to do (:class:`Task`) and where it starts (:class:`Start`).

:func:`~shapeservo.loop.run_episode` takes the world, a task, the controller, the perceiver
and the loop settings. The task says which shape to reach and how it is measured and
scored; the start says what the controller knows of the Jacobian at ``t = 0``. Both are
plain frozen records of arrays: the episode assembly (:mod:`shapeservo.episode`) builds
them from a configuration, a script builds them by hand.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from shapeservo.features import FeatureMap
from shapeservo.loop.exploration import Exploration

__all__ = ["GroundTruth", "ScheduledEvent", "Start", "Task"]

Array = NDArray[np.float64]

#: A scheduled event: ``(t, callable(world))``, called once when the servoing time reaches
#: ``t`` (s). A callable that returns an (N, 2) array gives a new target centreline (px)
#: for the rest of the episode, or a pair ``(px, measured)`` for 3-D perception.
ScheduledEvent = tuple[float, Callable[[Any], Any]]


class GroundTruth(Protocol):
    """The true cable, apart from what perception sees (a simulator knows it; a real rig
    may have a motion-capture system). It scores the episode; it never reaches the
    controller. :class:`~shapeservo.robot.interface.GroundTruthWorld` is one."""

    def centreline_px(self, camera: int | str = 0) -> Array:
        """The centreline projected to ``camera`` (N x 2, px), gripper end first."""
        ...

    def centreline_3d(self) -> Array:
        """The centreline in 3-D (N x 3, m, world frame), gripper end first."""
        ...


@dataclass(frozen=True)
class Task:
    """The shape to reach, how it is measured, what happens on the way, how it is scored.

    Attributes
    ----------
    target_px : ndarray (N, 2)
        Target centreline in the controller's camera, px, gripper end first.
    features : FeatureMap
        Centreline -> features ``s`` (the controller's ``p = features.dim``).
    target_measured : ndarray (N, 2) or (N, 3), optional
        The target as the episode's perception sees it (px, or m in the camera frame for
        3-D perception); the target features are computed from it. Default: ``target_px``.
    target_3d : ndarray (N, 3), optional
        Target centreline in 3-D (m, world frame), for the true error in mm (with
        ``truth``).
    events : sequence of ``(t, callable(world))``
        Scheduled events (:data:`ScheduledEvent`), e.g. a camera move.
    truth : GroundTruth, optional
        The true cable: it scores the run (the ``*_true`` columns, the start and final
        shapes, the summary's errors) and never reaches the controller. ``None``: the run
        is judged by what perception saw.
    """

    target_px: Array
    features: FeatureMap
    target_measured: Array | None = None
    target_3d: Array | None = None
    events: Sequence[ScheduledEvent] = ()
    truth: GroundTruth | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "target_px", np.asarray(self.target_px, dtype=np.float64))
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e[0])))


@dataclass(frozen=True)
class Start:
    """What the controller knows at ``t = 0``.

    Attributes
    ----------
    J0 : ndarray (p, q), optional
        Initial Jacobian (feature units per rad); when ``None`` it comes from ``explored``,
        else it is estimated by exploratory moves at the start (``loop.explore``).
    explored : Exploration, optional
        Start from this exploration (the world and the perceiver already in the state it
        left them, see :func:`~shapeservo.loop.exploration.explore`); its ``J0`` and
        feature noise are used and its times reported. Ignored when ``J0`` is given.
    feature_noise : ndarray (p,), optional
        Standard deviation of the feature noise (feature units), given to the estimator
        unless it was configured with its own; by default the exploration's measurement.
    """

    J0: Array | None = None
    explored: Exploration | None = None
    feature_noise: Array | None = None
