"""Named exceptions of shapeservo.

Every error raised at the door of a public function is one of these, and its message names
the bad value and what was expected.
"""

from __future__ import annotations


class ShapeServoError(Exception):
    """Base class of every error raised by shapeservo."""


class ConfigError(ShapeServoError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class ShapeError(ShapeServoError, ValueError):
    """An array has the wrong shape, dtype or contains non-finite values."""


class LimitError(ConfigError):
    """Joint velocity limits are malformed (must satisfy ``u_min < 0 < u_max``)."""


class SimulationError(ShapeServoError, RuntimeError):
    """The physics simulation became unstable (NaN or blow-up)."""
