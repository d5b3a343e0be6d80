"""One closed-loop episode, step by step.

:func:`run_episode` sets the episode up (targets, perceiver, limits, the initial Jacobian),
then runs one step per camera frame until the time budget ends, the error has held under
the threshold, or the camera is lost. One step is a row of short stages, in order:

1. ``perceive``: render what this period needs and perceive it (:mod:`.capture`; the
   first step uses the start frame);
2. ``features``: centreline -> features, optionally low-pass filtered;
3. ``score``: the errors at the instant of the frame, perceived and (with a ground truth)
   true;
4. ``estimate``: the controller's update of ``J_hat`` from the new features and the input
   executed last period (:meth:`~shapeservo.control.base.JacobianController.estimate`);
5. ``command``: the control law's command
   (:meth:`~shapeservo.control.base.JacobianController.command`), or zero velocity when
   the frame is unusable (the arm is held, the controller is not called);
6. ``safety``: the safety rules (:mod:`.safety`), in order;
7. ``apply``: the world executes the command for one period;
8. ``log``: the step's row (and a kept frame).

Each stage's wall time is logged as ``ms_<stage>`` (``ms_render`` and ``ms_perceive`` for
the first; ``ms_physics`` for ``apply``); ``ms_control`` is the controller's whole step,
``ms_estimate + ms_command``. After the step the stop conditions are checked: converged
(under the threshold for ``hold_s``), the watchdog (no usable frame for ``watchdog_s``) and,
for a world on a real-time clock (``world.pacer``, :mod:`.pacing`), a period later than the
pacer's ``max_late_s`` (``"deadline"``; ``late_ms`` is logged per step, the summary counts
``deadline_misses``). A world that moves a real arm is stopped (``world.stop()``) on every
way out of the episode, exceptions and signals included (:mod:`.stopping`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from shapeservo.control.base import ControlOutput, JacobianController
from shapeservo.errors import ConfigError
from shapeservo.joint_limits import PositionLimits
from shapeservo.loop.capture import grab, next_valid
from shapeservo.loop.config import LoopConfig
from shapeservo.loop.exploration import explore
from shapeservo.loop.observer import StepObserver, StepView
from shapeservo.loop.pacing import Pacer
from shapeservo.loop.result import Episode, judged, summarise
from shapeservo.loop.safety import Event, LimitBox, StepContext, apply_rules, default_rules
from shapeservo.loop.stopping import arm_stopped
from shapeservo.loop.task import GroundTruth, Start, Task
from shapeservo.perception.perceivers import (
    ImagePerception,
    Measurement,
    Perceiver,
    PerfectPerception,
)
from shapeservo.polyline import resample, rms_distance

__all__ = ["GroundTruth", "Start", "Task", "run_episode"]

Array = NDArray[np.float64]


class _Errors:
    """The errors of one step at the instant of the frame (px, mm; NaN unknown)."""

    __slots__ = ("judged", "mm", "mm_true", "px", "px_true")

    def __init__(self, px: float, px_true: float, mm: float, mm_true: float, in_mm: bool):
        self.px, self.px_true, self.mm, self.mm_true = px, px_true, mm, mm_true
        self.judged = judged(in_mm, px_true, px, mm_true, mm)


@dataclass
class _Step:
    """What one step's stages found, in the order they fill it."""

    k: int
    t: float
    m: Measurement | None = None  # perceive
    q: Array | None = None  # perceive: joint positions at the frame, rad
    s: Array | None = None  # features (None: unusable frame)
    err: _Errors | None = None  # score
    fault: ControlOutput | None = None  # estimate: the controller refused the features
    out: ControlOutput | None = None  # command
    u: Array | None = None  # safety: what is applied, rad/s
    events: list[Event] = field(default_factory=list)  # safety
    safety_log: dict[str, Any] = field(default_factory=dict)  # safety


