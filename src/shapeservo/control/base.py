"""What every Jacobian-based shape controller shares: inputs, the estimator, a safe output.

A controller is built once from a frozen config and an estimator, then :meth:`reset` at the
start of an episode (this validates its inputs and may raise), then :meth:`step` once per
camera frame. :meth:`step` never raises: when it cannot compute a finite command it returns
zero velocity with ``fault=True`` and the reason, and its output is inside the limits on
every call, whatever comes in.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._kernels import all_finite, clip, min_gap
from shapeservo._validate import as_matrix, as_vector, check_limits, check_positive
from shapeservo.control.allocation import allocate, innovation, jacobi_pinv
from shapeservo.errors import ConfigError, ShapeError
from shapeservo.estimation.base import JacobianEstimator
from shapeservo.joint_limits import PositionLimits, position_box
from shapeservo.lyapunov import LyapunovCheck
from shapeservo.saturation import SATURATIONS, Saturation, make_saturation

__all__ = [
    "ALLOCATIONS",
    "ControlOutput",
    "ControllerConfig",
    "JacobianController",
    "LyapunovHook",
]

#: the ways a designed velocity outside the box reaches the joints (``ControllerConfig``)
ALLOCATIONS = ("saturation", "box-lsq")

#: innovation pairs (frames) measured before the servo's own feature noise is given to the
#: estimator (see ``JacobianController._reset_motion_noise``)
MOTION_NOISE_FRAMES = 30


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
    limit_avoidance : bool
        Once position limits are known (:meth:`~JacobianController.set_position_limits`) and
        the box binds: also try fixing the joints that leave the box at their bound and
        solving the same feature rate with the others, and keep whichever output makes more
        progress along the designed feature rate (see ``JacobianController._in_box``).
        ``False``: the saturation model inside the box alone (it slows the whole vector
        down near a limit).
    null_gain : float
        Gain (1/s, times the velocity limit) of the null-space term that moves the joints the
        task does not need towards the middle of their position range (only when ``p < q``).
    allocation : str
        How a designed ``v`` outside the box reaches the joints: ``saturation`` (the
        saturation model, inside the position box with the limit avoidance above) or
        ``box-lsq`` (:func:`~shapeservo.control.allocation.box_lsq`: the feature rate
        ``J_hat v`` in least squares inside the velocity and position box, every joint's
        headroom used; ``u = v`` when ``v`` fits). ``box-lsq`` applies to the laws that are
        ``J_hat^+`` of a feature rate; the others keep ``saturation``.
    allocation_damping : float
        ``box-lsq`` only: the ridge ``mu = allocation_damping * ||J_hat||_F`` on ``u`` in the
        least squares, so that directions ``J_hat`` barely resolves do not take the headroom
        (0: none).
    innovation_gate : float
        0 (off) or the ratio beyond which the innovation of a frame marks a jump: with
        ``nu = (s_k - s_{k-1}) - dt J_hat u_{k-1}`` (feature units), its scale
        ``m^2 + 2 ||sigma_f||^2 + (||dt J_hat u_{k-1}|| / 4)^2`` (``m^2`` a running mean of
        ``||nu||^2`` over ``innovation_tau``, ``sigma_f`` the estimator's feature noise), a
        frame with ``||nu|| > innovation_gate * scale`` is a change ``J_hat`` cannot have
        caused (a camera move, a re-grasp): the estimator forgets its history and memory
        without learning the jump (:meth:`~shapeservo.estimation.JacobianEstimator.forget`)
        and the law restarts its state at the new features (counted in ``n_jumps``).
    innovation_tau : float
        Time constant of the running mean of the innovation, s.
    """

    u_min: tuple[float, ...]
    u_max: tuple[float, ...]
    dt: float = 1.0 / 30.0
    saturation: str = "erf-vector"
    pinv_threshold: float = 1e-2
    limit_avoidance: bool = True
    null_gain: float = 0.5
    allocation: str = "saturation"
    allocation_damping: float = 0.0
    innovation_gate: float = 0.0
    innovation_tau: float = 0.5

    def __post_init__(self) -> None:
        lo, hi = check_limits(self.u_min, self.u_max)
        object.__setattr__(self, "u_min", tuple(float(x) for x in lo))
        object.__setattr__(self, "u_max", tuple(float(x) for x in hi))
        check_positive(self.dt, "dt")
        if self.saturation not in SATURATIONS:
            raise ConfigError(
                f"unknown saturation {self.saturation!r}; expected one of {sorted(SATURATIONS)}"
            )
        if not 0.0 < check_positive(self.pinv_threshold, "pinv_threshold") < 1.0:
            raise ConfigError(f"pinv_threshold must be in (0, 1), got {self.pinv_threshold}")
        check_positive(self.null_gain, "null_gain", allow_zero=True)
        check_positive(self.allocation_damping, "allocation_damping", allow_zero=True)
        check_positive(self.innovation_gate, "innovation_gate", allow_zero=True)
        check_positive(self.innovation_tau, "innovation_tau")
        if self.allocation not in ALLOCATIONS:
            raise ConfigError(
                f"unknown allocation {self.allocation!r}; expected one of {list(ALLOCATIONS)}"
            )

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
        What the estimator did this step (see :class:`~shapeservo.estimation.UpdateInfo`),
        or ``"floored"`` when the conditioning guard lifted the singular values of ``J_hat``
        (its condition number exceeded the estimator's ``cond_max``).
    cond : float
        Condition number of the ``J_hat`` used this step (after the guard).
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
    #: whether ``v`` is ``J_hat^+`` of a feature rate (then limit avoidance re-solves it)
    _pinv_law: ClassVar[bool] = True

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
        #: what estimate() left for command(): (s, s_d_dot, the estimator's note) or None
        self._estimated: tuple[NDArray[np.float64], NDArray[np.float64], str] | None = None
        self.position_limits: PositionLimits | None = None
        #: the name it was asked for (``make_controller`` sets the variant, e.g. smc-scaled)
        self.label: str = self.name
        #: the input the law's state was last brought up to date with (rad/s): the executed
        #: one once the caller reported it through ``u_applied``
        self.u_executed = np.zeros(self.q)
        #: steps whose output was shaped by the joint-position box / limit avoidance
        self.n_position_limited = 0
        self._box_lsq = config.allocation == "box-lsq" and self._pinv_law
        # writable copies: the position box is writable too, and one array type means one
        # compiled specialisation of the allocation (warmed up before the episode)
        self._lo_v = np.array(config.u_min)
        self._hi_v = np.array(config.u_max)
        #: frames the innovation gate took for a jump (see ``innovation_gate``)
        self.n_jumps = 0
        #: the last frame's innovation over its scale (see ``innovation_gate``)
        self.innovation = 0.0
        self._nu2 = 0.0
        self._nu_alpha = 1.0 - float(np.exp(-config.dt / config.innovation_tau))
        #: the estimator's feature noise before the servo's own was given to it
        self._replaced_noise: NDArray[np.float64] | None = None
        self._reset_motion_noise()
        #: the last allocation's scale ``||J_hat u|| / ||J_hat v||`` (1: the designed rate ran)
        self.allocation_scale = 1.0

    def set_position_limits(self, limits: PositionLimits | None) -> None:
        """Plan inside the joint-position limits (``None``: velocity limits only).

        Then :meth:`step` needs the joint positions ``q``; the speed towards a limit is capped
        by :func:`shapeservo.joint_limits.position_box`, and the direction is kept by the
        saturation model applied inside that box (see ``limit_weight``).
        """
        if limits is not None and limits.n_joints != self.q:
            raise ConfigError(
                f"position limits name {limits.n_joints} joints, the controller has {self.q}"
            )
        self.position_limits = limits
        if limits is not None:
            self._q_lo = np.asarray(limits.q_min)
            self._q_hi = np.asarray(limits.q_max)
            self._q_mid = 0.5 * (self._q_lo + self._q_hi)
            self._q_half = 0.5 * (self._q_hi - self._q_lo)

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
        self.u_executed = np.zeros(self.q)
        self.n_faults = 0
        self.n_position_limited = 0
        self.n_jumps = 0
        self.innovation = 0.0
        self._nu2 = 0.0
        self._reset_motion_noise()
        self.allocation_scale = 1.0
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

    def _jump(self) -> None:  # noqa: B027 - optional hook
        """Hook: the innovation gate took this frame for a jump (see ``innovation_gate``);
        the law restarts its state at the new features."""

    def _after(  # noqa: B027 - optional hook
        self, e1: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> None:
        """Hook: update the law's state once ``u`` (applied) and ``v`` are known."""

    def _executed(  # noqa: B027 - optional hook
        self, u_returned: NDArray[np.float64], u_executed: NDArray[np.float64]
    ) -> None:
        """Hook: the last period executed ``u_executed`` instead of the ``u_returned`` output.

        Called before the estimator sees the new features, so ``J_hat`` is still the one the
        last :meth:`_after` used.
        """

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
        q: ArrayLike | None = None,
    ) -> ControlOutput:
        """One control period: update ``J_hat``, compute ``v``, saturate to ``u``.

        The same as :meth:`estimate` followed by :meth:`command` (the closed loop calls
        them as two stages, to time them apart).

        Parameters
        ----------
        s : array_like, shape (p,)
            Measured features now (feature units).
        s_d_dot : array_like, shape (p,), optional
            Target velocity (feature units / s); zero for a fixed target.
        u_applied : array_like, shape (q,), optional
            What the arm really executed over the last period (rad/s), after every safety
            rule, when it differs from the last returned ``u``: the estimator and the law's
            anti-windup are both brought up to date with it.
        q : array_like, shape (q,), optional
            Joint positions now (rad); used with :meth:`set_position_limits`. Without them
            (or when unusable) only the velocity limits shape the output.

        Returns
        -------
        ControlOutput
            Never raises; ``u`` is finite and inside the limits.
        """
        fault = self.estimate(s, s_d_dot, u_applied)
        return fault if fault is not None else self.command(q)

    def estimate(
        self,
        s: ArrayLike,
        s_d_dot: ArrayLike | None = None,
        u_applied: ArrayLike | None = None,
    ) -> ControlOutput | None:
        """The first half of :meth:`step`: check the inputs and update ``J_hat``.

        Returns ``None`` when :meth:`command` may follow, else the fault output (zero
        velocity and the reason); never raises.
        """
        self._estimated = None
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
                if self.k > 0 and not np.array_equal(ua, u_prev):
                    self._executed(u_prev, ua)
                u_prev = ua
        self.u_executed = u_prev
        if self.k > 0 and self.config.innovation_gate > 0.0 and self._is_jump(s, u_prev):
            self.n_jumps += 1
            self.estimator.forget()
            info = self.estimator.update(s, None)  # stores s only: the jump is not learnt
            self._jump()
        else:
            info = self.estimator.update(
                s, u_prev if self.k > 0 else None, self.v_prev if self.k > 0 else None
            )
        self.s_last = s
        self._estimated = (s, sd_dot, info.reason)
        return None

    def _reset_motion_noise(self) -> None:
        #: the feature noise measured on the servo's own frames, ``||sigma_f||^2`` (feature
        #: units^2; 0 until two innovations are known; with the innovation gate on). With
        #: ``nu_k`` the innovation of frame k (see ``innovation_gate``), white noise ``n_k``
        #: gives ``nu_k = n_k - n_{k-1} + m_k`` for a model error ``m_k``, so ``-E nu_k .
        #: nu_{k-1} = ||sigma_f||^2 - E m_k . m_{k-1}``: the noise, less the model error's
        #: lag-1 part (the level ``shapeservo.lyapunov`` estimates). A model error that varies
        #: smoothly, or a swaying cable (the PyElastica rod's innovation has a lag-1 ratio of
        #: +0.7), is positively correlated from frame to frame and only lowers it: then it is
        #: a lower bound of the noise and never makes the estimator learn less than the noise
        #: calls for. (A model error that alternates sign frame by frame, e.g. ``u`` switching
        #: between corners of the box with a wrong ``J_hat``, would raise it.) The still
        #: frames before the servoing, from which the estimator's ``feature_noise`` is set,
        #: miss the noise that only motion makes (a moving cable's pixels are quantised
        #: differently each frame: 0.01-0.08 feature units still, 0.4-1.1 in motion on the
        #: simulated camera, docs/robustness.md). Once ``MOTION_NOISE_FRAMES`` pairs measure
        #: more than 1.5x the estimator's noise, the estimator is given the measured level
        #: (the same in every feature), so its averaging window and shrinkage fit the noise of
        #: the servoing; the innovation gate's scale, which counts that noise, widens with it.
        #: :meth:`reset` gives the estimator back the noise it had before.
        if self._replaced_noise is not None:
            self.estimator.set_feature_noise(self._replaced_noise)
            self._replaced_noise = None
        self.motion_noise2 = 0.0
        # the last frame's innovation and the buffer of this frame's (swapped each frame)
        self._nu_last, self._nu_new = np.zeros(self.p), np.zeros(self.p)
        self._has_nu_last = False
        self._nu_pairs = 0
        self._nu_sumc = 0.0

    def _is_jump(self, s: NDArray[np.float64], u_prev: NDArray[np.float64]) -> bool:
        """Whether the frame's innovation exceeds the gate (see ``innovation_gate``); a
        frame that does not updates the running mean of the innovation and the measured
        ``motion_noise2`` (see ``_reset_motion_noise``)."""
        n2, scale2, c1 = innovation(
            self.estimator._J,
            s,
            self.s_last,
            u_prev,
            self.dt,
            self._nu2,
            self.estimator._noise2,
            self._nu_last,
            self._nu_new,
        )
        self.innovation = math.sqrt(n2 / scale2)
        # the first frames build the running mean (a rough J0 would look like a jump)
        if self.k > 5 and n2 > self.config.innovation_gate**2 * scale2:
            self._has_nu_last = False  # the pair across a jump is not noise
            return True
        self._nu2 += self._nu_alpha * (n2 - self._nu2)
        if self._has_nu_last:
            self._nu_pairs += 1
            self._nu_sumc += c1
            self.motion_noise2 = max(0.0, -self._nu_sumc / self._nu_pairs)
            est = self.estimator
            # (1e-20: above the rounding of a noise-free plant's innovation)
            if (
                self._nu_pairs >= MOTION_NOISE_FRAMES
                and self.motion_noise2 > 1.5 * est._noise2 + 1e-20
            ):
                if self._replaced_noise is None:
                    self._replaced_noise = est.feature_noise.copy()
                est.set_feature_noise(math.sqrt(self.motion_noise2 / self.p))
        self._nu_last, self._nu_new = self._nu_new, self._nu_last
        self._has_nu_last = True
        return False

    def command(self, q: ArrayLike | None = None) -> ControlOutput:
        """The second half of :meth:`step`: the law on the ``J_hat`` :meth:`estimate` just
        updated, saturated (inside the position box with ``q``, rad). Never raises."""
        if self._estimated is None:
            return self._fault("command() called without a successful estimate()")
        s, sd_dot, est_reason = self._estimated
        self._estimated = None
        e1 = s - self.s_d
        # the estimator guarantees a finite, contiguous J_hat: call the kernel directly
        pinv, cond = jacobi_pinv(self.estimator._J, self.config.pinv_threshold)
        if not cond <= self.estimator.cond_max:  # conditioning guard (also catches NaN/inf)
            self.estimator.floor_singular_values()
            pinv, cond = jacobi_pinv(self.estimator._J, self.config.pinv_threshold)
            est_reason = "floored"
        v = self._command(e1, sd_dot, pinv)
        if not all_finite(v):
            return self._fault("non-finite command", e1)
        if self._box_lsq:
            u_box = self._allocate(q, v)
        else:
            u_box = self._in_box(q, v) if self.position_limits is not None else None
        if u_box is None:
            u = clip(self.saturation(v), self.u_min, self.u_max)  # safety net
        else:
            u = clip(u_box, self.u_min, self.u_max)
            if not self._box_lsq:
                self.n_position_limited += 1
        if not all_finite(u):
            return self._fault("non-finite saturated command", e1)
        self._after(e1, u, v)
        self.u_prev, self.v_prev = u, v
        self.k += 1
        return ControlOutput(u=u, v=v, e1=e1, estimator=est_reason, cond=cond)

    # ------------------------------------------------------- position limits
    def _allocate(self, q: ArrayLike | None, v: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """``box-lsq`` allocation: ``v`` when it fits the box, else the box least squares of
        the feature rate ``J_hat v`` (:func:`~shapeservo.control.allocation.box_lsq`).

        The box is the velocity limits, narrowed by the position band with ``q`` (rad);
        ``None`` (then the saturation model applies) when the solver failed.
        """
        lo, hi = self._lo_v, self._hi_v
        J = self.estimator._J
        qa = self._usable_q(q)
        limited = qa is not None and self._near_limit(qa)
        if qa is not None:
            v = self._with_null_term(qa, v, J)
            if limited:
                lo, hi = self._position_box(qa)
        u, ok, scale = allocate(J, v, lo, hi, self.config.allocation_damping)
        if not ok:
            return None
        self.allocation_scale = scale
        if limited and scale < 1.0:
            self.n_position_limited += 1
        return u

    def _usable_q(self, q: ArrayLike | None) -> NDArray[np.float64] | None:
        """The joint positions ``q`` (rad) as a finite (q,) array when position limits are
        set, else ``None`` (then only the velocity limits shape the output)."""
        if q is None or self.position_limits is None:
            return None
        try:
            qa = np.asarray(q, dtype=np.float64)
        except (TypeError, ValueError):
            return None
        return qa if qa.shape == (self.q,) and all_finite(qa) else None

    def _near_limit(self, q: NDArray[np.float64]) -> bool:
        """Whether a joint is inside its position band (then the box is narrower than the
        velocity limits)."""
        pl = self.position_limits
        assert pl is not None
        return bool(min_gap(q, self._q_lo, self._q_hi) <= pl.margin + pl.band)

    def _position_box(
        self, q: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lo, hi)``, rad/s: the velocity limits narrowed by the position band at ``q``
        (:func:`~shapeservo.joint_limits.position_box`)."""
        pl = self.position_limits
        assert pl is not None
        lo, hi, _, _ = position_box(
            q, self._q_lo, self._q_hi, -self.u_min, self.u_max, self.dt, pl.margin, pl.band
        )
        return lo, hi

    def _with_null_term(
        self, q: NDArray[np.float64], v: NDArray[np.float64], J: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``v`` plus the null-space term towards the middle of the range (``p < q``, a
        ``J_hat^+`` law and ``null_gain > 0``), else ``v``."""
        if self.p < self.q and self.config.null_gain > 0.0 and self._pinv_law:
            return v + self._null_term(q, J)
        return v

    def _in_box(self, q: ArrayLike | None, v: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """The output inside the joint-position box, or ``None`` when the box does not bind.

        With ``lo <= u <= hi`` the box of :func:`~shapeservo.joint_limits.position_box`:

        1. ``u_plain = g(v)``, the saturation model with the velocity limits alone, and its
           feature rate ``w = J_hat u_plain``. If ``u_plain`` is inside the box it is the
           output.
        2. Candidate A: the saturation model applied inside the box, ``g_box(v)``: for the
           direction-preserving models the same direction, scaled down.
        3. Candidate B (``limit_avoidance``): the joints that leave the box are fixed at their
           bound, one at a time (the worst first), and the others solve ``J_hat u = w`` in
           least squares: the direction closest to ``w`` that the box allows (a joint at its
           margin stays there, the others take over).
        4. The candidate with the larger progress along ``w``, ``w^T J_hat u / ||w||^2``.

        For ``p < q`` a null-space term first moves the joints the task does not need
        towards the middle of their range (``null_gain``).
        """
        qa = self._usable_q(q)
        if qa is None:
            return None
        c = self.config
        null_term = self.p < self.q and c.null_gain > 0.0 and self._pinv_law
        if not null_term and not self._near_limit(qa):
            return None  # every joint outside its band: the box is the velocity limits
        J = self.estimator._J
        v = self._with_null_term(qa, v, J)
        lo, hi = self._position_box(qa)
        u_plain = clip(self.saturation(v), self.u_min, self.u_max)
        if not all_finite(u_plain):
            return None
        if np.all(u_plain >= lo) and np.all(u_plain <= hi):
            return u_plain if self.p < self.q else None
        u_a = self.saturation.within(v, lo, hi)
        if not (c.limit_avoidance and self._pinv_law):
            return u_a
        w = J @ u_plain
        ww = float(w @ w)
        if ww <= 0.0:
            return u_a
        u_b = self._clamped_lstsq(J, w, lo, hi)
        if u_b is None:
            return u_a
        if float(w @ (J @ u_b)) > float(w @ (J @ u_a)):
            return u_b
        return u_a

    def _clamped_lstsq(
        self,
        J: NDArray[np.float64],
        w: NDArray[np.float64],
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
    ) -> NDArray[np.float64] | None:
        """Least-squares ``J u = w`` inside ``lo <= u <= hi`` by fixing violators at bounds."""
        q = self.q
        free = np.ones(q, dtype=bool)
        fixed = np.zeros(q)
        u = np.zeros(q)
        for _ in range(q):
            rhs = w - J @ fixed
            sol = np.linalg.lstsq(J[:, free], rhs, rcond=self.config.pinv_threshold)[0]
            u = fixed.copy()
            u[free] = sol
            if not all_finite(u):
                return None
            over = np.where(u > hi, (u - hi), np.where(u < lo, (lo - u), 0.0))
            over[~free] = 0.0
            if not np.any(over > 1e-15):
                return u
            j = int(np.argmax(over / np.maximum(np.where(u > hi, hi, -lo), 1e-12)))
            free[j] = False
            fixed[j] = hi[j] if u[j] > hi[j] else lo[j]
            if not np.any(free):
                return fixed
        return np.minimum(np.maximum(u, lo), hi)

    def _null_term(self, q: NDArray[np.float64], J: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(I - J^+ J) z``, ``z`` towards the middle of the position range (rad/s)."""
        pinv = np.linalg.pinv(J, rcond=self.config.pinv_threshold)
        level = np.minimum(self.u_max, -self.u_min)
        z = -self.config.null_gain * level * (q - self._q_mid) / self._q_half
        return z - pinv @ (J @ z)

    # ------------------------------------------------ what the loop asks (hooks)
    def diagnostics(self) -> dict[str, float | NDArray[np.float64]]:
        """The law's internal state after this step, for the log: name -> a float or a
        (p,) array (feature units); the loop logs what it is given. Here: the frame's
        ``innovation`` ratio when the innovation gate is on, the ``allocation_scale`` with
        the ``box-lsq`` allocation (see :class:`ControllerConfig`); the laws add theirs."""
        out: dict[str, float | NDArray[np.float64]] = {}
        if self.config.innovation_gate > 0.0:
            out["innovation"] = self.innovation
        if self._box_lsq:
            out["allocation_scale"] = self.allocation_scale
        return out

    def counters(self) -> dict[str, int]:
        """Counts over the episode, for the summary (``n_faults``: steps refused)."""
        return {"n_faults": int(self.n_faults)}

    def lyapunov_monitor(self, dt: float) -> LyapunovHook | None:
        """A monitor of the law's Lyapunov bound, recorded once per usable step and checked
        at the end of the episode (``dt``: the control period, s); ``None`` when the law
        has none (the default)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(p={self.p}, q={self.q}, estimator={self.estimator!r})"


class LyapunovHook(Protocol):
    """What the loop needs of a controller's Lyapunov monitor: record this step's state
    (read from the controller it watches; ``measured``: whether the step's features are a
    full measurement, perception status ``ok``), the number of recorded steps, and the check
    over them (:class:`~shapeservo.lyapunov.LyapunovCheck`)."""

    def record(self, measured: bool = True) -> None: ...

    def __len__(self) -> int: ...

    def check(self) -> LyapunovCheck: ...


def check_p_le_q(p: int, q: int) -> None:
    """Raise :class:`ShapeError` unless ``p <= q`` (needed for ``J J^+ = I``)."""
    if p > q:
        raise ShapeError(
            f"the controller needs p <= q (J J^+ = I): got p = {p} features for q = {q} joints; "
            "use a reduced feature map"
        )
