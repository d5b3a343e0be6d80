"""Input saturation models: what the joints actually execute for a commanded velocity.

Every model maps a commanded joint velocity ``v`` (rad/s, shape ``(q,)``) to the applied one
``u = g(v)`` inside per-joint *asymmetric* limits ``u_min,i < 0 < u_max,i`` (rad/s), and gives
its derivative. All are vectorised over joints.

=================  ==========================================================================
``HardClip``       ``u_i = clip(v_i, u_min,i, u_max,i)`` (the paper's eq. 21)
``ScaledClip``     ``u = v * min(1, min_i lim_i / |v_i|)``: keeps the direction of ``v``
``ErfSaturation``  ``u_i = m_i erf(sqrt(pi) v_i / (2 m_i))``, ``m_i = u_max,i`` if ``v_i >= 0``
                   else ``-u_min,i`` (eq. 23 *corrected*: the paper's level is always 0)
``TanhSaturation`` ``u_i = m_i tanh(v_i / m_i)``, same level ``m_i``
=================  ==========================================================================

The smooth models have slope 1 at ``v = 0`` from both sides and never exceed the limits
(``|g(v)| <= |v|`` and ``u_min <= g(v) <= u_max`` for every finite input).

Example
-------
>>> import numpy as np
>>> g = ErfSaturation(u_min=[-6.0], u_max=[5.0])
>>> float(g(np.array([100.0]))[0]), float(g(np.array([-100.0]))[0])
(5.0, -6.0)
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import erf

from shapeservo import _kernels
from shapeservo._validate import check_limits
from shapeservo.errors import ConfigError

_SQRT_PI = math.sqrt(math.pi)

__all__ = [
    "SATURATIONS",
    "ErfSaturation",
    "HardClip",
    "Saturation",
    "ScaledClip",
    "TanhSaturation",
    "make_saturation",
]


class Saturation:
    """Base class: per-joint asymmetric limits and the ``u = g(v)`` interface.

    Parameters
    ----------
    u_min, u_max : array_like, shape (q,)
        Lower (negative) and upper (positive) joint velocity limits, rad/s.
    """

    name: ClassVar[str] = "base"
    #: compiled fast path for a float64 (q,) input, ``kernel(v, u_min, u_max)``
    _kernel: ClassVar[Any] = None

    def __init__(self, u_min: ArrayLike, u_max: ArrayLike) -> None:
        self.u_min, self.u_max = check_limits(u_min, u_max)
        self.u_min.setflags(write=False)
        self.u_max.setflags(write=False)

    @property
    def n_joints(self) -> int:
        """Number of joints ``q``."""
        return int(self.u_min.size)

    def level(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Saturation level ``m_i`` (rad/s): ``u_max,i`` where ``v_i >= 0``, else ``-u_min,i``."""
        return np.where(v >= 0.0, self.u_max, -self.u_min)

    def __call__(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Applied velocity ``u = g(v)`` (rad/s); ``v`` of shape (q,) or (..., q)."""
        v = np.asarray(v, dtype=np.float64)
        if self._kernel is not None and v.shape == self.u_min.shape:
            return self._kernel(v, self.u_min, self.u_max)
        return self._numpy(v)

    def _numpy(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Reference implementation, broadcasting over leading axes."""
        raise NotImplementedError

    def jacobian(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Derivative ``du/dv`` as a (q, q) matrix (diagonal for element-wise models)."""
        return np.diag(self.derivative(v))

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Element-wise derivative ``g_i'(v_i)`` (dimensionless, shape (q,))."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(u_min={self.u_min.tolist()}, u_max={self.u_max.tolist()})"


class HardClip(Saturation):
    """Hard clipping, eq. 21: ``u_i = clip(v_i, u_min,i, u_max,i)``."""

    name: ClassVar[str] = "clip"
    _kernel = staticmethod(_kernels.clip)

    def _numpy(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.minimum(np.maximum(v, self.u_min), self.u_max)

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """1 strictly inside the limits, 0 outside (the value at the corner is taken as 1)."""
        return ((v >= self.u_min) & (v <= self.u_max)).astype(np.float64)


class ScaledClip(Saturation):
    """Direction-preserving scaling: ``u = v * min(1, min_i lim_i / |v_i|)``.

    Not element-wise: :meth:`jacobian` is a full (q, q) matrix and :meth:`derivative` is its
    diagonal.
    """

    name: ClassVar[str] = "scaled"

    def scale(self, v: NDArray[np.float64]) -> float:
        """The common factor ``c in (0, 1]`` applied to ``v``."""
        a = np.abs(v)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = np.where(a > 0.0, self.level(v) / a, np.inf)
        return float(min(1.0, ratio.min()))

    def _numpy(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        # the final clip only removes the last-ulp rounding of v_j * (m_j / |v_j|)
        return np.minimum(np.maximum(v * self.scale(v), self.u_min), self.u_max)

    def jacobian(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        a = np.abs(v)
        m = self.level(v)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = np.where(a > 0.0, m / a, np.inf)
        j = int(np.argmin(ratio))
        c = float(ratio[j])
        q = v.size
        if c >= 1.0:
            return np.eye(q)
        # u = v * m_j / |v_j|  ->  du/dv = c I - (m_j sign(v_j) / v_j^2) v e_j^T
        jac = c * np.eye(q)
        jac[:, j] -= m[j] * np.sign(v[j]) / v[j] ** 2 * v
        return jac

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.diag(self.jacobian(v)).copy()


class ErfSaturation(Saturation):
    """Asymmetric Gaussian-error-function saturation (eq. 23, corrected).

    ``g_i(v_i) = m_i erf(sqrt(pi) v_i / (2 m_i))`` with ``m_i = u_max,i`` for ``v_i >= 0`` and
    ``-u_min,i`` otherwise, so ``g'(0) = 1`` from both sides, ``g`` is strictly increasing and
    ``u_min < g(v) < u_max`` (``<=`` in float64 once ``|v| > ~6.7 m``).
    The paper prints ``(u_max - u_max)/2 sgn(v)`` for the asymmetric part, which is always 0.
    """

    name: ClassVar[str] = "erf"
    _kernel = staticmethod(_kernels.erf_saturate)

    def _numpy(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        m = self.level(v)
        return m * erf((0.5 * _SQRT_PI) * v / m)

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``g'(v) = exp(-pi v^2 / (4 m^2))`` in (0, 1]."""
        m = self.level(v)
        return np.exp(-math.pi * v * v / (4.0 * m * m))


class TanhSaturation(Saturation):
    """Smooth ``tanh`` saturation with the asymmetric level: ``g_i = m_i tanh(v_i / m_i)``."""

    name: ClassVar[str] = "tanh"
    _kernel = staticmethod(_kernels.tanh_saturate)

    def _numpy(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        m = self.level(v)
        return m * np.tanh(v / m)

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``g'(v) = 1 - tanh^2(v / m)`` in (0, 1]."""
        m = self.level(v)
        t = np.tanh(v / m)
        return 1.0 - t * t


SATURATIONS: dict[str, type[Saturation]] = {
    cls.name: cls for cls in (HardClip, ScaledClip, ErfSaturation, TanhSaturation)
}


def make_saturation(name: str, u_min: ArrayLike, u_max: ArrayLike) -> Saturation:
    """Build a saturation model by name (``clip``, ``scaled``, ``erf``, ``tanh``)."""
    try:
        cls = SATURATIONS[name]
    except KeyError:
        raise ConfigError(
            f"unknown saturation {name!r}; expected one of {sorted(SATURATIONS)}"
        ) from None
    return cls(u_min, u_max)
