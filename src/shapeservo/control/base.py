"""What every Jacobian-based shape controller shares: inputs, the estimator, a safe output.

A controller is built once from a frozen config and an estimator, then :meth:`reset` at the
start of an episode (this validates its inputs and may raise), then :meth:`step` once per
camera frame. :meth:`step` never raises: when it cannot compute a finite command it returns
zero velocity with ``fault=True`` and the reason, and its output is inside the limits on
every call, whatever comes in.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._kernels import all_finite, clip, damped_pinv_kernel
from shapeservo._validate import as_matrix, as_vector, check_limits, check_positive
from shapeservo.errors import ConfigError, ShapeError
from shapeservo.estimation.base import JacobianEstimator
from shapeservo.saturation import SATURATIONS, Saturation, make_saturation

__all__ = ["ControlOutput", "ControllerConfig", "JacobianController"]


@dataclass(frozen=True)
class ControllerConfig:
    """Settings common to every controller (validated on construction).

    Attributes
    ----------
    u_min, u_max : tuple of float
        Per-joint velocity limits, rad/s, ``u_min < 0 < u_max``.
    dt : float
        Control period (the camera period), s.
    saturation : str
        Saturation model applied to the designed command: ``erf``, ``tanh``, ``clip`` or
        ``scaled``. A hard clip to the limits always follows as a safety net.
    pinv_threshold : float
        Relative singular-value floor below which the pseudo-inverse is damped.
    """

    u_min: tuple[float, ...]
    u_max: tuple[float, ...]
    dt: float = 1.0 / 30.0
    saturation: str = "erf"
    pinv_threshold: float = 1e-2

    def __post_init__(self) -> None:
        lo, hi = check_limits(self.u_min, self.u_max)
        object.__setattr__(self, "u_min", tuple(float(x) for x in lo))
        object.__setattr__(self, "u_max", tuple(float(x) for x in hi))
        check_positive(self.dt, "dt")
        if self.saturation not in SATURATIONS:
            raise ConfigError(
                f"unknown saturation {self.saturation!r}; expected one of {sorted(SATURATIONS)}"
            )
        if not 0.0 < float(self.pinv_threshold) < 1.0:
            raise ConfigError(f"pinv_threshold must be in (0, 1), got {self.pinv_threshold}")

    @property
    def n_joints(self) -> int:
        """Number of joints ``q``."""
        return len(self.u_min)


class ControlOutput(NamedTuple):
    """One control step.

    Attributes
    ----------
    u : ndarray, shape (q,)
        Joint velocity to apply, rad/s, always finite and inside the limits.
    v : ndarray, shape (q,)
        Designed (commanded, pre-saturation) velocity, rad/s; zeros on a fault.
    e1 : ndarray, shape (p,)
        Feature error ``s - s_d`` (feature units); NaN when the features were unusable.
    fault : bool
        True when no finite command could be computed (then ``u = 0``).
    reason : str
        ``"ok"`` or why the step faulted.
    estimator : str
        What the estimator did this step (see :class:`~shapeservo.estimation.UpdateInfo`).
    cond : float
        Condition number of ``J_hat``.
    """

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    e1: NDArray[np.float64]
    fault: bool = False
    reason: str = "ok"
    estimator: str = ""
    cond: float = float("nan")


class JacobianController(ABC):
    """Base class of the controllers that act through an estimated Jacobian ``J_hat``.

    Parameters
    ----------
    config : ControllerConfig
        Limits, period and saturation.
    estimator : JacobianEstimator
        Learns ``J_hat`` online; fed the features and the *applied* input every step.
    """

    name: ClassVar[str] = "base"

    def __init__(self, config: ControllerConfig, estimator: JacobianEstimator) -> None:
        if estimator.q != config.n_joints:
            raise ConfigError(
                f"estimator has q = {estimator.q} joints but the limits name {config.n_joints}"
            )
        if abs(estimator.dt - config.dt) > 1e-12:
            raise ConfigError(
                f"estimator dt = {estimator.dt} differs from controller dt = {config.dt}"
            )
        self.config = config
        self.estimator = estimator
        self.p, self.q = estimator.p, estimator.q
        self.saturation: Saturation = make_saturation(config.saturation, config.u_min, config.u_max)
        self.u_min = self.saturation.u_min
        self.u_max = self.saturation.u_max
        self.dt = config.dt
        self._zero_p = np.zeros(self.p)
        self._zero_p.setflags(write=False)
        self.n_faults = 0
        self._ready = False

    # ---------------------------------------------------------------- episode
    def reset(self, s0: ArrayLike, s_d: ArrayLike, J0: ArrayLike) -> None:
        """Start an episode at features ``s0`` towards the target ``s_d`` with ``J_hat = J0``.

        Raises :class:`~shapeservo.errors.ShapeError` on wrong shapes or non-finite values
        (this happens before any motion).
        """
        s0 = as_vector(s0, "s0", self.p)
        self.s_d = as_vector(s_d, "s_d", self.p)
        J0 = as_matrix(J0, "J0", (self.p, self.q))
        if not np.any(J0):
            raise ShapeError(
                "J0 is all zeros: its pseudo-inverse is zero, so the controller would command "
                "u = 0 forever; pass a nonzero initial Jacobian estimate (e.g. from "
                "shapeservo.estimation.explore_jacobian)"
            )
        self.estimator.reset(J0)
        self.k = 0
        self.u_prev = np.zeros(self.q)
        self.v_prev = np.zeros(self.q)
        self.n_faults = 0
        self.s_last = s0
        self._reset_law(s0)
        self._ready = True

    def set_target(self, s_d: ArrayLike) -> None:
        """Change the target features (feature units); the sliding surface restarts at 0."""
        self.s_d = as_vector(s_d, "s_d", self.p)
        self._retarget()

    def _retarget(self) -> None:  # noqa: B027 - optional hook
        """Hook: the target changed."""

    @abstractmethod
    def _reset_law(self, s0: NDArray[np.float64]) -> None:
        """Reset the law's own state."""

    @abstractmethod
    def _command(
        self,
        e1: NDArray[np.float64],
        s_d_dot: NDArray[np.float64],
        pinv: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Designed velocity ``v`` (rad/s) from the error and ``J_hat^+``."""

    def _after(  # noqa: B027 - optional hook
        self, e1: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> None:
        """Hook: update the law's state once ``u`` (applied) and ``v`` are known."""

    # ------------------------------------------------------------------- step
    def _fault(self, reason: str, e1: NDArray[np.float64] | None = None) -> ControlOutput:
        self.n_faults += 1
        zero = np.zeros(self.q)
        self.u_prev = zero
        self.v_prev = zero
        return ControlOutput(
            u=zero.copy(),
            v=zero.copy(),
            e1=np.full(self.p, np.nan) if e1 is None else e1,
            fault=True,
            reason=reason,
        )

    def step(
        self,
        s: ArrayLike,
        s_d_dot: ArrayLike | None = None,
        u_applied: ArrayLike | None = None,
    ) -> ControlOutput:
        """One control period: update ``J_hat``, compute ``v``, saturate to ``u``.

        Parameters
        ----------
        s : array_like, shape (p,)
            Measured features now (feature units).
        s_d_dot : array_like, shape (p,), optional
            Target velocity (feature units / s); zero for a fixed target.
        u_applied : array_like, shape (q,), optional
            What the arm really executed over the last period (rad/s), when it differs from
            the last returned ``u``; the estimator must be fed the applied input.

        Returns
        -------
        ControlOutput
            Never raises; ``u`` is finite and inside the limits.
        """
        if not self._ready:
            return self._fault("step() called before reset()")
        try:
            s = np.asarray(s, dtype=np.float64)
        except (TypeError, ValueError):
            return self._fault("features are not numeric")
        if s.shape != (self.p,):
            return self._fault(f"features have shape {s.shape}, expected ({self.p},)")
        if not all_finite(s):
            return self._fault("non-finite features")
        if s_d_dot is None:
            sd_dot = self._zero_p
        else:
            try:
                sd_dot = np.asarray(s_d_dot, dtype=np.float64)
            except (TypeError, ValueError):
                return self._fault("target velocity s_d_dot is not numeric")
            if sd_dot.shape != (self.p,) or not all_finite(sd_dot):
                return self._fault("bad target velocity s_d_dot")
        u_prev = self.u_prev
        if u_applied is not None:
            try:
                ua = np.asarray(u_applied, dtype=np.float64)
            except (TypeError, ValueError):
                ua = u_prev  # unusable report of the applied input: keep our own
            if ua.shape == (self.q,) and all_finite(ua):
                u_prev = ua
        info = self.estimator.update(
            s, u_prev if self.k > 0 else None, self.v_prev if self.k > 0 else None
        )
        self.s_last = s
        e1 = s - self.s_d
        # the estimator guarantees a finite, contiguous J_hat: call the kernel directly
        pinv, cond = damped_pinv_kernel(self.estimator._J, self.config.pinv_threshold)
        v = self._command(e1, sd_dot, pinv)
        if not all_finite(v):
            return self._fault("non-finite command", e1)
        u = clip(self.saturation(v), self.u_min, self.u_max)  # safety net
        if not all_finite(u):
            return self._fault("non-finite saturated command", e1)
        self._after(e1, u, v)
        self.u_prev, self.v_prev = u, v
        self.k += 1
        return ControlOutput(u=u, v=v, e1=e1, estimator=info.reason, cond=cond)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(p={self.p}, q={self.q}, estimator={self.estimator!r})"


def check_p_le_q(p: int, q: int) -> None:
    """Raise :class:`ShapeError` unless ``p <= q`` (needed for ``J J^+ = I``)."""
    if p > q:
        raise ShapeError(
            f"the controller needs p <= q (J J^+ = I): got p = {p} features for q = {q} joints; "
            "use a reduced feature map"
        )
