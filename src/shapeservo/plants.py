"""Analytic plants for tests and demos: features that respond to joint velocities.

Both execute the applied joint velocity exactly over one period, like the kinematic arm of
the paper, and expose the true Jacobian for checking estimators.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix, as_vector, check_positive

__all__ = ["LinearPlant", "NonlinearPlant"]


class LinearPlant:
    """``s_{k+1} = s_k + dt J u_k`` with a constant Jacobian ``J`` (p x q).

    Parameters
    ----------
    J : array_like, shape (p, q)
        True Jacobian (feature units per rad).
    s0 : array_like, shape (p,)
        Initial features.
    dt : float
        Period, s.
    disturbance : array_like, shape (p,), optional
        Constant additive feature rate (feature units / s), for robustness tests.
    """

    def __init__(
        self, J: ArrayLike, s0: ArrayLike, dt: float, disturbance: ArrayLike | None = None
    ) -> None:
        self._J = as_matrix(J, "J")
        p = self._J.shape[0]
        self.s0 = as_vector(s0, "s0", p)
        self.dt = check_positive(dt, "dt")
        self.d = np.zeros(p) if disturbance is None else as_vector(disturbance, "disturbance", p)
        self.reset()

    @property
    def p(self) -> int:
        return int(self._J.shape[0])

    @property
    def q(self) -> int:
        return int(self._J.shape[1])

    def reset(self) -> NDArray[np.float64]:
        """Back to ``s0``; returns the features."""
        self.s = self.s0.copy()
        return self.s.copy()

    def jacobian(self) -> NDArray[np.float64]:
        """The true ``J`` (p x q)."""
        return self._J.copy()

    def step(self, u: ArrayLike, duration: float | None = None) -> NDArray[np.float64]:
        """Apply ``u`` (rad/s) for ``duration`` s (default ``dt``); return the new features."""
        h = self.dt if duration is None else float(duration)
        self.s = self.s + h * (self._J @ as_vector(u, "u", self.q) + self.d)
        return self.s.copy()

    def measure(self) -> NDArray[np.float64]:
        """Current features (p,)."""
        return self.s.copy()


class NonlinearPlant:
    """Smooth nonlinear features of the joint positions, ``s = f(q)``, with ``J(q)`` varying.

    ``f(q) = A q + B sin(C q + b)`` with a well-conditioned ``A`` (p x q), ``B`` (p x p) and
    ``C`` (p x q) drawn from ``seed``; ``J(q) = A + B diag(cos(C q + b)) C``. The joints
    integrate the applied velocity exactly: ``q <- q + h u``.

    Parameters
    ----------
    n_features, n_joints : int
        ``p`` and ``q``.
    dt : float
        Period, s.
    seed : int
        Seed of the random matrices.
    nonlinearity : float
        Relative size of the sinusoidal part (0: linear).
    q0 : array_like, optional
        Initial joint positions (rad), default zeros.
    """

    def __init__(
        self,
        n_features: int = 6,
        n_joints: int = 6,
        dt: float = 1.0 / 30.0,
        seed: int = 0,
        nonlinearity: float = 0.3,
        q0: ArrayLike | None = None,
    ) -> None:
        rng = np.random.default_rng(seed)
        p, q = int(n_features), int(n_joints)
        U, _ = np.linalg.qr(rng.normal(size=(max(p, q), max(p, q))))
        self.A = U[:p, :q] * np.linspace(2.0, 1.0, q) * 10.0
        self.B = nonlinearity * 10.0 * rng.normal(size=(p, p)) / np.sqrt(p)
        self.C = rng.normal(size=(p, q)) / np.sqrt(q)
        self.b = rng.uniform(-np.pi, np.pi, size=p)
        self.dt = check_positive(dt, "dt")
        self.q0 = np.zeros(q) if q0 is None else as_vector(q0, "q0", q)
        self.p, self.q = p, q
        self.reset()

    def features(self, q: ArrayLike) -> NDArray[np.float64]:
        """``f(q)`` (p,) for joint positions ``q`` (rad)."""
        q = np.asarray(q, dtype=np.float64)
        return self.A @ q + self.B @ np.sin(self.C @ q + self.b)

    def jacobian(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """True ``J(q) = df/dq`` (p x q), at the current ``q`` by default."""
        q = self.qpos if q is None else np.asarray(q, dtype=np.float64)
        return self.A + (self.B * np.cos(self.C @ q + self.b)) @ self.C

    def reset(self, q0: ArrayLike | None = None) -> NDArray[np.float64]:
        """Back to ``q0``; returns the features."""
        self.qpos = (self.q0 if q0 is None else as_vector(q0, "q0", self.q)).copy()
        return self.measure()

    def step(self, u: ArrayLike, duration: float | None = None) -> NDArray[np.float64]:
        """Apply ``u`` (rad/s) for ``duration`` s (default ``dt``); return the new features."""
        h = self.dt if duration is None else float(duration)
        self.qpos = self.qpos + h * as_vector(u, "u", self.q)
        return self.measure()

    def measure(self) -> NDArray[np.float64]:
        """Current features (p,)."""
        return self.features(self.qpos)
