"""The interface every Jacobian estimator implements, with the shared safeguards.

An estimator keeps ``J_hat`` (p x q, feature units per rad) and is fed, once per control
period, the new feature vector ``s_k`` and the input *applied* over the previous period
``u_{k-1}`` (rad/s) -- never the commanded one, since only the applied input caused the change.
The base class handles the bookkeeping common to all laws:

- the first call only stores ``s_0``;
- a dead-zone: when ``||u_{k-1}|| < deadzone`` nothing is learned (no excitation);
- a rejected update (non-finite result) leaves ``J_hat`` unchanged and is counted;
- a cap on the Frobenius norm ``||J_hat||_F <= frobenius_cap``;
- an optional longer baseline ``window = m``: the law is fed the mean feature rate over the
  last ``m`` periods, ``y = (s_k - s_{k-m}) / (m dt)``, with the mean applied input over the
  same periods. Pixel noise on ``s`` then weighs ``m`` times less against the motion; ``m = 1``
  is the paper's frame-to-frame pairing (the learning laws' default is 5). ``window = "auto"``
  chooses ``m`` at every update from the measured feature noise and the motion: the
  smallest ``m <= window_max`` whose change ``m dt ||J_hat u||`` is ``window_snr`` times the
  noise of the difference ``sqrt(2) ||sigma||``, i.e. ``m = ceil(window_snr sqrt(2)
  ||sigma|| / (dt ||J_hat u||))``; 1 frame without noise (or while it is unknown), longer
  while the motion is slow against the noise. The last choice is in :meth:`diagnostics`.
- feature noise (:meth:`JacobianEstimator.set_feature_noise`, e.g. measured from the still frames
  of the exploration, and raised by the controller to the level it measures on the servo's own
  frames, ``JacobianController.motion_noise2``): with a per-feature standard deviation ``sigma``
  the noise on ``y`` is ``sigma_y = sqrt(2) sigma / (m dt)``; with the signal ``S^2 = max(||J_hat
  u||^2, ||y||^2 - ||sigma_y||^2)`` and ``snr^2 = S^2 / ||sigma_y||^2``, the law is fed the shrunk
  innovation ``y_eff = J_hat u + snr^2 / (1 + snr^2) (y - J_hat u)`` (a Kalman-like gain: a move
  buried in the noise teaches little), and an update with ``snr < noise_snr`` is skipped (a noise
  dead-zone, reason ``"noise"``; off by default: on the fake world and the linear plant the shrunk
  update alone learnt better than skipping);
- a conditioning guard (:meth:`JacobianEstimator.floor_singular_values`): the controller
  lifts the singular values of ``J_hat`` to ``s_max / cond_max`` when its condition number
  runs past ``cond_max`` (counted in ``n_floored``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._kernels import all_finite
from shapeservo._validate import as_matrix, check_positive
from shapeservo.errors import ConfigError

__all__ = ["JacobianEstimator", "UpdateInfo"]


@dataclass(frozen=True, slots=True)
class UpdateInfo:
    """What one :meth:`JacobianEstimator.update` call did.

    Attributes
    ----------
    updated : bool
        ``J_hat`` changed.
    reason : str
        ``"updated"``, ``"first"`` (stored s_0), ``"deadzone"``, ``"rejected"`` (non-finite
        input or result) or ``"capped"`` (updated, then scaled to the Frobenius cap).
    """

    updated: bool
    reason: str


_FIRST = UpdateInfo(False, "first")
_REJECTED = UpdateInfo(False, "rejected")
_DEADZONE = UpdateInfo(False, "deadzone")
_NOISE = UpdateInfo(False, "noise")
_UPDATED = UpdateInfo(True, "updated")
_CAPPED = UpdateInfo(True, "capped")


class JacobianEstimator(ABC):
    """Online estimate of the deformation Jacobian ``J`` with ``ds/dt = J u``.

    Parameters
    ----------
    n_features : int
        ``p``, the number of shape features.
    n_joints : int
        ``q``, the number of joints (inputs).
    dt : float
        Control period, s.
    deadzone : float
        No update while ``||u_{k-1}|| < deadzone`` (rad/s). A good value is ~2 % of the
        smallest joint limit, more with noisy features (default 0.003: 6 % of the default
        scene's smallest limit).
    frobenius_cap : float
        Upper bound on ``||J_hat||_F`` (feature units per rad).
    window : int or "auto", optional
        Number of periods ``m`` of the difference fed to the law, or ``"auto"``: chosen at
        each update from the feature noise and the motion (see the module doc); default
        :attr:`default_window`.
    window_max : int
        Longest window ``"auto"`` may choose, periods (default 8).
    window_snr : float
        Ratio of the motion over the window to the noise of the difference that ``"auto"``
        asks for (default 3).
    feature_noise : float or array_like (p,)
        Standard deviation of the feature noise (feature units); 0 = unknown (no noise
        weighting). Usually set from the exploration with :meth:`set_feature_noise`.
    noise_snr : float
        Updates whose signal-to-noise ratio is below this are skipped (see the module doc);
        0 (default): none, the shrunk innovation alone sizes the update.
    cond_max : float
        Condition number beyond which the controller floors the singular values of
        ``J_hat`` (see :meth:`floor_singular_values`). The default 3000 is above the
        explored ``J0`` of the default view (689 from images, 1973 with perfect perception)
        and far below a runaway estimate (1e5-1e9 seen after a camera move).
    """

    name: ClassVar[str] = "base"
    #: Whether :meth:`update` uses the commanded ``v_{k-1}`` (the paper's literal law does).
    needs_command: ClassVar[bool] = False
    #: ``window`` when none is given: 5 periods for the learning laws; 1 for the literal law.
    #: (``"auto"`` predicts better offline on the MuJoCo cable but learnt worse in closed loop
    #: on the PyElastica rod and the simulated UR arm, whose dynamics the still-frame noise
    #: does not show: docs/benchmark.md, the estimators offline.)
    default_window: ClassVar[int | str] = 5

    def __init__(
        self,
        n_features: int,
        n_joints: int,
        *,
        dt: float,
        deadzone: float = 3e-3,
        frobenius_cap: float = 1e4,
        window: int | str | None = None,
        window_max: int = 8,
        window_snr: float = 3.0,
        feature_noise: float | ArrayLike = 0.0,
        noise_snr: float = 0.0,
        cond_max: float = 3e3,
    ) -> None:
        if window is None:
            window = self.default_window
        if isinstance(window_max, bool) or not isinstance(window_max, int) or window_max < 1:
            raise ConfigError(f"window_max must be an integer >= 1, got {window_max!r}")
        self.auto_window = window == "auto"
        if self.auto_window:
            window = window_max
        elif (
            isinstance(window, bool)
            or not isinstance(window, int | float)
            or int(window) != window
            or window < 1
        ):
            raise ConfigError(f"window must be an integer >= 1 or 'auto', got {window!r}")
        #: the longest window (``window_max`` with ``"auto"``), periods
        self.window = int(window)
        self.window_snr = check_positive(window_snr, "window_snr")
        #: the window of the last update, periods
        self.last_window = 1 if self.auto_window else self.window
        if int(n_features) < 1 or int(n_joints) < 1:
            raise ConfigError(
                f"n_features and n_joints must be >= 1, got {n_features} and {n_joints}"
            )
        self.p = int(n_features)
        self.q = int(n_joints)
        self.dt = check_positive(dt, "dt")
        self.deadzone = check_positive(deadzone, "deadzone", allow_zero=True)
        self.frobenius_cap = check_positive(frobenius_cap, "frobenius_cap")
        self.noise_snr = check_positive(noise_snr, "noise_snr", allow_zero=True)
        self.cond_max = check_positive(cond_max, "cond_max")
        if self.cond_max < 1.0:
            raise ConfigError(f"cond_max must be >= 1, got {cond_max}")
        self.set_feature_noise(feature_noise)
        self.n_floored = 0
        self.n_noise = 0
        self._J = np.zeros((self.p, self.q))
        self._s_prev: NDArray[np.float64] | None = None
        self._s_hist: deque[NDArray[np.float64]] = deque(maxlen=self.window + 1)
        self._u_hist: deque[NDArray[np.float64]] = deque(maxlen=self.window)
        self.n_updates = 0
        self.n_rejected = 0
        self.n_deadzone = 0

    # ------------------------------------------------------------------ noise
    def set_feature_noise(self, sigma: float | ArrayLike) -> None:
        """Standard deviation of the feature noise, scalar or per feature (feature units).

        0 (everywhere) turns the noise weighting off. Raises :class:`ConfigError` on
        negative, non-finite or wrongly sized values.
        """
        arr = np.asarray(sigma, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(self.p, float(arr))
        if arr.shape != (self.p,) or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
            raise ConfigError(
                f"feature_noise must be a finite value >= 0 or {self.p} of them, got {sigma!r}"
            )
        self.feature_noise = arr
        self._noise2 = float(arr @ arr)

    def floor_singular_values(self) -> float:
        """Lift the singular values of ``J_hat`` to ``s_max / cond_max``; return the old cond.

        Keeps the singular vectors (what the estimate knows about the directions) and only
        bounds how weak a direction it may claim, so ``J_hat^+`` cannot amplify noise and
        model error by more than ``cond_max / s_max``.
        """
        U, s, Vt = np.linalg.svd(self._J, full_matrices=False)
        if s.size == 0 or not s[0] > 0.0:
            return float("inf")
        old = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
        self._J = (U * np.maximum(s, s[0] / self.cond_max)) @ Vt
        self.n_floored += 1
        return old

    # ------------------------------------------------------------------ state
    @property
    def J(self) -> NDArray[np.float64]:
        """Current estimate ``J_hat`` (p x q), read-only view."""
        view = self._J.view()
        view.setflags(write=False)
        return view

    def reset(self, J0: ArrayLike) -> None:
        """Start again from the estimate ``J0`` (p x q); forget the stored features."""
        J0 = as_matrix(J0, "J0", (self.p, self.q))
        self._J = J0.copy()
        self._s_prev = None
        self._s_hist.clear()
        self._u_hist.clear()
        self.n_updates = self.n_rejected = self.n_deadzone = 0
        self.n_floored = self.n_noise = 0
        self._reset_law()

    def forget(self) -> None:
        """Forget what was learnt from the past, keep ``J_hat``: the stored features, the
        window's history and the law's own memory (covariances, integrals). The next
        :meth:`update` only stores its features. For a change the estimate no longer
        predicts (e.g. a camera move: the feature jump must not be learnt as motion)."""
        self._s_prev = None
        self._s_hist.clear()
        self._u_hist.clear()
        self._reset_law()

    def _reset_law(self) -> None:  # noqa: B027 - optional hook
        """Reset the law's own state (covariances, integrals). Override when there is any."""

    # ------------------------------------------------------------------ update
    def update(
        self,
        s: NDArray[np.float64],
        u_prev: NDArray[np.float64] | None,
        v_prev: NDArray[np.float64] | None = None,
    ) -> UpdateInfo:
        """Feed the new features ``s_k`` and the input applied since the last call.

        Never raises on bad values: non-finite or wrongly shaped data is rejected and
        ``J_hat`` is left unchanged.

        Parameters
        ----------
        s : ndarray, shape (p,)
            Features now (feature units).
        u_prev : ndarray, shape (q,) or None
            Applied joint velocity over the last period (rad/s); ``None`` on the first call.
        v_prev : ndarray, shape (q,), optional
            Commanded joint velocity over the last period (used only by the literal law).
        """
        s = np.asarray(s, dtype=np.float64)
        if s.shape != (self.p,) or not all_finite(s):
            self.n_rejected += 1
            self._s_hist.clear()
            self._u_hist.clear()
            return _REJECTED
        s_prev, self._s_prev = self._s_prev, s.copy()
        if s_prev is None or u_prev is None:
            self._first(s)
            return _FIRST
        u = np.asarray(u_prev, dtype=np.float64)
        if u.shape != (self.q,) or not all_finite(u):
            self.n_rejected += 1
            self._s_hist.clear()
            self._u_hist.clear()
            return _REJECTED
        if self.window == 1 or (self.auto_window and self._noise2 <= 0.0):
            y = (s - s_prev) / self.dt  # no noise: "auto" is the frame-to-frame pairing
            n = 1
        else:
            if not self._s_hist:
                self._s_hist.append(s_prev)
            self._s_hist.append(s.copy())
            self._u_hist.append(u.copy())
            n = len(self._u_hist)
            if self.auto_window:
                n = min(n, self._auto_window(u))
                self.last_window = n
                if n == 1:
                    y = (s - s_prev) / self.dt
                else:
                    y = (s - self._s_hist[-1 - n]) / (n * self.dt)
                    # the sum of arrays, not np.mean: the same rounding, 2-3x faster
                    u = sum(self._u_hist[i] for i in range(-n, 0)) / n
            else:
                y = (s - self._s_hist[0]) / (n * self.dt)
                u = sum(self._u_hist) / n  # as np.mean(axis=0), to the bit, 2-3x faster
        if float(u @ u) < self.deadzone * self.deadzone:
            self.n_deadzone += 1
            self._skip(y)
            return _DEADZONE
        if self._noise2 > 0.0:
            noise2 = 2.0 * self._noise2 / (n * self.dt) ** 2  # n: the frames y spans
            pred = self._J @ u
            signal2 = max(float(pred @ pred), float(y @ y) - noise2)
            snr2 = signal2 / noise2
            if snr2 < self.noise_snr * self.noise_snr:
                self.n_noise += 1
                self._skip(y)
                return _NOISE
            y = pred + (snr2 / (1.0 + snr2)) * (y - pred)
        if not self.needs_command:
            v_prev = None
        elif v_prev is not None:
            try:
                v_prev = np.asarray(v_prev, dtype=np.float64)
            except (TypeError, ValueError):
                v_prev = None
            if v_prev is not None and (v_prev.shape != (self.q,) or not all_finite(v_prev)):
                v_prev = None
        new = self._law(y, u, v_prev)
        if new is None or not all_finite(new):
            self.n_rejected += 1
            return _REJECTED
        norm2 = float(np.vdot(new, new))
        info = _UPDATED
        if norm2 > self.frobenius_cap * self.frobenius_cap:
            new = new * (self.frobenius_cap / np.sqrt(norm2))
            info = _CAPPED
        self._J = new
        self.n_updates += 1
        return info

    def _auto_window(self, u: NDArray[np.float64]) -> int:
        """The ``"auto"`` window for the input ``u`` just applied (see the module doc)."""
        pred = self._J @ u
        rate = math.sqrt(float(pred @ pred)) * self.dt
        if self._noise2 <= 0.0 or rate <= 0.0:  # no noise, or still (the dead-zone's case)
            return 1
        need = self.window_snr * math.sqrt(2.0 * self._noise2)
        if rate * self.window <= need:
            return self.window
        return max(1, math.ceil(need / rate))

    def _first(self, s: NDArray[np.float64]) -> None:  # noqa: B027 - optional hook
        """Hook called with ``s_0`` on the first update."""

    def _skip(self, y: NDArray[np.float64]) -> None:  # noqa: B027 - optional hook
        """Hook called when the dead-zone skips an update (``y`` = feature rate, units/s)."""

    @abstractmethod
    def _law(
        self, y: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64] | None
    ) -> NDArray[np.float64] | None:
        """Return the new ``J_hat`` from the measured feature rate ``y`` and applied ``u``."""

    # ------------------------------------------------ what the loop asks (hooks)
    def diagnostics(self) -> dict[str, float | NDArray[np.float64]]:
        """The law's internal state after this update, for the log: name -> a float or a
        (p,) array (feature units). Here ``window``: the periods of the last update's
        difference (see the module doc)."""
        return {"window": float(self.last_window)}

    def counters(self) -> dict[str, int]:
        """Counts over the episode, for the summary: updates made, skipped in the dead-zone,
        rejected, down-weighted as noise, and singular-value floorings."""
        return {
            "n_updates": int(self.n_updates),
            "n_deadzone": int(self.n_deadzone),
            "n_rejected": int(self.n_rejected),
            "n_noise": int(self.n_noise),
            "n_floored": int(self.n_floored),
        }

    def lyapunov_terms(self) -> dict[str, float] | None:
        """The gains of the law's own sliding surface for the Lyapunov bound (``k2``,
        ``gamma2``, ``eps2`` and the adaptive gain's cap ``eta_max``), or ``None`` when the
        law has no sliding surface (the default)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(p={self.p}, q={self.q}, dt={self.dt})"
