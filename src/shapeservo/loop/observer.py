"""Watching an episode from outside: the loop tells an observer how it starts and what
each step saw and did (a recorder, a live plot), and never waits for its answer.

:func:`~shapeservo.loop.run_episode` calls ``observer.started(info)`` once, after the
setup, and ``observer.step(view)`` after every step (its log row complete). An observer
that asks for frames (``wants_frames = True``) gets the whole camera frame every step: the
loop then renders it whole (perception still sees only its region of interest, so it
computes the same).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["StepObserver", "StepView"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StepView:
    """What one step saw and did.

    Attributes
    ----------
    k : int
        Step index.
    t : float
        Loop time of the frame, s (``k * dt``).
    frame : ndarray (H, W, 3) uint8 or None
        The camera frame of the step, RGB (``None`` unless the observer wants frames, or
        when the perceiver needs no frame).
    q : ndarray (n,)
        Joint positions at the frame, rad.
    centreline_px : ndarray (N, 2) or None
        The perceived centreline, px (``None``: unusable frame).
    target_px : ndarray (N, 2)
        The target as perception sees it, px (the true target's projection for 3-D
        perception).
    v : ndarray (n,)
        The controller's commanded joint velocity, rad/s (zero while the arm is held).
    u : ndarray (n,)
        The joint velocity applied after the safety rules, rad/s.
    row : mapping
        The step's log row (see :func:`~shapeservo.loop.run_episode`).
    """

    k: int
    t: float
    frame: NDArray[np.uint8] | None
    q: Array
    centreline_px: Array | None
    target_px: Array
    v: Array
    u: Array
    row: Mapping[str, Any]


class StepObserver(Protocol):
    """Told how an episode starts and what each step did."""

    wants_frames: bool

    def started(self, info: Mapping[str, Any]) -> None:
        """After the setup: ``dt`` (s), ``J0`` (p x q), ``feature_noise`` (p,), ``s_d``
        (p,), ``target_px`` (N x 2) and ``target_measured`` (N x 2, N x 3 or ``None``) as
        the task gives them, ``u_min``,
        ``u_max`` (rad/s), ``q_min``, ``q_max`` (rad, or ``None``), ``camera``,
        ``n_points``, ``controller``, ``features`` (labels)."""
        ...

    def step(self, view: StepView) -> None:
        """After each step."""
        ...
