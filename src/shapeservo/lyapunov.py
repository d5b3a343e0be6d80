"""A Lyapunov monitor: log ``V(t)`` on a run and check the bound of the paper's section 6.

With ``V = 1/2 ||sigma1||^2 + 1/2 ||sigma2||^2 + 1/2 (eta1_hat - eta1)^2 + 1/2 (eta2_hat - eta2)^2``
(``eta_i`` the true bound of the lumped disturbance ``d_i`` on ``sigma_i' = -k_i sigma_i + Theta_i
+ d_i``), the proof gives::

    V(t) <= V(0) e^{-a t} + (b / a) (1 - e^{-a t})
    a = min(2 k1, 2 k2, gamma1, gamma2)       (= min(2, gamma1, gamma2) for unit gains)
    b = gamma1 eta1^2 / 2 + gamma2 eta2^2 / 2 + delta (eta1 eps1 + eta2 eps2),  delta = W(1/e)

The bound is loose; it is a consistency check on logged runs, not a performance claim.

Which ``eta_i`` and which parts (what the run summaries report):

- ``eta_i`` is the *design* bound when one is given (``eta1_bound``: the run summaries use
  the adaptive gain's cap ``eta1_max``, the largest disturbance the controller is built to
  reject). Then the check can fail: it does when the disturbance the run met (recovered
  from the logged sliding variables by finite differences, ``d_k = (sigma_{k+1} -
  sigma_k)/dt + k sigma_k - Theta_k``) exceeds the design for long enough to push ``V``
  over the bound -- the proof's assumption did not hold on that run. Without a design bound
  ``eta_i = sup ||d_i||`` over the run (the old behaviour): then ``b`` grows with the
  measured disturbance and the bound can hardly fail (kept for comparison).
- A part whose rate is 0 (the Jacobian law with ``k2 = 0``, the tuned default: the proof's
  ``sigma2' = -k2 sigma2 + ...`` has no decay then) would make ``a = 0`` and the bound only
  grow; such a part is left out of ``V`` and ``a`` (``parts`` says which were checked), so
  the check stays meaningful with ``k2 = 0``: it is the controller's part ``V1 =
  1/2 ||sigma1||^2 + 1/2 (eta1_hat - eta1)^2`` with ``a = min(2 k1, gamma1)``.
- Without the paper's Jacobian law (no ``sigma2``) the second terms are dropped.

Measurement noise (issue 22). ``sigma1 = e1 - e1_0 + I1`` carries the feature noise of its
frame and of the first one, ``n_k - n_0``, directly: it is output noise on the surface, not a
disturbance of its dynamics, and the finite-difference ``d_k`` above turns it into a
differenced noise of ``~sqrt(2) ||n|| / dt`` (0.8 px a frame at 30 Hz is ~30 px/s). Charging
that to ``eta1`` made the check fail on every good run under tight limits, where the design
``eta1`` is small, from the first frames on. When the monitor is given the feature
innovations ``nu_k = (s_k - s_{k-1}) - dt J_hat u_{k-1}`` it separates the two:

- the white part of the feature noise is estimated from the innovation's lag-1
  autocovariance, ``N^2 = max(0, -mean(nu_k . nu_{k-1}))`` (white noise differenced has
  lag-1 covariance ``-E||n||^2``; a model error, smooth, adds a positive part, so a broken
  estimate can only make ``N`` smaller and the check stricter);
- ``V`` is checked against the bound of the noise-free surface ``z = sigma1 - (n_k - n_0)``
  plus what the noise adds to ``V``: with ``||n_k - n_0|| <= n = 3 sqrt(2) N`` (three
  standard deviations) and ``1/2 ||z||^2 <= bound - 1/2 (eta_hat - eta)^2``, ``V <= bound +
  sqrt(2 (bound - 1/2 (eta_hat - eta)^2)) n + n^2 / 2``.

Without innovations (or with a noise-free signal) the allowance is 0 and the check is the
section-6 bound itself.

Frames that are not a full measurement (issue 22). The proof assumes the features are the
cable's, up to that noise. A frame the perception marks as not one (``gap``: a stretch of the
cable bridged under an occluder; any status but ``ok``) is partly inferred, and its error is
neither white nor small: on the occluded row of 100 targets the first control frames under a
bridge jumped by 8-22 feature units (a disturbance of 255-654 feature units/s against a
design ``eta1`` of 204), which failed the check on 12 of the 81 runs that converged with
an ``ok`` frame (on all 81 it holds with those frames left out; docs/robustness.md). Such
steps are recorded with ``measured=False``: they are not checked, their innovations are
not used for the noise, and the bound starts again from ``V`` at the first measured step
after them (a hybrid system's jump: the section-6 bound holds between jumps). ``checked``
says what fraction of the steps was checked (a stretch's first step, where the bound
starts, is not counted: measured frames that come one at a time between bridged ones are
not checked at all). A run whose measured frames break the bound still fails: every
measured stretch is held to it from its own start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import check_positive
from shapeservo.robust import LEMMA1_DELTA, phi

__all__ = ["LyapunovCheck", "LyapunovMonitor"]


@dataclass(frozen=True)
class LyapunovCheck:
    """Result of :meth:`LyapunovMonitor.check`.

    Attributes
    ----------
    t : ndarray (n,)
        Times, s.
    V : ndarray (n,)
        Logged Lyapunov function.
    bound : ndarray (n,)
        The section-6 bound, plus the measurement-noise allowance (module doc).
    holds : bool
        ``V <= bound`` at every logged step (with a relative tolerance of 1e-9).
    eta1, eta2 : float
        Measured disturbance bounds ``sup ||d_i||``.
    margin : float
        ``min(bound - V)``.
    a : float
        The rate used (1/s).
    parts : str
        ``"sigma1"`` or ``"sigma1+sigma2"``: the parts of ``V`` checked.
    d1_max : float
        ``sup ||d1||`` measured on the run, between measured frames (equals ``eta1`` without a
        design bound).
    noise : float
        White feature noise estimated from the innovations, RMS of ``||n||`` (feature units);
        0 without innovations.
    checked : float
        Fraction of the steps checked: those recorded as measured, but for the first of each
        stretch of measured steps, where the bound starts at ``V`` (the module doc); ``bound``
        is NaN at the steps not measured. With none checked, ``holds`` is vacuous (the loop
        then reports no check).
    """

    t: NDArray[np.float64]
    V: NDArray[np.float64]
    bound: NDArray[np.float64]
    holds: bool
    eta1: float
    eta2: float
    margin: float
    a: float = float("nan")
    parts: str = "sigma1"
    d1_max: float = float("nan")
    noise: float = 0.0
    checked: float = 1.0


class LyapunovMonitor:
    """Logs the sliding variables and adaptive gains of a run and checks the bound.

    Parameters
    ----------
    dt : float
        Control period, s.
    k1, gamma1, eps1 : float
        Controller gains (see :class:`~shapeservo.control.SMCConfig`).
    k2, gamma2, eps2 : float, optional
        Jacobian-law gains; omit when the estimator has no sliding variable.
    eta1_bound, eta2_bound : float, optional
        Design bounds on the disturbances (see the module doc); ``None``: measured.
    """

    def __init__(
        self,
        dt: float,
        *,
        k1: float,
        gamma1: float,
        eps1: float,
        k2: float | None = None,
        gamma2: float | None = None,
        eps2: float | None = None,
        eta1_bound: float | None = None,
        eta2_bound: float | None = None,
    ) -> None:
        self.dt = check_positive(dt, "dt")
        self.eta1_bound = (
            None if eta1_bound is None else check_positive(eta1_bound, "eta1_bound", True)
        )
        self.eta2_bound = (
            None if eta2_bound is None else check_positive(eta2_bound, "eta2_bound", True)
        )
        self.k1, self.gamma1, self.eps1 = k1, gamma1, eps1
        self.has2 = k2 is not None and gamma2 is not None and eps2 is not None
        self.k2, self.gamma2, self.eps2 = k2, gamma2, eps2
        self._sigma1: list[NDArray[np.float64]] = []
        self._sigma2: list[NDArray[np.float64]] = []
        self._eta1: list[float] = []
        self._eta2: list[float] = []
        self._nu: list[NDArray[np.float64]] = []
        self._measured: list[bool] = []

    def record(
        self,
        sigma1: ArrayLike,
        eta1: float,
        sigma2: ArrayLike | None = None,
        eta2: float | None = None,
        innovation: ArrayLike | None = None,
        measured: bool = True,
    ) -> None:
        """Log one step (call after each controller step).

        ``innovation``: the step's feature innovation ``nu_k`` (p,), feature units, or
        ``None`` where it is not known (the first step, a skipped frame). ``measured``:
        whether the step's features are a full measurement (perception status ``ok``); the
        others are not checked (see the module doc).
        """
        self._sigma1.append(np.array(sigma1, dtype=np.float64))
        p = self._sigma1[-1].shape  # the innovation is of the features, as sigma1
        # an innovation is the measurement's only between two measured frames
        known = innovation is not None and measured and bool(self._measured and self._measured[-1])
        self._nu.append(np.array(innovation, dtype=np.float64) if known else np.full(p, np.nan))
        self._measured.append(bool(measured))
        self._eta1.append(float(eta1))
        if self.has2:
            self._sigma2.append(np.array(sigma2, dtype=np.float64))
            self._eta2.append(float(eta2 if eta2 is not None else 0.0))

    def __len__(self) -> int:
        return len(self._sigma1)

    def _disturbance(
        self, sig: NDArray[np.float64], eta: NDArray[np.float64], k: float, eps: float
    ) -> float:
        """``sup ||d||`` with ``d_k = (sigma_{k+1} - sigma_k)/dt + k sigma_k - Theta_k``, over
        the steps between two measured frames (0 without any)."""
        meas = np.array(self._measured, dtype=bool)
        pair = meas[1:] & meas[:-1]
        if len(sig) < 2 or not pair.any():
            return 0.0
        theta = np.array(
            [-e * phi(float(np.linalg.norm(s)), eps) * s for s, e in zip(sig, eta, strict=True)]
        )
        d = np.diff(sig, axis=0) / self.dt + k * sig[:-1] - theta[:-1]
        return float(np.max(np.linalg.norm(d[pair], axis=1)))

    def noise(self) -> float:
        """White feature noise ``N`` (feature units, RMS of ``||n||``) from the logged
        innovations' lag-1 autocovariance (module doc); 0 when none were logged."""
        if len(self._nu) < 3:
            return 0.0
        nu = np.array(self._nu)
        prod = np.sum(nu[1:] * nu[:-1], axis=1)
        prod = prod[np.isfinite(prod)]
        if prod.size == 0:
            return 0.0
        return float(np.sqrt(max(0.0, -float(np.mean(prod)))))

    def check(self) -> LyapunovCheck:
        """Compute ``V``, the bound and whether it holds over the logged run."""
        s1 = np.array(self._sigma1)
        e1 = np.array(self._eta1)
        n = len(s1)
        t = np.arange(n) * self.dt
        d1 = self._disturbance(s1, e1, self.k1, self.eps1)
        eta1 = d1 if self.eta1_bound is None else self.eta1_bound
        V = 0.5 * np.sum(s1 * s1, axis=1) + 0.5 * (e1 - eta1) ** 2
        gain_terms = 0.5 * (e1 - eta1) ** 2
        a = min(2.0 * self.k1, self.gamma1)
        b = 0.5 * self.gamma1 * eta1**2 + LEMMA1_DELTA * eta1 * self.eps1
        eta2 = 0.0
        parts = "sigma1"
        if self.has2:
            assert self.k2 is not None and self.gamma2 is not None and self.eps2 is not None
            a2 = min(2.0 * self.k2, self.gamma2)
            if a2 > 0.0 or a <= 0.0:
                s2 = np.array(self._sigma2)
                e2 = np.array(self._eta2)
                d2 = self._disturbance(s2, e2, self.k2, self.eps2)
                eta2 = d2 if self.eta2_bound is None else self.eta2_bound
                V = V + 0.5 * np.sum(s2 * s2, axis=1) + 0.5 * (e2 - eta2) ** 2
                gain_terms = gain_terms + 0.5 * (e2 - eta2) ** 2
                a = min(a, a2)
                b += 0.5 * self.gamma2 * eta2**2 + LEMMA1_DELTA * eta2 * self.eps2
                parts = "sigma1+sigma2"
        # each stretch of measured steps is held to the bound from its own first step
        meas = np.array(self._measured, dtype=bool)
        first = meas & ~np.concatenate(([False], meas[:-1]))
        start = np.maximum.accumulate(np.where(first, np.arange(n), 0))
        ts, V0 = t - t[start], V[start]
        if a > 0:
            decay = np.exp(-a * ts)
            bound = V0 * decay + (b / a) * (1.0 - decay)
        else:
            bound = V0 + b * ts
        noise = self.noise()
        nn = 3.0 * np.sqrt(2.0) * noise  # ||n_k - n_0|| at three standard deviations
        if nn > 0.0:
            bound = bound + np.sqrt(2.0 * np.maximum(bound - gain_terms, 0.0)) * nn + 0.5 * nn**2
        bound = np.where(meas, bound, np.nan)
        # a stretch's first step is its bound's start (bound = V): what is checked is how V
        # moves from there, so a run whose measured frames come one at a time is not checked
        checked = meas & (ts > 0.0)
        slack = (bound - V)[checked]
        tol = 1e-9 * np.maximum(1.0, np.abs(bound[checked]))
        holds = bool(np.all(slack >= -tol))
        return LyapunovCheck(
            t=t,
            V=V,
            bound=bound,
            holds=holds,
            eta1=eta1,
            eta2=eta2,
            margin=float(slack.min()) if slack.size else float("nan"),
            a=float(a),
            parts=parts,
            d1_max=d1,
            noise=noise,
            checked=float(checked.mean()) if n else 1.0,
        )
