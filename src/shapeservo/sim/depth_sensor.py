"""What an RGB-D sensor makes of the renderer's ideal depth image.

MuJoCo renders exact depth; the depth stream of a real sensor (active stereo such as the
RealSense D4xx family, structured light such as the first Kinect, or time of flight) differs
in four ways that matter for lifting a thin cable, and :class:`DepthSensor` reproduces them:

* **noise growing with distance**: the stereo / structured-light law, standard deviation
  ``noise_at_1m * z^2`` (``z`` in m), spatially correlated over ``noise_corr_px`` pixels
  (depth comes from matching windows, not from independent pixels);
* **quantisation** to ``depth_unit`` (the 16-bit ``z16`` format: 1 mm by default);
* **missing pixels at edges**: pixels within ``edge_px`` of a depth jump larger than
  ``edge_jump`` get no reading (0), as sensors invalidate the mixed "flying" pixels along
  occluding contours, so a thin cable loses a band on each side;
* **dropouts** (a fraction ``dropout`` of pixels without a reading, randomly) and a valid
  range ``[min_range, max_range]``.

Missing pixels are 0, as in the sensors' own streams (``lift_depth`` skips them). The model
is seeded (``seed``), so the same configuration and seed give the same frames.

Defaults: a D435-class sensor at arm's length (about 1 mm of noise at the 0.7 m the cable
is from the camera, 1 mm steps, 2 px of missing edge); ``DepthSensorConfig.ideal()`` turns
every effect off.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError, ShapeError

__all__ = ["DepthSensor", "DepthSensorConfig"]


@dataclass(frozen=True)
class DepthSensorConfig:
    """Noise model of a depth sensor (validated on construction).

    Attributes
    ----------
    noise_at_1m : float
        Standard deviation of the depth error at 1 m, m; it grows as ``z^2``.
    noise_corr_px : int
        Correlation length of the noise, px (1: independent pixels).
    depth_unit : float
        Quantisation step, m (0: none).
    edge_px : int
        Pixels this close to a depth jump have no reading (0: keep them).
    edge_jump : float
        Depth difference between neighbouring pixels that counts as an edge, m.
    dropout : float
        Fraction of pixels without a reading, at random, in [0, 0.5].
    min_range, max_range : float
        Readings outside this range are missing, m.
    seed : int
        Seed of the noise and the dropouts.
    """

    noise_at_1m: float = 0.002
    noise_corr_px: int = 4
    depth_unit: float = 0.001
    edge_px: int = 2
    edge_jump: float = 0.02
    dropout: float = 0.01
    min_range: float = 0.2
    max_range: float = 4.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_positive(self.noise_at_1m, "depth_sensor.noise_at_1m", allow_zero=True)
        check_positive(self.depth_unit, "depth_sensor.depth_unit", allow_zero=True)
        check_positive(self.edge_jump, "depth_sensor.edge_jump")
        check_positive(self.min_range, "depth_sensor.min_range", allow_zero=True)
        check_positive(self.max_range, "depth_sensor.max_range")
        for name, lo in (("noise_corr_px", 1), ("edge_px", 0), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ConfigError(f"depth_sensor.{name} must be an integer >= {lo}, got {v!r}")
            object.__setattr__(self, name, int(v))
        if not 0.0 <= float(self.dropout) <= 0.5:
            raise ConfigError(f"depth_sensor.dropout must be in [0, 0.5], got {self.dropout!r}")
        if self.max_range <= self.min_range:
            raise ConfigError(
                f"depth_sensor.max_range ({self.max_range}) must exceed min_range "
                f"({self.min_range})"
            )
        if self.depth_unit > 0.05:
            raise ConfigError(
                f"depth_sensor.depth_unit must be at most 0.05 m, got {self.depth_unit}"
            )

    @classmethod
    def ideal(cls, seed: int = 0) -> DepthSensorConfig:
        """Exact depth: no noise, quantisation, missing edges or dropouts."""
        return cls(
            noise_at_1m=0.0,
            noise_corr_px=1,
            depth_unit=0.0,
            edge_px=0,
            dropout=0.0,
            min_range=0.0,
            max_range=1e9,
            seed=seed,
        )

    @property
    def is_ideal(self) -> bool:
        """Whether :meth:`DepthSensor.apply` leaves valid depths unchanged."""
        return (
            self.noise_at_1m == 0
            and self.depth_unit == 0
            and self.edge_px == 0
            and not self.dropout
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> DepthSensorConfig:
        """Build from a mapping (a TOML table); unknown keys raise :class:`ConfigError`."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"depth_sensor must be a table, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise ConfigError(
                f"unknown key(s) in depth_sensor: {bad}; expected some of {sorted(known)}"
            )
        return cls(**dict(d))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (round-trips through :meth:`from_dict`)."""
        return asdict(self)


class DepthSensor:
    """Turns ideal depth images into sensor-like ones; one random draw per frame.

    Parameters
    ----------
    config : DepthSensorConfig
        The model.
    seed : int or sequence of int, optional
        Replaces ``config.seed`` (e.g. ``[config.seed, episode seed]``).
    """

    def __init__(
        self, config: DepthSensorConfig | None = None, seed: int | Sequence[int] | None = None
    ) -> None:
        self.config = config or DepthSensorConfig()
        if seed is None:
            seed = self.config.seed
        self.rng = np.random.default_rng(
            [int(s) for s in seed] if isinstance(seed, Sequence) else int(seed)
        )

    def apply(self, depth: NDArray[np.floating]) -> NDArray[np.float32]:
        """The sensor's reading of ``depth`` (H, W; m along the optical axis); 0 = missing."""
        if not isinstance(depth, np.ndarray) or depth.ndim != 2:
            raise ShapeError(
                f"depth must be a 2-D array (H, W) in metres, got {getattr(depth, 'shape', depth)}"
            )
        c = self.config
        z = np.asarray(depth, dtype=np.float32)
        valid = np.isfinite(z) & (z > 0)
        out = np.where(valid, z, 0.0).astype(np.float32)
        if c.noise_at_1m > 0:
            n = self.rng.standard_normal(z.shape).astype(np.float32)
            k = c.noise_corr_px
            if k > 1:  # box-filtered white noise, rescaled to unit variance
                n = cv2.blur(n, (k, k), borderType=cv2.BORDER_REFLECT) * float(k)
            out = out + np.float32(c.noise_at_1m) * out * out * n
        if c.depth_unit > 0:
            out = np.round(out / c.depth_unit).astype(np.float32) * np.float32(c.depth_unit)
        missing = ~valid | (out < c.min_range) | (out > c.max_range)
        if c.edge_px > 0:
            zf = np.where(valid, z, np.float32(0.0))
            kernel = np.ones((3, 3), np.uint8)
            jump = cv2.dilate(zf, kernel) - cv2.erode(zf, kernel) > c.edge_jump
            if c.edge_px > 1:
                size = 2 * c.edge_px - 1
                jump = cv2.dilate(jump.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
            missing |= jump
        if c.dropout > 0:
            missing |= self.rng.random(z.shape) < c.dropout
        out[missing] = 0.0
        return out
