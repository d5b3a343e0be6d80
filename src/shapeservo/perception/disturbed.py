"""Measurement disturbances: noisy, dropped, delayed and failed frames.

:class:`DisturbedPerception` wraps any perceiver of the closed loop and corrupts what it
returns, deterministically from a seed. World-side disturbances (a moved camera, an occluder,
a drifting clamp, a different cable) live in :mod:`shapeservo.sim`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError
from shapeservo.perception.perceivers import Measurement, Perceiver

__all__ = ["DisturbedPerception", "MeasurementDisturbance"]


@dataclass(frozen=True)
class MeasurementDisturbance:
    """What goes wrong between the camera and the controller.

    Attributes
    ----------
    noise_px : float
        Standard deviation of independent Gaussian noise on every centreline coordinate, px.
    drop_prob : float
        Probability that a frame never arrives (status ``"dropped"``), in [0, 1).
    delay_frames : int
        Measurements arrive this many control periods late (>= 0).
    failure_prob : float
        Probability that perception reports a failure for a frame (status ``"failure"``).
    seed : int
        Seed of the random draws.
    """

    noise_px: float = 0.0
    drop_prob: float = 0.0
    delay_frames: int = 0
    failure_prob: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_positive(self.noise_px, "noise_px", allow_zero=True)
        for name in ("drop_prob", "failure_prob"):
            v = check_positive(getattr(self, name), name, allow_zero=True)
            if v >= 1.0:
                raise ConfigError(f"{name} must be in [0, 1), got {v}")
        if isinstance(self.delay_frames, bool) or int(self.delay_frames) != self.delay_frames:
            raise ConfigError(f"delay_frames must be an integer, got {self.delay_frames!r}")
        if self.delay_frames < 0:
            raise ConfigError(f"delay_frames must be >= 0, got {self.delay_frames}")

    @property
    def active(self) -> bool:
        """Whether anything is disturbed."""
        return bool(self.noise_px or self.drop_prob or self.delay_frames or self.failure_prob)

    def wrap(self, inner: Perceiver) -> Perceiver:
        """``inner`` with its measurements disturbed (:class:`DisturbedPerception`), or
        ``inner`` itself when nothing is disturbed."""
        return DisturbedPerception(inner, self) if self.active else inner


class DisturbedPerception:
    """A perceiver whose measurements are delayed, dropped, failed and noisy, in that order.

    Parameters
    ----------
    inner : Perceiver
        The real perception (image-based or perfect).
    disturbance : MeasurementDisturbance
        What to do to its output.
    """

    def __init__(self, inner: Perceiver, disturbance: MeasurementDisturbance) -> None:
        self.inner = inner
        self.d = disturbance
        self.needs_frame = bool(getattr(inner, "needs_frame", True))
        self.rng = np.random.default_rng(disturbance.seed)
        self._queue: deque[Measurement] = deque()

    def roi(self) -> tuple[int, int, int, int] | None:
        """The inner perceiver's region of interest for the next frame (``None``: all)."""
        roi_of = getattr(self.inner, "roi", None)
        return roi_of() if roi_of is not None else None

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        self._queue.append(self.inner(frame, world))
        if len(self._queue) <= self.d.delay_frames:
            return Measurement(None, "delayed", 0.0)
        m = self._queue.popleft()
        # draw every random number every call so the stream does not depend on the outcome
        u_drop, u_fail = self.rng.random(2)
        if u_drop < self.d.drop_prob:
            return Measurement(None, "dropped", 0.0)
        if u_fail < self.d.failure_prob:
            return Measurement(None, "failure", 0.0)
        if m.centreline is None or self.d.noise_px == 0.0:
            return m
        noisy = m.centreline + self.rng.normal(0.0, self.d.noise_px, size=m.centreline.shape)
        return Measurement(noisy, m.status, m.confidence)