class _Servo:
    """The state of one episode and its stages (see the module doc)."""

    def __init__(
        self,
        world: Any,
        task: Task,
        controller: JacobianController,
        perceiver: Perceiver | None,
        cfg: LoopConfig,
        progress: Callable[[float, float], None] | None,
        observer: StepObserver | None = None,
    ) -> None:
        features = task.features
        self.world, self.controller, self.features, self.cfg = world, controller, features, cfg
        self.truth, self.target_3d, self.progress = task.truth, task.target_3d, progress
        self.n, self.cam = int(cfg.n_points), cfg.camera
        self.target_c = resample(task.target_px, self.n)
        if perceiver is None:
            # the target is given gripper end first: its first point orients the first frame
            perceiver = (
                PerfectPerception(self.cam, self.n)
                if cfg.perfect_perception
                else ImagePerception(self.n, start_hint=self.target_c[0])
            )
        self.perceiver = perceiver
        self.needs_frame = bool(getattr(perceiver, "needs_frame", True))
        measured = task.target_measured
        self.target_m = self.target_c if measured is None else resample(measured, self.n)
        self.s_d = features(self.target_m)
        self.u_min, self.u_max = (np.asarray(a, dtype=np.float64) for a in world.velocity_limits())
        if controller.q != self.u_min.size or controller.p != features.dim:
            raise ConfigError(
                f"controller is p={controller.p}, q={controller.q} but the features give "
                f"p={features.dim} and the arm has q={self.u_min.size} joints"
            )
        if np.any(controller.u_min < self.u_min - 1e-12) or np.any(
            controller.u_max > self.u_max + 1e-12
        ):
            raise ConfigError("the controller's limits are wider than the arm's velocity limits")
        self.dt = float(controller.dt)
        # 3-D runs are judged in mm (ground truth when known, else the perceived 3-D centreline)
        self.in_mm = bool(features.three_d)
        self.threshold = float(cfg.converge_mm if self.in_mm else cfg.converge_px)
        q_lim = world.position_limits() if hasattr(world, "position_limits") else None
        box = None
        if q_lim is not None:
            controller.set_position_limits(
                PositionLimits.of(q_lim[0], q_lim[1], cfg.position_margin, cfg.position_band)
            )
            box = LimitBox(
                q_lim[0],
                q_lim[1],
                self.u_min,
                self.u_max,
                self.dt,
                cfg.position_margin,
                cfg.position_band,
            )
        self.rules = default_rules(self.u_min, self.u_max, box, cfg.stall_s, self.threshold)
        self.pending = list(task.events)
        self.alpha = 1.0 - math.exp(-self.dt / cfg.feature_tau) if cfg.feature_tau > 0 else 1.0
        self.rows: list[dict[str, Any]] = []
        self.frames: list[tuple[float, NDArray[np.uint8], Array | None]] = []
        self.events_log: list[dict[str, Any]] = []
        self.u_applied = np.zeros(self.u_min.size)
        #: the joint positions (rad) and step of the last frame the controller was given
        self.q_ref: tuple[Array | None, int] = (None, 0)
        self.executed_fallbacks = 0
        self.last_valid_t = 0.0
        self.converged_since: float | None = None
        self.ms: dict[str, float] = {}
        self.explore_s = self.explore_wall_s = 0.0
        self.observer, self.task = observer, task
        # an observer that records frames gets every one whole
        self.keep_all = observer is not None and bool(observer.wants_frames)
        self.t_frame = 0.0  # when the current frame was taken, s (perf_counter)
        # a world on a real-time clock paces itself; its pacer counts the deadline misses
        self.pacer: Pacer | None = getattr(world, "pacer", None)

    # ---------------------------------------------------------------- setup
    def start(self, start: Start) -> None:
        """The initial ``J_hat`` (given, cached or explored) and the start frame."""
        ctl, cfg = self.controller, self.cfg
        J0, explored, feature_noise = start.J0, start.explored, start.feature_noise
        if J0 is None:
            if explored is None:
                if not cfg.explore:
                    raise ConfigError("no initial Jacobian J0 given and loop.explore is off")
                explored = explore(
                    self.world, self.perceiver, self.features, ctl.u_min, ctl.u_max, cfg, self.dt
                )
            J0, self.explore_s, self.explore_wall_s = explored.J0, explored.sim_s, explored.wall_s
            if feature_noise is None:
                feature_noise = explored.feature_noise
        frame, m = next_valid(
            self.world,
            self.perceiver,
            cfg,
            self.dt,
            keep_frame=bool(cfg.frame_every) or self.keep_all,
        )
        self.t_frame = _frame_time(self.world, self.cam)
        self.start_image, self.frame, self.m = frame, frame, m
        s0 = self.features(m.centreline)
        est = ctl.estimator
        if feature_noise is not None and not np.any(est.feature_noise):
            est.set_feature_noise(feature_noise)
        ctl.reset(s0, self.s_d, J0)
        #: the feature noise the estimator starts with (the still frames'), feature units
        self.feature_noise0 = est.feature_noise.copy()
        self.start_px = self._truth_px() if self.truth is not None else m.pixels
        self.s_filt = s0.copy()
        self.monitor = ctl.lyapunov_monitor(self.dt)
        if self.observer is not None:
            q_lim = self.world.position_limits() if hasattr(self.world, "position_limits") else None
            self.observer.started(
                {
                    "dt": self.dt,
                    "J0": np.asarray(J0, dtype=np.float64),
                    "feature_noise": np.asarray(est.feature_noise, dtype=np.float64),
                    "s_d": self.s_d,
                    "target_px": self.task.target_px,  # as given (resampled: not the same)
                    "target_measured": self.task.target_measured,
                    "u_min": self.u_min,
                    "u_max": self.u_max,
                    "q_min": None if q_lim is None else np.asarray(q_lim[0], dtype=np.float64),
                    "q_max": None if q_lim is None else np.asarray(q_lim[1], dtype=np.float64),
                    "camera": self.cam,
                    "n_points": self.n,
                    "controller": ctl.label,
                    "features": self.features.label,
                }
            )

    def _truth_px(self) -> Array:
        assert self.truth is not None
        return resample(self.truth.centreline_px(self.cam), self.n)

    # ----------------------------------------------------------------- step
    def _timed(self, stage: str, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)``, its wall time logged as ``ms_<stage>``."""
        t0 = time.perf_counter()
        out = fn(*args)
        self.ms["ms_" + stage] = 1e3 * (time.perf_counter() - t0)
        return out

    def step(self, k: int) -> str | None:
        """Step ``k`` (at ``t = k dt``); the reason to stop after it, or ``None``."""
        st = _Step(k, k * self.dt)
        self.retarget(st.t)
        self.perceive(st)  # times ms_render and ms_perceive itself
        for name, stage in (  # name: the stage's log column ms_<name>
            ("features", self.features_of),
            ("score", self.score),
            ("estimate", self.estimate),
            ("command", self.command),
            ("safety", self.safety),
            ("physics", self.apply),
            ("log", self.log),
        ):
            self._timed(name, stage, st)
        # the controller's whole step, both stages (what the step-time statistics count)
        self.ms["ms_control"] = self.ms["ms_estimate"] + self.ms["ms_command"]
        self.rows[-1].update(self.ms)
        if self.observer is not None:
            self.observe(st)
        return self.stop(st)

    def retarget(self, t: float) -> None:
        """Run the scheduled events due by ``t``; one may give a new target."""
        while self.pending and self.pending[0][0] <= t + 1e-9:
            self.converged_since = None  # convergence counts from after the event
            new_target = self.pending.pop(0)[1](self.world)
            if new_target is not None:
                px, measured = new_target if isinstance(new_target, tuple) else (new_target,) * 2
                self.target_c = resample(np.asarray(px, dtype=np.float64), self.n)
                self.target_m = resample(np.asarray(measured, dtype=np.float64), self.n)
                self.s_d = self.features(self.target_m)
                self.controller.set_target(self.s_d)

    def perceive(self, st: _Step) -> None:
        """Render what this period needs and perceive it; the first step has the start
        frame, perceived during the setup. Reads the joint positions too."""
        if st.k > 0:
            keep = self.keep_all or (
                bool(self.cfg.frame_every) and st.k % self.cfg.frame_every == 0
            )
            self.t_frame = time.perf_counter()
            self.frame, seen = self._timed(
                "render", grab, self.world, self.perceiver, self.cam, keep
            )
            self.t_frame = _frame_time(self.world, self.cam, self.t_frame)
            st.q = self.world.q  # with the frame: a real arm moves while perception runs
            self.m = self._timed("perceive", self.perceiver, seen, self.world)
        else:
            self.ms["ms_render"] = self.ms["ms_perceive"] = 0.0
            st.q = self.world.q
        st.m = self.m

    def features_of(self, st: _Step) -> None:
        """The features of the measurement (``None``: unusable), low-pass filtered."""
        assert st.m is not None
        s = self.features(st.m.centreline) if st.m.centreline is not None else None
        if s is not None and self.alpha < 1.0:
            self.s_filt = self.s_filt + self.alpha * (s - self.s_filt)
            s = self.s_filt.copy()
        st.s = s

    def score(self, st: _Step) -> None:
        """The errors at the instant of the frame (before this period's motion)."""
        assert st.m is not None
        n = self.n
        seen_px = st.m.pixels
        # the perceived error against the target as perception saw it (2-D), else the truth
        seen_target = self.target_m if self.target_m.shape[1] == 2 else self.target_c
        px = rms_distance(seen_px, seen_target) if seen_px is not None else math.nan
        px_true = mm_true = math.nan
        if self.truth is not None:
            px_true = rms_distance(self._truth_px(), self.target_c)
            if self.target_3d is not None:
                c3 = resample(self.truth.centreline_3d(), n)
                mm_true = 1000.0 * rms_distance(c3, resample(self.target_3d, n))
        c = st.m.centreline
        mm = (
            1000.0 * rms_distance(resample(c, n), self.target_m)
            if c is not None and c.shape[1] == 3 and self.target_m.shape[1] == 3
            else math.nan
        )
        st.err = _Errors(px, px_true, mm, mm_true, self.in_mm)

    def estimate(self, st: _Step) -> None:
        """The controller's update of ``J_hat`` from usable features and the input executed
        last period (a fault output when it refuses the features)."""
        if st.s is not None:
            self.last_valid_t = st.t
            st.fault = self.controller.estimate(st.s, u_applied=self._executed(st))

    def _executed(self, st: _Step) -> Array:
        """What the controller is told the arm executed since its last update, rad/s
        (``LoopConfig.executed``): the measured motion since the last frame it was given
        over one period (so ``dt J u`` is the displacement the feature change spans, also
        after held frames), or the last safe command; the command too where the motion is
        not finite or exceeds 1.5 times a limit (a stale or wrapped joint reading), counted
        in ``executed_fallbacks``."""
        q = np.asarray(st.q, dtype=np.float64)
        (q_ref, k_ref), self.q_ref = self.q_ref, (q.copy(), st.k)
        if self.cfg.executed != "motion" or q_ref is None:
            return self.u_applied
        u = (q - q_ref) / self.dt
        bound = 1.5 * (st.k - k_ref)  # the periods the displacement spans
        if not (np.all(u <= bound * self.u_max) and np.all(u >= bound * self.u_min)):
            self.executed_fallbacks += 1
            return self.u_applied
        return u

    def command(self, st: _Step) -> None:
        """The control law's command, or zero velocity (the arm held, the controller not
        called) without usable features."""
        if st.s is None:
            assert st.m is not None
            zero = np.zeros(self.u_min.size)
            nan = np.full(self.controller.p, np.nan)
            st.out = ControlOutput(zero, zero, nan, reason=f"hold: {st.m.status}")
        else:
            st.out = st.fault if st.fault is not None else self.controller.command(st.q)

    def safety(self, st: _Step) -> None:
        """The safety rules on the controller's command, in order."""
        out, err = st.out, st.err
        assert out is not None and err is not None and st.q is not None
        ctx = StepContext(
            t=st.t,
            q=st.q,
            v=out.v,
            commanded=st.s is not None and not out.fault,
            error=err.judged,
            estimator=out.estimator,
            cond=out.cond,
        )
        st.u, st.events, st.safety_log = apply_rules(self.rules, out.u, ctx)

    def apply(self, st: _Step) -> None:
        """The world executes the safe command for one period; the controller is told.
        A world on a real-time clock waits for the end of the period on its pacer
        (:mod:`.pacing`): its lateness is logged (``late_ms``)."""
        self.ms["ms_frame_to_command"] = 1e3 * (time.perf_counter() - self.t_frame)
        self.world.step(st.u, self.dt)
        self.u_applied = st.u
        if self.pacer is not None:
            self.ms["late_ms"] = 1e3 * self.pacer.late_s

    def log(self, st: _Step) -> None:
        """The step's log row, its events and (every ``frame_every``-th step) its frame."""
        m, s, out, err, u = st.m, st.s, st.out, st.err, st.u
        assert m is not None and out is not None and err is not None and u is not None
        ctl, p = self.controller, self.controller.p
        v = out.v
        u_min, u_max = self.u_min, self.u_max
        # "saturated": the designed command reaches a limit (within 0.1 %)
        saturated = bool(np.any(np.abs(v) >= (1.0 - 1e-3) * np.where(v >= 0, u_max, -u_min)))
        diag = {**ctl.diagnostics(), **ctl.estimator.diagnostics()}
        nan_p = np.full(p, np.nan)
        if self.monitor is not None and s is not None:
            # a bridged (gap) frame is partly inferred: not checked (shapeservo.lyapunov)
            self.monitor.record(measured=m.status == "ok")
        row: dict[str, Any] = {
            "t": st.t,
            "rms_px": err.px,
            "rms_px_true": err.px_true,
            "rms_mm": err.mm,
            "rms_mm_true": err.mm_true,
            "status": m.status,
            "valid": s is not None,
            "confidence": m.confidence,
            "fault": out.fault,
            "reason": out.reason,
            "estimator": out.estimator,
            "cond": out.cond,
            "eta1": float(diag.pop("eta1", math.nan)),
            "eta2": float(diag.pop("eta2", math.nan)),
            "saturated": saturated,
            "violation": st.safety_log["violation"],
            "position_scaled": st.safety_log.get("position_scaled", False),
        }
        for name, vec in (
            ("s", s if s is not None else np.full(p, np.nan)),
            ("s_d", self.s_d),
            ("e1", out.e1),
            ("sigma1", diag.pop("sigma1", nan_p)),
            ("sigma2", diag.pop("sigma2", nan_p)),
            ("v", v),
            ("u", u),
            ("u_min", u_min),
            ("u_max", u_max),
            ("q", st.q),
        ):
            row.update(_columns(name, np.asarray(vec, dtype=np.float64)))
        row["at_limit"] = st.safety_log.get("at_limit", 0)
        row["event"] = " ".join(e.name for e in st.events)
        for name, value in diag.items():  # the laws' other diagnostics, after the fixed ones
            x = np.asarray(value, dtype=np.float64)
            row.update({name: float(x)} if x.ndim == 0 else _columns(name, x))
        self.events_log += [{"t": st.t, "event": e.name, **e.detail} for e in st.events]
        self.rows.append(row)
        if self.cfg.frame_every and self.frame is not None and st.k % self.cfg.frame_every == 0:
            self.frames.append((st.t, self.frame, m.pixels))

    def observe(self, st: _Step) -> None:
        """Tell the observer what the step saw and did."""
        assert self.observer is not None and st.m is not None and st.out is not None
        assert st.q is not None and st.u is not None
        seen_target = self.target_m if self.target_m.shape[1] == 2 else self.target_c
        self.observer.step(
            StepView(
                st.k,
                st.t,
                self.frame,
                st.q,
                st.m.pixels,
                seen_target,
                st.out.v,
                st.u,
                self.rows[-1],
            )
        )

    def stop(self, st: _Step) -> str | None:
        """``"converged"`` (held under the threshold since the last scheduled event, and no
        event left to come: an episode never stops before its disturbance), ``"watchdog"``
        or ``None``."""
        err, t, cfg, dt = st.err, st.t, self.cfg, self.dt
        assert err is not None
        if self.progress is not None:
            self.progress(t + dt, err.px_true if self.truth is not None else err.px)
        if err.judged <= self.threshold:
            self.converged_since = t if self.converged_since is None else self.converged_since
            held = t + dt - self.converged_since >= cfg.hold_s
            if cfg.hold_s > 0 and held and not self.pending:
                return "converged"
        else:
            self.converged_since = None
        if t + dt - self.last_valid_t > cfg.watchdog_s:
            return "watchdog"
        return None

    # --------------------------------------------------------------- finish
    def finish(self, stopped_by: str, wall: float) -> Episode:
        """The episode: its log, summary, frames and shapes."""
        ctl, est, cfg = self.controller, self.controller.estimator, self.cfg
        final_image = self.world.render(self.cam) if cfg.frame_every else None
        final_px = self._truth_px() if self.truth is not None else self.m.pixels
        log = pd.DataFrame(self.rows)
        monitor = self.monitor
        lyap = monitor.check() if monitor is not None and len(monitor) > 1 else None
        if lyap is not None and lyap.checked == 0.0:
            lyap = None  # no frame was a full measurement (all bridged): nothing was checked
        summary = summarise(log, cfg, self.dt, stopped_by, wall, lyap, self.in_mm)
        events = self.events_log
        summary.update(
            {
                "controller": ctl.label,
                "events": events,
                "stall_events": sum(e["event"] == "stall_at_limit" for e in events),
                "cond_guard_events": sum(e["event"] == "cond_guard" for e in events),
                "executed_fallbacks": self.executed_fallbacks,
                "estimator_name": est.name,
                "features": self.features.label,
                "p": ctl.p,
                "q": ctl.q,
                "explore_s": self.explore_s,
                "controller_stats": ctl.counters(),
                "estimator_stats": est.counters(),
                "feature_noise": [float(x) for x in self.feature_noise0],
                # raised by the controller to what it measured on the servo's own frames
                "feature_noise_servo": [float(x) for x in est.feature_noise],
                "explore_wall_s": self.explore_wall_s,
                "perfect_perception": not self.needs_frame,
            }
        )
        return Episode(
            log=log,
            summary=summary,
            frames=self.frames,
            start_image=self.start_image,
            final_image=final_image,
            target_px=self.target_c,
            start_px=self.start_px,
            final_px=np.asarray(final_px),
            lyapunov=lyap,
        )


def _frame_time(world: Any, camera: int | str, default: float | None = None) -> float:
    """When the world's latest frame of ``camera`` was taken (s, ``time.perf_counter()``):
    its ``frame_time(camera)`` when it has one and knows (a real camera stamps its frames),
    else ``default`` (the time it was asked for), else now."""
    stamp = getattr(world, "frame_time", None)
    t = stamp(camera) if stamp is not None else None
    if t is not None:
        return float(t)
    return time.perf_counter() if default is None else default


def _columns(prefix: str, x: Array) -> dict[str, float]:
    return {f"{prefix}_{i}": float(v) for i, v in enumerate(x)}


def run_episode(
    world: Any,
    task: Task,
    controller: JacobianController,
    perceiver: Perceiver | None = None,
    config: LoopConfig | None = None,
    *,
    start: Start | None = None,
    progress: Callable[[float, float], None] | None = None,
    observer: StepObserver | None = None,
) -> Episode:
    """Servo the cable from its current shape to the task's target; return the episode.

    Parameters
    ----------
    world : World
        Arm + camera (:class:`~shapeservo.robot.interface.World`); with ``position_limits()``
        the position rules of :mod:`shapeservo.loop.safety` apply.
    task : Task
        The target centreline (px, gripper end first), the feature map, the target as
        perception sees it, scheduled events and the ground truth that scores the run
        (:class:`~shapeservo.loop.task.Task`).
    controller : JacobianController
        Controller with its estimator (``p = task.features.dim``). The loop asks it for
        ``diagnostics()`` (logged), ``counters()`` (summarised) and
        ``lyapunov_monitor(dt)``.
    perceiver : Perceiver, optional
        Default: :class:`~shapeservo.perception.perceivers.PerfectPerception` if
        ``config.perfect_perception`` else
        :class:`~shapeservo.perception.perceivers.ImagePerception`. A measurement
        disturbance is the caller's: pass ``DisturbedPerception(perceiver, ...)``
        (:mod:`shapeservo.perception.disturbed`).
    config : LoopConfig
        Episode settings.
    start : Start, optional
        The initial Jacobian, or an exploration to start from, and the feature noise
        (:class:`~shapeservo.loop.task.Start`); by default ``J_hat`` is explored at the
        start (``config.explore``).
    progress : callable ``(t, rms_px)``, optional
        Called after each step (for a progress bar).
    observer : StepObserver, optional
        Told how the episode starts and what each step did (a recorder:
        :class:`~shapeservo.record.BagRecorder`); see :mod:`shapeservo.loop.observer`.

    Returns
    -------
    Episode

    Log columns
    -----------
    ``t`` (s), ``rms_px`` (perceived), ``rms_px_true`` / ``rms_mm_true`` (ground truth, NaN
    without; mm: whole-centreline 3-D RMS error), ``rms_mm`` (perceived, 3-D perception
    only), ``status``, ``confidence``, ``fault``, ``reason``, ``estimator``, ``cond``,
    ``eta1``, ``eta2``, ``saturated``, ``violation``, ``position_scaled`` (the loop's rule
    changed the controller's output), ``at_limit`` (joints whose design pushes into a
    reached position limit), ``event`` (``stall_at_limit`` when such a push has not reduced
    the error by 5 % for ``stall_s``; ``cond_guard`` when the conditioning guard starts to
    act after a second without; ``non_finite_command``; all also listed in
    ``summary["events"]``); vectors as ``s_i``, ``s_d_i``, ``e1_i``, ``sigma1_i``,
    ``sigma2_i``, ``v_j``, ``u_j``, ``u_min_j``, ``u_max_j``, ``q_j``; stage times
    ``ms_render``, ``ms_perceive``, ``ms_features``, ``ms_score``, ``ms_estimate``,
    ``ms_command``, ``ms_safety``, ``ms_physics``, ``ms_log``, ``ms_control`` (the
    controller's whole step: ``ms_estimate + ms_command``) and ``ms_frame_to_command``
    (from the frame being taken, the world's ``frame_time(camera)`` when it stamps its
    frames, else the render request, to the command being sent; the first step's frame
    is the one taken at the start). ``eta1``, ``eta2``,
    ``sigma1_i`` and ``sigma2_i`` come from the controller's and the estimator's
    ``diagnostics()`` (NaN where they give none); any other diagnostic they give is
    logged after the fixed columns (a float as ``name``, a vector as ``name_i``).
    """
    run = _Servo(world, task, controller, perceiver, config or LoopConfig(), progress, observer)
    with arm_stopped(world):  # a real arm stops on every way out (loop/stopping.py)
        run.start(start or Start())
        n_steps = max(1, math.ceil(run.cfg.duration / run.dt - 1e-9))
        stopped_by = "time"
        wall0 = time.perf_counter()
        pacer = run.pacer
        if pacer is not None:  # the set-up's own pace is not the loop's
            pacer.begin_period()
            missed0, worst0 = pacer.n_misses, pacer.worst_late_s
            pacer.worst_late_s = 0.0
        for k in range(n_steps):
            stop = run.step(k)
            if stop is None and pacer is not None and pacer.late_s > pacer.max_late_s:
                stop = "deadline"
            if stop is not None:
                stopped_by = stop
                break
    ep = run.finish(stopped_by, time.perf_counter() - wall0)
    if pacer is not None:
        ep.summary["deadline_misses"] = pacer.n_misses - missed0
        ep.summary["worst_late_ms"] = 1e3 * pacer.worst_late_s
        pacer.worst_late_s = max(pacer.worst_late_s, worst0)
    return ep
