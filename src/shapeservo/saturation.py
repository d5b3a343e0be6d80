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
``VectorErf``      ``u = v erf(sqrt(pi) r / 2) / r``, ``r = max_i |v_i| / m_i(v_i)`` (``u = v`` at
                   ``r = 0``): eq. 23 applied to the whole vector, so ``u`` is parallel to ``v``
                   (the default of the SMC; exactly eq. 23 for one joint)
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
#: stand-in for a zero level in :meth:`Saturation.within` (rad/s); the final clip restores 0
_TINY = 1e-300

__all__ = [
    "SATURATIONS",
    "ErfSaturation",
    "HardClip",
    "Saturation",
    "ScaledClip",
    "TanhSaturation",
    "VectorErf",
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

    def within(
        self, v: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The same model inside a narrower box ``lo <= u <= hi`` (rad/s, shape (q,)).

        ``lo <= 0 <= hi`` may touch 0 (a joint that must not move in that direction, e.g. at a
        position limit): such a joint gets ``u_i = 0`` whatever ``v_i``, and for the
        direction-preserving models a nonzero ``v_i`` towards it stops the whole vector.
        The result is clipped to the box.
        """
        v = np.asarray(v, dtype=np.float64)
        lo_s = np.minimum(lo, -_TINY)
        hi_s = np.maximum(hi, _TINY)
        if self._kernel is not None and v.shape == self.u_min.shape:
            u = self._kernel(v, lo_s, hi_s)
        else:
            u = self._numpy(v, lo_s, hi_s)
        return np.minimum(np.maximum(u, lo), hi)

    def _numpy(
        self,
        v: NDArray[np.float64],
        lo: NDArray[np.float64] | None = None,
        hi: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Reference implementation, broadcasting over leading axes (limits: own by default)."""
        raise NotImplementedError

    def _box(
        self, lo: NDArray[np.float64] | None, hi: NDArray[np.float64] | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return (self.u_min if lo is None else lo), (self.u_max if hi is None else hi)

    @staticmethod
    def _level(
        v: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        return np.where(v >= 0.0, hi, -lo)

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

    def _numpy(self, v, lo=None, hi=None):  # type: ignore[no-untyped-def]
        lo, hi = self._box(lo, hi)
        return np.minimum(np.maximum(v, lo), hi)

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

    def _numpy(self, v, lo=None, hi=None):  # type: ignore[no-untyped-def]
        lo, hi = self._box(lo, hi)
        a = np.abs(v)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = np.where(a > 0.0, self._level(v, lo, hi) / a, np.inf)
        c = np.minimum(1.0, ratio.min(axis=-1, keepdims=True))
        # the final clip only removes the last-ulp rounding of v_j * (m_j / |v_j|)
        return np.minimum(np.maximum(v * c, lo), hi)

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

    def _numpy(self, v, lo=None, hi=None):  # type: ignore[no-untyped-def]
        m = self._level(v, *self._box(lo, hi))
        return m * erf((0.5 * _SQRT_PI) * v / m)

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``g'(v) = exp(-pi v^2 / (4 m^2))`` in (0, 1]."""
        m = self.level(v)
        return np.exp(-math.pi * v * v / (4.0 * m * m))


class TanhSaturation(Saturation):
    """Smooth ``tanh`` saturation with the asymmetric level: ``g_i = m_i tanh(v_i / m_i)``."""

    name: ClassVar[str] = "tanh"
    _kernel = staticmethod(_kernels.tanh_saturate)

    def _numpy(self, v, lo=None, hi=None):  # type: ignore[no-untyped-def]
        m = self._level(v, *self._box(lo, hi))
        return m * np.tanh(v / m)

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``g'(v) = 1 - tanh^2(v / m)`` in (0, 1]."""
        m = self.level(v)
        t = np.tanh(v / m)
        return 1.0 - t * t


class VectorErf(Saturation):
    """Direction-preserving erf saturation: eq. 23 (corrected) applied to the whole vector.

    ``u = v * erf(sqrt(pi) r / 2) / r`` with the overload ``r = max_i |v_i| / m_i(v_i)``
    (``m_i`` the asymmetric level of :class:`ErfSaturation`) and ``u = v`` at ``r = 0``.
    Properties: ``u`` is parallel to ``v`` (one common factor in (0, 1]); ``du/dv = I`` at
    ``v = 0``; ``|u_i| < m_i`` (``<=`` in float64 for ``r > ~6.7``); for one joint it is exactly
    :class:`ErfSaturation`; the binding joint gets the same 0.79 compression at ``r = 1``.
    It is only C0 where the binding joint changes. Per-joint models bend the direction when
    several joints saturate; this one does not.
    """

    name: ClassVar[str] = "erf-vector"
    _kernel = staticmethod(_kernels.vector_erf_saturate)

    def overload(self, v: NDArray[np.float64]) -> float:
        """``r = max_i |v_i| / m_i(v_i)`` (dimensionless; > 1 means beyond the limits)."""
        return float(np.max(np.abs(v) / self.level(v)))

    def factor(self, r: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """The common factor ``f(r) = erf(sqrt(pi) r / 2) / r`` (1 at ``r = 0``)."""
        r = np.asarray(r, dtype=np.float64)
        small = r < 1e-6
        rs = np.where(small, 1.0, r)
        return np.where(small, 1.0 - (math.pi / 12.0) * r * r, erf(0.5 * _SQRT_PI * rs) / rs)

    def _numpy(self, v, lo=None, hi=None):  # type: ignore[no-untyped-def]
        m = self._level(v, *self._box(lo, hi))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(v != 0.0, np.abs(v) / m, 0.0)
        r = ratio.max(axis=-1, keepdims=True)
        lo, hi = self._box(lo, hi)
        # the clip only removes the last-ulp rounding of v_i f(r)
        return np.minimum(np.maximum(v * self.factor(r), lo), hi)

    def jacobian(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``du/dv = f(r) I + f'(r) v (dr/dv)^T``, ``dr/dv = sign(v_j) / m_j e_j`` (j binding)."""
        v = np.asarray(v, dtype=np.float64)
        m = self.level(v)
        ratio = np.abs(v) / m
        j = int(np.argmax(ratio))
        r = float(ratio[j])
        q = v.size
        if r < 1e-6:
            return (1.0 - (math.pi / 12.0) * r * r) * np.eye(q)
        f = float(self.factor(r))
        # f'(r) = exp(-pi r^2 / 4) / r - erf(sqrt(pi) r / 2) / r^2
        df = math.exp(-math.pi * r * r / 4.0) / r - f / r
        jac = f * np.eye(q)
        jac[:, j] += df * np.sign(v[j]) / m[j] * v
        return jac

    def derivative(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.diag(self.jacobian(v)).copy()


SATURATIONS: dict[str, type[Saturation]] = {
    cls.name: cls for cls in (HardClip, ScaledClip, ErfSaturation, TanhSaturation, VectorErf)
}


def make_saturation(name: str, u_min: ArrayLike, u_max: ArrayLike) -> Saturation:
    """Build a saturation model by name (see :data:`SATURATIONS`)."""
    try:
        cls = SATURATIONS[name]
    except KeyError:
        raise ConfigError(
            f"unknown saturation {name!r}; expected one of {sorted(SATURATIONS)}"
        ) from None
    return cls(u_min, u_max)
