"""Settings of one closed-loop episode (the run configuration's ``[loop]`` section)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError

__all__ = ["EXECUTED", "LoopConfig"]

#: what the controller may be told the arm executed (``LoopConfig.executed``)
EXECUTED = ("motion", "command")


@dataclass(frozen=True)
class LoopConfig:
    """Settings of one episode.

    Attributes
    ----------
    duration : float
        Time budget of the servoing phase, s (simulated or real).
    converge_px : float
        2-D runs have converged once the RMS centreline error in the image is at most this
        (px).
    converge_mm : float
        3-D runs (features of the 3-D shape, :attr:`FeatureMap.three_d`) have converged once
        the whole-centreline 3-D RMS error is at most this (mm).
    hold_s : float
        Converged means under the threshold for this long (s), at an early stop and at the
        end of the budget alike; the episode stops early once it has held; ``0``: under the
        threshold at the last step, and the whole budget runs.
    n_points : int
        Points of the resampled centreline used for errors and features.
    camera : int or str
        Camera the controller looks through.
    perfect_perception : bool
        Use the simulator's projected ground truth instead of the image.
    explore : bool
        Start from an exploratory estimate of ``J`` (small moves of each joint).
    explore_fraction : float
        Exploration speed, fraction of each joint's smaller limit.
    explore_duration : float
        Duration of each exploratory half-move, s.
    explore_settle : float
        Zero-velocity wait before each exploratory measurement, s.
    explore_frames : int
        Frames averaged (arm still) for each exploratory measurement, against noise; their
        spread is the feature noise given to the estimator.
    explore_target : float
        Wanted feature response of each exploratory move (feature units, ~px for the
        image features); the step adapts to it (see :func:`explore`). 0: fixed steps. The
        default 6 leaves the default scene's steps as they are (responses 3-11 px).
    watchdog_s : float
        Stop when no valid frame arrived for this long, s.
    frame_every : int
        Keep every k-th camera frame for the animation (0: none).
    position_margin : float
        Joints stop this far from their position limits, rad.
    position_band : float
        Width of the band before the margin where motion towards a limit is scaled down, rad.
    feature_tau : float
        Time constant of a first-order low-pass filter on the measured features, s
        (0: off). Trades a lag of about ``feature_tau`` for less pixel noise.
    stall_s : float
        A *stall at a limit* is logged (an event, see :func:`run_episode`) when for this long
        a joint's designed command pushed into a position limit it had reached and the error
        did not fall by 5 %, s.
    executed : str
        What the controller is told the arm executed over the last period (rad/s), for its
        estimator and anti-windup: ``motion`` (default), the measured joint motion
        ``(q_k - q_{k-1}) / dt`` -- what a real arm did, after its command latency and
        acceleration ramp; ``command``, the safe command sent (exact for an arm that
        executes it at once, late or rounded off for a real one).
    """

    duration: float = 30.0
    converge_px: float = 2.0
    converge_mm: float = 5.0
    hold_s: float = 1.0
    n_points: int = 32
    camera: int | str = 0
    perfect_perception: bool = False
    explore: bool = True
    explore_fraction: float = 0.3
    explore_duration: float = 0.3
    explore_settle: float = 0.3
    explore_frames: int = 5
    explore_target: float = 6.0
    watchdog_s: float = 0.5
    frame_every: int = 3
    position_margin: float = 0.02
    position_band: float = 0.15
    feature_tau: float = 0.0
    stall_s: float = 3.0
    executed: str = "motion"

    def __post_init__(self) -> None:
        check_positive(self.duration, "loop.duration")
        check_positive(self.converge_px, "loop.converge_px")
        check_positive(self.converge_mm, "loop.converge_mm")
        check_positive(self.hold_s, "loop.hold_s", allow_zero=True)
        check_positive(self.explore_fraction, "loop.explore_fraction")
        check_positive(self.explore_duration, "loop.explore_duration")
        check_positive(self.explore_settle, "loop.explore_settle", allow_zero=True)
        check_positive(self.watchdog_s, "loop.watchdog_s")
        check_positive(self.explore_target, "loop.explore_target", allow_zero=True)
        check_positive(self.position_margin, "loop.position_margin", allow_zero=True)
        check_positive(self.position_band, "loop.position_band")
        check_positive(self.feature_tau, "loop.feature_tau", allow_zero=True)
        check_positive(self.stall_s, "loop.stall_s")
        if self.executed not in EXECUTED:
            raise ConfigError(
                f"loop.executed must be one of {list(EXECUTED)}, got {self.executed!r}"
            )
        for name, lo, hi in (
            ("n_points", 4, 1000),
            ("explore_frames", 1, 1000),
            ("frame_every", 0, 10**6),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
                raise ConfigError(f"loop.{name} must be an integer in [{lo}, {hi}], got {v!r}")
            object.__setattr__(self, name, int(v))
