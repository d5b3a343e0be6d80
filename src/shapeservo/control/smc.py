"""The paper's integral sliding mode controller (eq. 9) with anti-windup and an adaptive gain.

One step, in order (see docs/paper-notes.md, section 7)::

    k = 0:  e1_0 = s_0 - s_d                       (so sigma1(0) = 0: no reaching phase)
    update J_hat from (s_k - s_{k-1}, u_{k-1})      (the estimator, applied input)
    e1     = s - s_d
    sigma1 = e1 - e1_0 + I1
    Theta1 = -eta1 phi_eps1(||sigma1||) sigma1
    v      = pinv_damped(J_hat) (s_d_dot - lambda1 e1 - k1 sigma1 + Theta1)
    u      = g(v), clipped again to the limits     (u = 0 and a fault if not finite)
    eta1  <- exact leaky step, capped at eta1_max
    I1    <- I1 + dt (lambda1 e1 - a J_hat (u - v))  (a = 1: anti-windup, a = 0: the paper)

``u`` in the anti-windup term is the input really executed: when the caller reports (through
``step(..., u_applied=...)``) that a safety rule changed the last output, the last integral
step is corrected to the executed input before anything else happens.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.control.base import ControllerConfig, JacobianController, check_p_le_q
from shapeservo.errors import ConfigError
from shapeservo.estimation.base import JacobianEstimator
from shapeservo.lyapunov import LyapunovCheck, LyapunovMonitor
from shapeservo.robust import adaptive_gain_step, phi

__all__ = ["ChatteringWarning", "IntegralSMC", "SMCConfig"]


class ChatteringWarning(UserWarning):
    """The discrete chattering condition ``dt (k1 + eta1_max / eps1) <= 1`` is violated."""


@dataclass(frozen=True)
class SMCConfig(ControllerConfig):
    """Gains of the integral SMC: the tuned settings of the default scene (features in px).

    ``k1 = lambda1 = 1`` as in the paper, ``eps1 = 1`` px (the paper-notes' 0.05 is for
    normalised features), ``eta1_max = 1``; the paper's literal gains are the ``paper``
    preset (:data:`shapeservo.control.PRESETS`).

    Attributes
    ----------
    k1 : float
        Sliding-surface gain, 1/s.
    lambda1 : float
        Error gain in the integral surface, 1/s (on sigma1 = 0 the error decays at this rate).
    eps1 : float
        Boundary layer of the robust term (feature units); ~1-5 % of a typical ``||e1(0)||``
        (default 1: features in px, errors of 20-60 px).
    gamma1 : float
        Leakage of the adaptive gain, 1/s.
    eta1_max : float
        Cap on the adaptive gain (feature units / s). The default 1.0 keeps the discrete
        chattering condition ``dt (k1 + eta1_max / eps1) <= 1`` at 30 Hz (also with the
        paper preset's ``eps1 = 0.05``).
    eta1_0 : float
        Initial adaptive gain.
    anti_windup : bool
        ``True`` (default): the integral subtracts ``J_hat (u - v)`` so the saturation deficit
        does not wind it up. ``False``: the paper's surface.
    robust : str
        How the robust term is sized. ``fixed``: ``eps1`` and ``eta1_max`` as given.
        ``measured``: at each :meth:`~IntegralSMC.reset`, from what was measured before the
        servoing -- the feature noise ``sigma_f`` (the exploration's still frames, feature
        units) and the initial estimate ``J0`` -- the disturbance bound on the sliding
        surface ``eta1_max = model_error * s_max(J0) ||m|| + 3 sqrt(2) ||sigma_f|| / dt``
        (``m_i = min(u_max,i, -u_min,i)``: the feature rate of a model error of that
        fraction at the limits, plus the differentiated noise at three standard deviations)
        and the boundary layer ``eps1 = max(eps1, 3 ||sigma_f||, dt eta1_max / (chattering_max
        - k1 dt))``, so that ``dt (k1 + eta1_max / eps1) <= chattering_max`` holds by
        construction; ``eps1`` and ``eta1_max`` of the config are then floors.
    model_error : float
        ``measured``: the fraction of the model's feature rate the robust term is sized to
        reject (dimensionless).
    chattering_max : float
        ``measured``: the chattering number ``dt (k1 + eta1_max / eps1)`` the sizing aims
        at, in (0, 1].
    """

    k1: float = 1.0
    lambda1: float = 1.0
    eps1: float = 1.0
    gamma1: float = 0.5
    eta1_max: float = 1.0
    eta1_0: float = 0.0
    anti_windup: bool = True
    robust: str = "fixed"
    model_error: float = 0.5
    chattering_max: float = 0.9

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("k1", "lambda1", "gamma1", "eta1_max", "eta1_0", "model_error"):
            check_positive(getattr(self, name), name, allow_zero=True)
        check_positive(self.eps1, "eps1")
        if self.eta1_0 > self.eta1_max:
            raise ConfigError(f"eta1_0 = {self.eta1_0} exceeds eta1_max = {self.eta1_max}")
        if self.robust not in ("fixed", "measured"):
            raise ConfigError(f"robust must be 'fixed' or 'measured', got {self.robust!r}")
        if not 0.0 < float(self.chattering_max) <= 1.0:
            raise ConfigError(f"chattering_max must be in (0, 1], got {self.chattering_max}")
        if self.robust == "measured":
            if self.dt * self.k1 >= self.chattering_max:
                raise ConfigError(
                    f"dt k1 = {self.dt * self.k1:.3g} leaves no room under chattering_max = "
                    f"{self.chattering_max} for the robust term; lower k1 or dt"
                )
        elif self.chattering_number > 1.0:
            warnings.warn(
                f"dt (k1 + eta1_max / eps1) = {self.chattering_number:.3g} > 1: the discrete "
                "loop will chatter once the adaptive gain grows; lower eta1_max or raise eps1",
                ChatteringWarning,
                stacklevel=3,
            )

    @property
    def chattering_number(self) -> float:
        """``dt (k1 + eta1_max / eps1)``; must be <= 1 for a chattering-free discrete loop."""
        return self.dt * (self.k1 + self.eta1_max / self.eps1)


class IntegralSMC(JacobianController):
    """Integral sliding mode shape controller (the paper's eq. 9, corrected; see module doc).

    Parameters
    ----------
    config : SMCConfig
        Limits, period, saturation and gains.
    estimator : JacobianEstimator
        Online Jacobian estimator (the paper's law by default, see
        :func:`shapeservo.estimation.make_estimator`). Needs ``p <= q``.

    Attributes (state, after each step)
    -----------------------------------
    sigma1 : ndarray (p,)
        Sliding variable, feature units.
    eta1 : float
        Adaptive gain.
    I1 : ndarray (p,)
        Integral part of the surface.
    """

    name: ClassVar[str] = "smc"
    config: SMCConfig

    def __init__(self, config: SMCConfig, estimator: JacobianEstimator) -> None:
        check_p_le_q(estimator.p, estimator.q)
        super().__init__(config, estimator)
        self._a = 1.0 if config.anti_windup else 0.0

    def _reset_law(self, s0: NDArray[np.float64]) -> None:
        self.e1_0 = s0 - self.s_d
        self.I1 = np.zeros(self.p)
        self.sigma1 = np.zeros(self.p)
        self.theta1 = np.zeros(self.p)
        self.eta1 = float(self.config.eta1_0)
        self._restart = False
        self.eta1_max, self.eps1 = self._robust_size()

    def _robust_size(self) -> tuple[float, float]:
        """``(eta1_max, eps1)`` of this episode (see ``SMCConfig.robust``)."""
        c = self.config
        if c.robust == "fixed":
            return float(c.eta1_max), float(c.eps1)
        J = self.estimator._J
        m = np.minimum(self.u_max, -self.u_min)
        s_max = float(np.linalg.norm(J, 2)) if np.all(np.isfinite(J)) else 0.0
        noise = float(np.sqrt(self.estimator._noise2))
        eta = c.model_error * s_max * float(np.linalg.norm(m)) + 3.0 * np.sqrt(2.0) * noise / c.dt
        eta = max(eta, float(c.eta1_max))
        eps = max(float(c.eps1), 3.0 * noise, c.dt * eta / (c.chattering_max - c.k1 * c.dt))
        return eta, eps

    def _retarget(self) -> None:
        # Restart the surface at the next frame's error so sigma1 is 0 again (the features
        # of that frame, not the last ones: a camera move changes both s and s_d).
        self._restart = True

    def _jump(self) -> None:
        self._restart = True

    def _command(
        self,
        e1: NDArray[np.float64],
        s_d_dot: NDArray[np.float64],
        pinv: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        c = self.config
        if self._restart:
            self._restart = False
            self.e1_0 = e1.copy()
            self.I1 = np.zeros(self.p)
        v, self.sigma1, self.theta1, self._r = _smc_command(
            e1, self.e1_0, self.I1, self.eta1, self.eps1, c.k1, c.lambda1, s_d_dot, pinv
        )
        return v

    def _after(
        self, e1: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> None:
        c = self.config
        self.eta1 = adaptive_gain_step(self.eta1, self._r, c.gamma1, self.eps1, c.dt, self.eta1_max)
        self.I1 = _smc_integral(self.I1, e1, u, v, self.estimator._J, c.lambda1, self._a, c.dt)

    def _executed(self, u_returned: NDArray[np.float64], u_executed: NDArray[np.float64]) -> None:
        # the last integral step used the returned u; the anti-windup term must see the
        # executed one: I1 += -a dt J_hat (u_executed - u_returned)
        if self._a != 0.0:
            self.I1 = self.I1 - (self._a * self.dt) * (
                self.estimator._J @ (u_executed - u_returned)
            )

    def diagnostics(self) -> dict[str, float | NDArray[np.float64]]:
        """After this step: ``sigma1`` (p,), the adaptive gain ``eta1``, the episode's
        robust sizing ``eta1_max`` and ``eps1`` (feature units / s, feature units), and
        the base class's ``innovation`` and ``allocation_scale`` where they apply."""
        return {
            "sigma1": self.sigma1,
            "eta1": float(self.eta1),
            "eta1_max": self.eta1_max,
            "eps1": self.eps1,
            **super().diagnostics(),
        }

    def counters(self) -> dict[str, int]:
        """``n_faults`` and ``n_jumps`` (frames the innovation gate took for a jump)."""
        return {**super().counters(), "n_jumps": int(self.n_jumps)}

    def lyapunov_monitor(self, dt: float) -> SMCLyapunov:
        """The section-6 bound's monitor of this controller and its estimator
        (:class:`~shapeservo.lyapunov.LyapunovMonitor`; the design bounds are the adaptive
        gains' caps ``eta1_max`` and the estimator's ``eta2_max``)."""
        return SMCLyapunov(self, dt)


class SMCLyapunov:
    """The Lyapunov monitor of one :class:`IntegralSMC`: reads ``sigma1``, ``eta1`` and,
    where the estimator has a sliding surface (the paper's law), ``sigma2``, ``eta2`` each
    recorded step."""

    def __init__(self, controller: IntegralSMC, dt: float) -> None:
        c, est = controller.config, controller.estimator
        part2 = est.lyapunov_terms()
        self.controller = controller
        self.has2 = part2 is not None
        gains2 = part2 or {}
        self.monitor = LyapunovMonitor(
            dt,
            k1=c.k1,
            gamma1=c.gamma1,
            eps1=controller.eps1,
            k2=gains2.get("k2"),
            gamma2=gains2.get("gamma2"),
            eps2=gains2.get("eps2"),
            # the design bounds: the largest disturbances the adaptive gains can reach
            # (with robust = "measured": sized from the noise and J0 measured beforehand)
            eta1_bound=controller.eta1_max,
            eta2_bound=gains2.get("eta_max"),
        )
        #: (step count, features, J_hat) of the last recorded step, for the innovation
        self._last: tuple[int, NDArray[np.float64], NDArray[np.float64]] | None = None

    def record(self, measured: bool = True) -> None:
        """Record this step's sliding variables, adaptive gains and feature innovation
        ``nu = (s_k - s_{k-1}) - dt J_hat_{k-1} u_{k-1}`` (from the last recorded step's
        ``J_hat``; ``None`` when the controller did not step exactly once since).
        ``measured``: whether the step's features are a full measurement (perception status
        ``ok``; see :meth:`~shapeservo.lyapunov.LyapunovMonitor.record`)."""
        ctl = self.controller
        d2 = ctl.estimator.diagnostics() if self.has2 else {}
        nu = None
        if self._last is not None and ctl.k == self._last[0] + 1:
            _, s_prev, J_prev = self._last
            nu = (ctl.s_last - s_prev) - ctl.dt * (J_prev @ ctl.u_executed)
        self._last = (ctl.k, np.array(ctl.s_last), np.array(ctl.estimator._J))
        self.monitor.record(
            ctl.sigma1,
            ctl.eta1,
            d2["sigma2"] if self.monitor.has2 else None,
            float(d2.get("eta2", math.nan)),  # type: ignore[arg-type]
            innovation=nu,
            measured=measured,
        )

    def __len__(self) -> int:
        return len(self.monitor)

    def check(self) -> LyapunovCheck:
        """The bound over the recorded steps."""
        return self.monitor.check()


@numba.njit(cache=True)
def _smc_command(e1, e1_0, I1, eta1, eps1, k1, lambda1, s_d_dot, pinv):  # type: ignore[no-untyped-def]  # pragma: no cover
    """sigma1 = e1 - e1_0 + I1; Theta1 = -eta1 phi(|sigma1|) sigma1; v = pinv (...)."""
    sigma1 = e1 - e1_0 + I1
    r = math.sqrt(np.dot(sigma1, sigma1))
    theta1 = (-eta1 * phi(r, eps1)) * sigma1
    v = pinv @ (s_d_dot - lambda1 * e1 - k1 * sigma1 + theta1)
    return v, sigma1, theta1, r


@numba.njit(cache=True)
def _smc_integral(I1, e1, u, v, J, lambda1, a, dt):  # type: ignore[no-untyped-def]  # pragma: no cover
    """I1 + dt (lambda1 e1 - a J (u - v))."""
    drive = lambda1 * e1
    if a != 0.0:
        drive = drive - a * (J @ (u - v))
    return I1 + dt * drive
