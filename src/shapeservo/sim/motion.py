"""Seeded random joint motion within the limits (for stability tests and benchmarks)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_vector, check_limits, check_positive
from shapeservo.errors import ConfigError


class RandomMotion:
    """Piecewise random joint velocities that respect velocity and position limits.

    Every ``hold`` seconds a new random goal inside the (shrunk) position window and a random
    speed fraction are drawn; the command is a saturated proportional pull towards the goal,
    so it always lies within ``[u_min, u_max]`` and keeps the arm inside the window. With
    probability ``p_burst`` a period instead commands a random corner of the velocity box
    (full-speed bang-bang), the hardest case for the cable.

    Parameters
    ----------
    u_min, u_max : array_like, shape (n,)
        Velocity limits (rad/s).
    q_min, q_max : array_like, shape (n,)
        Position limits (rad).
    seed : int or None
        Seed of the generator.
    hold : float
        Duration (s) of each random period.
    gain : float
        Proportional gain (1/s) of the pull towards the goal.
    shrink : float
        Fraction in (0, 1] of the position window the goals are drawn from.
    p_burst : float
        Probability in [0, 1] of a full-speed period.
    """

    def __init__(
        self,
        u_min: ArrayLike,
        u_max: ArrayLike,
        q_min: ArrayLike,
        q_max: ArrayLike,
        seed: int | None = 0,
        hold: float = 0.5,
        gain: float = 3.0,
        shrink: float = 0.9,
        p_burst: float = 0.2,
    ) -> None:
        self.u_min, self.u_max = check_limits(u_min, u_max)
        n = self.u_min.size
        self.q_min = as_vector(q_min, "q_min", size=n)
        self.q_max = as_vector(q_max, "q_max", size=n)
        if np.any(self.q_min >= self.q_max):
            raise ConfigError(f"q_min must be < q_max, got {self.q_min} and {self.q_max}")
        self.hold = check_positive(hold, "hold")
        self.gain = check_positive(gain, "gain")
        self.shrink = check_positive(shrink, "shrink")
        if self.shrink > 1.0:
            raise ConfigError(f"shrink must be in (0, 1], got {shrink}")
        self.p_burst = check_positive(p_burst, "p_burst", allow_zero=True)
        if self.p_burst > 1.0:
            raise ConfigError(f"p_burst must be in [0, 1], got {p_burst}")
        self.rng = np.random.default_rng(seed)
        self._t_next = 0.0
        self._goal = 0.5 * (self.q_min + self.q_max)
        self._frac = 1.0
        self._burst: NDArray[np.float64] | None = None

    def __call__(self, t: float, q: ArrayLike) -> NDArray[np.float64]:
        """Return the command (rad/s) at time ``t`` (s) for joint positions ``q`` (rad)."""
        qv = as_vector(q, "q", size=self.u_min.size)
        if t >= self._t_next:
            self._t_next = t + self.hold
            mid, half = 0.5 * (self.q_min + self.q_max), 0.5 * (self.q_max - self.q_min)
            self._goal = mid + self.shrink * half * self.rng.uniform(-1.0, 1.0, qv.size)
            self._frac = float(self.rng.uniform(0.2, 1.0))
            if self.rng.random() < self.p_burst:
                self._burst = np.where(self.rng.random(qv.size) < 0.5, self.u_min, self.u_max)
            else:
                self._burst = None
        if self._burst is not None:
            return self._burst.copy()
        u = self.gain * (self._goal - qv)
        return np.clip(u, self._frac * self.u_min, self._frac * self.u_max)
