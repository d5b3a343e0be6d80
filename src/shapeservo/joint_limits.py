"""Joint-position limits as a velocity box: how fast each joint may move towards a limit.

One rule, shared by the controllers (which plan inside it) and the loop (which enforces it
as a safety net)::

    d_hi = q_max - q - margin,  d_lo = q - q_min - margin           (rad)
    h_hi = clip(d_hi / band, 0, 1),  h_lo = clip(d_lo / band, 0, 1)
    hi   = min(level_hi h_hi, max(d_hi, 0) / dt)                     (rad/s)
    lo   = -min(level_lo h_lo, max(d_lo, 0) / dt)

``level`` is the velocity limit in that direction: the speed towards a limit falls linearly
to 0 over the last ``band`` rad and one period of length ``dt`` never crosses
``limit -+ margin``; motion away from a limit keeps the full velocity limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError

__all__ = ["PositionLimits", "position_box"]


def position_box(
    q: NDArray[np.float64],
    q_min: NDArray[np.float64],
    q_max: NDArray[np.float64],
    level_lo: NDArray[np.float64],
    level_hi: NDArray[np.float64],
    dt: float,
    margin: float,
    band: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Velocity box ``(lo, hi)`` (rad/s) at joint positions ``q`` and the factors ``(h_lo, h_hi)``.

    ``level_lo, level_hi >= 0`` are the speeds allowed away from the position limits (rad/s,
    e.g. ``-u_min`` and ``u_max``); see the module doc for the rule.
    """
    d_hi = q_max - q - margin
    d_lo = q - q_min - margin
    h_hi = np.clip(d_hi / band, 0.0, 1.0)
    h_lo = np.clip(d_lo / band, 0.0, 1.0)
    hi = np.minimum(level_hi * h_hi, np.maximum(d_hi, 0.0) / dt)
    lo = -np.minimum(level_lo * h_lo, np.maximum(d_lo, 0.0) / dt)
    return lo, hi, h_lo, h_hi


@dataclass(frozen=True)
class PositionLimits:
    """Joint-position limits of an arm and the band the controller plans in.

    Attributes
    ----------
    q_min, q_max : tuple of float
        Position limits, rad, ``q_min < q_max``.
    margin : float
        Joints stop this far from their limits, rad.
    band : float
        Width of the band before the margin where the speed towards a limit falls to 0, rad.
    """

    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    margin: float = 0.02
    band: float = 0.15

    def __post_init__(self) -> None:
        lo = np.asarray(self.q_min, dtype=np.float64)
        hi = np.asarray(self.q_max, dtype=np.float64)
        if lo.ndim != 1 or lo.shape != hi.shape or lo.size == 0:
            raise ConfigError(
                f"q_min and q_max must be flat sequences of one size, got {self.q_min!r} "
                f"and {self.q_max!r}"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ConfigError(
                f"position limits must be finite with q_min < q_max, got {self.q_min!r}, "
                f"{self.q_max!r}"
            )
        object.__setattr__(self, "q_min", tuple(float(x) for x in lo))
        object.__setattr__(self, "q_max", tuple(float(x) for x in hi))
        check_positive(self.margin, "margin", allow_zero=True)
        check_positive(self.band, "band")

    @classmethod
    def of(
        cls, q_min: ArrayLike, q_max: ArrayLike, margin: float = 0.02, band: float = 0.15
    ) -> PositionLimits:
        """From arrays (e.g. ``world.position_limits()``)."""
        return cls(
            tuple(np.asarray(q_min, dtype=float)),
            tuple(np.asarray(q_max, dtype=float)),
            float(margin),
            float(band),
        )

    @property
    def n_joints(self) -> int:
        return len(self.q_min)
