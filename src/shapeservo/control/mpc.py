"""Model-predictive baseline: a constrained QP over a short horizon, solved by OSQP.

Prediction model (the same estimated Jacobian the other controllers use)::

    e_{i+1} = e_i + dt (J_hat u_i - s_d_dot),   e_0 = s - s_d,   i = 0 .. N-1

Cost, minimised over ``u_0 .. u_{N-1}`` subject to ``u_min <= u_i <= u_max``::

    1/2 sum_{i=1..N} w_i q_weight ||e_i||^2            (w_N = terminal_weight, else 1)
  + 1/2 sum_{i=0..N-1} r_weight ||u_i||^2
  + 1/2 sum_{i=0..N-1} rate_weight ||u_i - u_{i-1}||^2  (u_{-1} = the last applied input)

The QP is written in the sparse (non-condensed) form with the predicted errors as extra
variables, ``x = [u_0 .. u_{N-1}, e_1 .. e_N]``: the Hessian is constant, the dynamics are
equality constraints whose only changing entries are ``-dt J_hat`` (updated in place when
``J_hat`` changes) and whose right-hand side carries ``e_0``. The problem is built once per
episode (:meth:`MPCController.reset`) and warm-started every step; the first input ``u_0`` is
returned. A solver failure (status other than solved / solved inaccurate, or a non-finite
solution) gives a clean zero command and is counted in :attr:`MPCController.n_solver_failures`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.control.base import ControllerConfig, JacobianController
from shapeservo.errors import ConfigError
from shapeservo.estimation.base import JacobianEstimator

__all__ = ["MPCConfig", "MPCController"]

_SOLVED = (1, 2)  # OSQP_SOLVED, OSQP_SOLVED_INACCURATE (same values in osqp 0.6 and 1.x)
_OSQP_1 = int(str(getattr(osqp, "__version__", "0")).split(".")[0] or 0) >= 1


@dataclass(frozen=True)
class MPCConfig(ControllerConfig):
    """Settings of the MPC baseline (hard clip by default: the QP already respects the box).

    Attributes
    ----------
    horizon : int
        Prediction horizon ``N`` (control periods), >= 1.
    q_weight : float
        Tracking weight on each predicted error, 1 / (feature unit)^2.
    terminal_weight : float
        Multiplier of ``q_weight`` on the last predicted error (>= 0).
    r_weight : float
        Weight on the input, 1 / (rad/s)^2 (> 0 keeps the QP strictly convex).
    rate_weight : float
        Weight on the input change between periods, 1 / (rad/s)^2 (>= 0).
    max_iter : int
        OSQP iteration limit per step.
    eps_abs, eps_rel : float
        OSQP absolute and relative tolerances.
    polish : bool
        Let OSQP polish the solution (exact active constraints, slower).
    """

    saturation: str = "clip"
    horizon: int = 10
    q_weight: float = 1.0
    terminal_weight: float = 1.0
    r_weight: float = 1.0
    rate_weight: float = 10.0
    max_iter: int = 400
    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    polish: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int | np.integer):
            raise ConfigError(f"horizon must be an integer, got {self.horizon!r}")
        if self.horizon < 1:
            raise ConfigError(f"horizon must be >= 1, got {self.horizon}")
        check_positive(self.q_weight, "q_weight")
        check_positive(self.terminal_weight, "terminal_weight", allow_zero=True)
        check_positive(self.r_weight, "r_weight")
        check_positive(self.rate_weight, "rate_weight", allow_zero=True)
        if isinstance(self.max_iter, bool) or int(self.max_iter) < 1:
            raise ConfigError(f"max_iter must be a positive integer, got {self.max_iter!r}")
        check_positive(self.eps_abs, "eps_abs")
        check_positive(self.eps_rel, "eps_rel", allow_zero=True)


class MPCController(JacobianController):
    """Linear MPC on the estimated Jacobian with the joint velocity limits as hard constraints.

    Parameters
    ----------
    config : MPCConfig
        Horizon, weights, limits, solver settings.
    estimator : JacobianEstimator
        Learns ``J_hat`` online (Broyden is the usual mate).

    Attributes
    ----------
    n_solver_failures : int
        Steps of the current episode whose QP was not solved (zero command returned).
    last_status : str
        OSQP status text of the last solve.
    last_iterations : int
        OSQP iterations of the last solve.
    """

    name: ClassVar[str] = "mpc"
    config: MPCConfig
    # the plan is not J_hat^+ of a feature rate: near a position limit the box alone applies
    _pinv_law: ClassVar[bool] = False

    def __init__(self, config: MPCConfig, estimator: JacobianEstimator) -> None:
        super().__init__(config, estimator)
        self.n_solver_failures = 0
        self.last_status = ""
        self.last_iterations = 0
        self._solver: Any = None

    # ------------------------------------------------------------------ setup
    def _reset_law(self, s0: NDArray[np.float64]) -> None:
        c = self.config
        N, p, q = int(c.horizon), self.p, self.q
        nu, ne = N * q, N * p
        self._nu, self._ne = nu, ne
        # Hessian: blockdiag(R + rate D^T D, Q_bar) (upper triangle, as OSQP wants)
        D = sp.eye(N, format="csc") - sp.eye(N, k=-1, format="csc")
        Pu = c.r_weight * sp.eye(nu) + c.rate_weight * sp.kron(D.T @ D, sp.eye(q))
        w = np.ones(N)
        w[-1] = c.terminal_weight
        Pe = sp.diags(np.repeat(c.q_weight * w, p))
        P = sp.csc_matrix(sp.triu(sp.block_diag([Pu, Pe]), format="csc"))
        # Equality rows (dynamics): e_{i+1} - e_i - dt J u_i = -dt s_d_dot (+ e_0 for i = 0).
        # The J blocks are stored with a dense pattern (ones now, real values below) so that
        # their positions in A.data never change.
        Ju = sp.kron(sp.eye(N), np.ones((p, q)), format="coo")
        Ee = sp.eye(ne) - sp.eye(ne, k=-p)
        A_dyn = sp.hstack([Ju, Ee])
        A_box = sp.hstack([sp.eye(nu), sp.csc_matrix((nu, ne))])
        A = sp.csc_matrix(sp.vstack([A_dyn, A_box], format="csc"))
        A.sort_indices()
        # positions of the J entries in A.data, in the order of np.tile(J.ravel(), N)
        rows = np.concatenate(
            [i * p + np.repeat(np.arange(p), q) for i in range(N)]
        )  # row of J[r, c] in block i
        cols = np.concatenate([i * q + np.tile(np.arange(q), p) for i in range(N)])
        idx = np.empty(rows.size, dtype=np.int64)
        for k, (r, col) in enumerate(zip(rows, cols, strict=True)):
            start, stop = A.indptr[col], A.indptr[col + 1]
            idx[k] = start + int(np.searchsorted(A.indices[start:stop], r))
        if not np.array_equal(A.indices[idx], rows):  # pragma: no cover - construction bug
            raise RuntimeError("MPC: could not locate the Jacobian entries in A")
        self._J_idx = idx
        lo = np.concatenate([np.zeros(ne), np.tile(self.u_min, N)])
        hi = np.concatenate([np.zeros(ne), np.tile(self.u_max, N)])
        self._l, self._u = lo, hi
        self._qvec = np.zeros(nu + ne)
        settings: dict[str, Any] = {
            "verbose": False,
            "max_iter": int(c.max_iter),
            "eps_abs": float(c.eps_abs),
            "eps_rel": float(c.eps_rel),
        }
        if _OSQP_1:
            settings.update(warm_starting=True, polishing=bool(c.polish))
        else:  # pragma: no cover - osqp 0.6
            settings.update(warm_start=True, polish=bool(c.polish))
        solver = osqp.OSQP()
        solver.setup(P=P, q=self._qvec, A=A, l=lo, u=hi, **settings)
        # set the real J_hat after setup: exact zeros in it must not drop out of the pattern
        J = np.asarray(self.estimator._J, dtype=np.float64)
        solver.update(Ax=np.tile(-c.dt * J.ravel(), N), Ax_idx=idx)
        self._J_used = J.copy()
        self._solver = solver
        self.n_solver_failures = 0
        self.last_status = ""
        self.last_iterations = 0

    # ------------------------------------------------------------------- step
    def _command(
        self,
        e1: NDArray[np.float64],
        s_d_dot: NDArray[np.float64],
        pinv: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        c = self.config
        p, q, N = self.p, self.q, int(c.horizon)
        J = self.estimator._J
        kw: dict[str, Any] = {}
        if not np.array_equal(J, self._J_used):
            kw["Ax"] = np.tile(-c.dt * J.ravel(), N)
            kw["Ax_idx"] = self._J_idx
            self._J_used = np.array(J, dtype=np.float64, copy=True)
        rhs = np.tile(-c.dt * s_d_dot, N)
        rhs[:p] += e1
        self._l[: self._ne] = rhs
        self._u[: self._ne] = rhs
        self._qvec[:q] = -c.rate_weight * self.u_prev
        zero = np.zeros(q)
        try:
            self._solver.update(q=self._qvec, l=self._l, u=self._u, **kw)
            res = self._solve()
        except Exception as exc:  # any solver error is a clean zero command
            self.n_solver_failures += 1
            self.last_status = f"error: {exc}"
            return zero
        status_val = int(getattr(res.info, "status_val", -1))
        self.last_status = str(getattr(res.info, "status", status_val))
        self.last_iterations = int(getattr(res.info, "iter", 0))
        x = res.x
        if status_val not in _SOLVED or x is None or not np.all(np.isfinite(x[:q])):
            self.n_solver_failures += 1
            return zero
        # the QP honours the box up to the solver tolerance: project the remainder away
        return np.minimum(np.maximum(np.array(x[:q], dtype=np.float64), self.u_min), self.u_max)

    def counters(self) -> dict[str, int]:
        """``n_faults`` and ``n_solver_failures`` (QP solves that gave no usable solution)."""
        return {**super().counters(), "n_solver_failures": int(self.n_solver_failures)}

    def _solve(self) -> Any:
        if _OSQP_1:
            return self._solver.solve(raise_error=False)
        with warnings.catch_warnings():  # pragma: no cover - osqp 0.6
            warnings.simplefilter("ignore")
            return self._solver.solve()

    def predict(self, u: NDArray[np.float64], e0: NDArray[np.float64]) -> NDArray[np.float64]:
        """Predicted errors ``e_1 .. e_N`` (N x p) for inputs ``u`` (N x q) from ``e_0``.

        Uses the current ``J_hat`` and a fixed target (``s_d_dot = 0``).
        """
        u = np.asarray(u, dtype=np.float64).reshape(int(self.config.horizon), self.q)
        J = self.estimator._J
        steps = self.config.dt * (u @ J.T)
        return np.asarray(e0, dtype=np.float64) + np.cumsum(steps, axis=0)

    @property
    def horizon_s(self) -> float:
        """Prediction horizon in seconds."""
        return float(self.config.horizon) * float(self.config.dt)
