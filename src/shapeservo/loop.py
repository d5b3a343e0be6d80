"""One closed-loop episode: render -> perceive -> features -> estimate J -> control -> apply.

The loop runs at the camera rate (``world.config.dt``, 30 Hz by default; the world integrates
the physics in substeps). Everything is logged per step in a table that loads in pandas.
Safe behaviour, in order of precedence:

1. a frame whose centreline is unusable (status other than ``ok``) holds the arm: zero
   velocity is applied and the controller is told so (the estimator learns nothing from it);
2. when no valid frame has arrived for ``watchdog_s`` the episode stops (``stopped_by =
   "watchdog"``);
3. near a joint position limit the speed towards it is capped at the velocity limit times
   ``clip((d - margin) / band, 0, 1)`` and stops ``position_margin`` rad before the limit
   (:func:`shapeservo.joint_limits.position_box`; a world without ``position_limits()``
   skips this). The controller is given the same limits and the joint positions, so it
   plans inside this box (keeping the direction of its command) and the rule only acts as a
   safety net; whatever was executed is reported back to the controller (``u_applied``), so
   its estimator and its anti-windup integral see the executed input;
4. the command is clipped to the world's velocity limits before it is applied, whatever the
   controller returned; the violation (should be 0) is logged.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.control.base import JacobianController
from shapeservo.control.smc import IntegralSMC
from shapeservo.convergence import held
from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.estimation import explore_jacobian
from shapeservo.features import FeatureMap
from shapeservo.geometry import black_outside, resample, rms_distance, world_to_camera
from shapeservo.joint_limits import PositionLimits, position_box
from shapeservo.lyapunov import LyapunovMonitor

__all__ = [
    "DepthPerception",
    "Episode",
    "Exploration",
    "ImagePerception",
    "LoopConfig",
    "Measurement",
    "Perceiver",
    "PerfectPerception",
    "PerfectPerception3D",
    "explore",
    "initial_jacobian",
    "limit_position",
    "run_episode",
]


@dataclass(frozen=True)
class LoopConfig:
    """Settings of one episode.

    Attributes
    ----------
    duration : float
        Time budget of the servoing phase, s (simulated or real).
    converge_px : float
        2-D runs have converged once the RMS centreline error in the image is at most this
        (px).
    converge_mm : float
        3-D runs (features of the 3-D shape, :attr:`FeatureMap.three_d`) have converged once
        the whole-centreline 3-D RMS error is at most this (mm).
    hold_s : float
        Converged means under the threshold for this long (s), at an early stop and at the
        end of the budget alike; the episode stops early once it has held; ``0``: under the
        threshold at the last step, and the whole budget runs.
    n_points : int
        Points of the resampled centreline used for errors and features.
    camera : int or str
        Camera the controller looks through.
    perfect_perception : bool
        Use the simulator's projected ground truth instead of the image.
    explore : bool
        Start from an exploratory estimate of ``J`` (small moves of each joint).
    explore_fraction : float
        Exploration speed, fraction of each joint's smaller limit.
    explore_duration : float
        Duration of each exploratory half-move, s.
    explore_settle : float
        Zero-velocity wait before each exploratory measurement, s.
    explore_frames : int
        Frames averaged (arm still) for each exploratory measurement, against noise; their
        spread is the feature noise given to the estimator.
    explore_target : float
        Wanted feature response of each exploratory move (feature units, ~px for the
        image features); the step adapts to it (see :func:`explore`). 0: fixed steps. The
        default 6 leaves the default scene's steps as they are (responses 3-11 px).
    watchdog_s : float
        Stop when no valid frame arrived for this long, s.
    frame_every : int
        Keep every k-th camera frame for the animation (0: none).
    position_margin : float
        Joints stop this far from their position limits, rad.
    position_band : float
        Width of the band before the margin where motion towards a limit is scaled down, rad.
    feature_tau : float
        Time constant of a first-order low-pass filter on the measured features, s
        (0: off). Trades a lag of about ``feature_tau`` for less pixel noise.
    stall_s : float
        A *stall at a limit* is logged (an event, see :func:`run_episode`) when for this long
        a joint's designed command pushed into a position limit it had reached and the error
        did not fall by 5 %, s.
    """

    duration: float = 30.0
    converge_px: float = 2.0
    converge_mm: float = 5.0
    hold_s: float = 1.0
    n_points: int = 32
    camera: int | str = 0
    perfect_perception: bool = False
    explore: bool = True
    explore_fraction: float = 0.3
    explore_duration: float = 0.3
    explore_settle: float = 0.3
    explore_frames: int = 5
    explore_target: float = 6.0
    watchdog_s: float = 0.5
    frame_every: int = 3
    position_margin: float = 0.02
    position_band: float = 0.15
    feature_tau: float = 0.0
    stall_s: float = 3.0

    def __post_init__(self) -> None:
        check_positive(self.duration, "loop.duration")
        check_positive(self.converge_px, "loop.converge_px")
        check_positive(self.converge_mm, "loop.converge_mm")
        check_positive(self.hold_s, "loop.hold_s", allow_zero=True)
        check_positive(self.explore_fraction, "loop.explore_fraction")
        check_positive(self.explore_duration, "loop.explore_duration")
        check_positive(self.explore_settle, "loop.explore_settle", allow_zero=True)
        check_positive(self.watchdog_s, "loop.watchdog_s")
        check_positive(self.explore_target, "loop.explore_target", allow_zero=True)
        check_positive(self.position_margin, "loop.position_margin", allow_zero=True)
        check_positive(self.position_band, "loop.position_band")
        check_positive(self.feature_tau, "loop.feature_tau", allow_zero=True)
        check_positive(self.stall_s, "loop.stall_s")
        for name, lo, hi in (
            ("n_points", 4, 1000),
            ("explore_frames", 1, 1000),
            ("frame_every", 0, 10**6),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
                raise ConfigError(f"loop.{name} must be an integer in [{lo}, {hi}], got {v!r}")
            object.__setattr__(self, name, int(v))


@dataclass(frozen=True)
class Measurement:
    """What perception made of one frame.

    Attributes
    ----------
    centreline : ndarray (N, 2), (N, 3) or (N, 4), or None
        Ordered centreline, gripper end first: px for 2-D perception, m in the camera frame
        for depth perception, two views' px side by side for two-view perception
        (:mod:`shapeservo.stereo`); ``None`` when unusable.
    status : str
        ``"ok"`` or the reason it is unusable.
    confidence : float
        In [0, 1].
    centreline_px : ndarray (N, 2), optional
        The same centreline in pixels, when ``centreline`` is 3-D.
    """

    centreline: NDArray[np.float64] | None
    status: str = "ok"
    confidence: float = 1.0
    centreline_px: NDArray[np.float64] | None = None

    @property
    def pixels(self) -> NDArray[np.float64] | None:
        """The centreline in pixels (the measurement itself for 2-D perception)."""
        if self.centreline_px is not None:
            return self.centreline_px
        if self.centreline is not None and self.centreline.shape[1] == 2:
            return self.centreline
        return None


class Perceiver(Protocol):
    """Turns the current camera frame (and, in simulation, the world) into a measurement."""

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement: ...


class PerfectPerception:
    """The simulator's projected ground truth (no image processing): an upper bound."""

    def __init__(self, camera: int | str = 0, n_points: int = 32) -> None:
        self.camera, self.n_points = camera, n_points

    needs_frame = False

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        return Measurement(resample(world.centreline_px(self.camera), self.n_points))


class ImagePerception:
    """Segmentation + the ordered-centreline tracker on each rendered frame.

    A result is used when its status is ``ok`` or ``gap`` (a short occluded stretch bridged
    smoothly between the visible pieces, at or above the confidence threshold);
    ``low_confidence``, ``no_object``, ``several_objects`` and ``bad_input`` hold the arm.
    Any exception raised while perceiving a frame is reported as ``bad_input`` (the arm is
    held), never propagated.

    The next frame only needs the neighbourhood of the cable: :meth:`roi` is the tracker's
    region of interest (the last centreline's bounding box with a margin) grown by
    ``render_margin_px``, and the loop renders only that rectangle (black elsewhere). When
    the tracker would need the rest of the frame (the cable leaves its region) such a frame
    is ``low_confidence`` and the next one is rendered whole.

    Parameters
    ----------
    n_points : int
        Points per centreline.
    start_hint : (2,) px, optional
        Pixel of the gripper end (orients the first frame).
    roi_margin_px : float
        Margin of the rendered region of interest, px.
    perception : PerceptionConfig, optional
        Segmenter, extractor and tracker settings (the run configuration's
        ``[perception]`` section); default: the simulated orange cable's colour range.
    segmenter : Segmenter, optional
        Overrides the configuration's segmenter: any callable ``rgb -> mask``.
    render_margin_px : float
        Extra margin (px) of the rendered region around the tracker's region of interest.
    """

    needs_frame = True
    usable = frozenset({"ok", "gap"})

    def __init__(
        self,
        n_points: int = 32,
        start_hint: NDArray[np.float64] | None = None,
        perception: Any = None,
        segmenter: Any = None,
        render_margin_px: float = 16.0,
    ) -> None:
        from shapeservo.perception.config import PerceptionConfig

        check_positive(render_margin_px, "render_margin_px", allow_zero=True)
        cfg = perception if perception is not None else PerceptionConfig()
        self.tracker = cfg.make_tracker(n_points, start_hint)
        if segmenter is not None:
            if not callable(segmenter):
                raise ConfigError(f"segmenter must be callable rgb -> mask, got {segmenter!r}")
            self.tracker.segmenter = segmenter
        self.render_margin_px = float(render_margin_px)
        self._shape: tuple[int, int] | None = None  # (H, W) of the last frame
        self._valid: tuple[int, int, int, int] | None = None  # what the next frame holds

    def roi(self) -> tuple[int, int, int, int] | None:
        """``(x0, y0, x1, y1)`` (px) the next frame needs, or ``None`` for the whole frame.

        The caller promises that the next frame holds real pixels at least there.
        """
        last = self.tracker.last
        self._valid = None
        if self._shape is None or last is None or last.status.value not in self.usable:
            return None
        box = self.tracker.roi(self._shape)
        if box is None:
            return None
        m = math.ceil(self.render_margin_px)
        self._valid = (box[0] - m, box[1] - m, box[2] + m, box[3] + m)
        return self._valid

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        if frame is None:
            return Measurement(None, "no frame", 0.0)
        valid, self._valid = self._valid, None
        self._shape = frame.shape[:2]
        try:
            res = self.tracker.update(frame, valid=valid)
        except Exception:  # a bad frame holds the arm, it never ends the episode
            return Measurement(None, "bad_input", 0.0)
        status = res.status.value
        if status not in self.usable:
            return Measurement(None, status, float(res.confidence))
        return Measurement(np.asarray(res.points, dtype=np.float64), status, float(res.confidence))


class PerfectPerception3D:
    """Ground-truth 3-D centreline in the camera frame (m): the 3-D variant's upper bound."""

    needs_frame = False

    def __init__(self, camera: int | str = 0, n_points: int = 32) -> None:
        self.camera, self.n_points = camera, n_points

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        c3 = world_to_camera(world.centreline_3d(), world.camera_pose(self.camera))
        return Measurement(
            resample(c3, self.n_points),
            centreline_px=resample(world.centreline_px(self.camera), self.n_points),
        )


class DepthPerception(ImagePerception):
    """The 3-D variant: the image centreline lifted to 3-D with the depth image (m, camera).

    Lifting needs the depth camera's intrinsics (an RGB-D sensor reports them); they stay
    inside perception (the controller still only sees features). Depth sees the near surface
    of the cable: each point is pushed back along its viewing ray by the cable ``radius`` (m)
    to estimate the axis. Points without a valid depth reading (missing pixels at the
    cable's edges and ends, dropouts) take their depth from their neighbours along the
    centreline; a frame where more than ``1 - min_valid`` of the points lack one holds the
    arm (status ``no_depth``). ``sensor`` (a :class:`~shapeservo.sim.depth_sensor.DepthSensor`)
    turns a simulator's exact depth into a sensor's reading; a real RGB-D camera's
    ``render_depth`` needs none.
    """

    def __init__(
        self,
        n_points: int = 32,
        start_hint: NDArray[np.float64] | None = None,
        camera: int | str = 0,
        radius: float = 0.0,
        perception: Any = None,
        segmenter: Any = None,
        sensor: Any = None,
        min_valid: float = 0.75,
    ) -> None:
        super().__init__(n_points, start_hint, perception=perception, segmenter=segmenter)
        self.camera = camera
        self.radius = float(radius)
        self.sensor = sensor
        self.min_valid = float(min_valid)

    def __call__(self, frame: NDArray[np.uint8] | None, world: Any) -> Measurement:
        from shapeservo.perception import lift_depth

        m = super().__call__(frame, world)
        if m.centreline is None:
            return m
        depth = world.render_depth(self.camera)
        if self.sensor is not None:
            depth = self.sensor.apply(depth)
        K = world.camera_intrinsics(self.camera)
        pts = lift_depth(m.centreline, depth, K)
        z = pts[:, 2]
        ok = np.isfinite(z)
        if ok.mean() < self.min_valid:
            return Measurement(None, "no_depth", m.confidence)
        if not ok.all():  # fill the gaps along the centreline (z varies smoothly along it)
            idx = np.arange(len(z))
            z = np.interp(idx, idx[ok], z[ok])
            rays = np.linalg.solve(K, np.vstack([m.centreline.T, np.ones(len(z))])).T
            pts = rays / rays[:, 2:3] * z[:, None]
        if self.radius:
            pts = pts + self.radius * pts / np.linalg.norm(pts, axis=1, keepdims=True)
        pts = resample(pts, len(pts))  # equal spacing along the 3-D arc, not the image arc
        return Measurement(pts, m.status, m.confidence, centreline_px=m.centreline)


@dataclass
class Episode:
    """Everything one episode produced.

    Attributes
    ----------
    log : pandas.DataFrame
        One row per control step (see :func:`run_episode` for the columns).
    summary : dict
        Scalars: ``converged`` (under the threshold of ``success_metric``, px or mm, for
        ``hold_s``), ``final_rms_px``, ``final_rms_mm``, ``within_mm``, ``in_3d`` (what the
        result means in 3-D, in words), ``time_to_converge_s``, ``max_limit_violation``,
        ``saturated_fraction`` and more.
    frames : list of (t, image, measured centreline or None)
        Every ``frame_every``-th camera frame.
    start_image, final_image : ndarray or None
        Camera frames at the start and the end.
    target_px : ndarray (N, 2)
        Target centreline, px.
    start_px : ndarray (N, 2)
        Start centreline, px (ground truth when known).
    lyapunov : object or None
        :class:`~shapeservo.lyapunov.LyapunovCheck` of the run, for the SMC.
    """

    log: pd.DataFrame
    summary: dict[str, Any]
    frames: list[tuple[float, NDArray[np.uint8], NDArray[np.float64] | None]] = field(repr=False)
    start_image: NDArray[np.uint8] | None = field(repr=False)
    final_image: NDArray[np.uint8] | None = field(repr=False)
    target_px: NDArray[np.float64] = field(repr=False)
    start_px: NDArray[np.float64] = field(repr=False)
    final_px: NDArray[np.float64] = field(repr=False)
    lyapunov: Any = field(default=None, repr=False)


def limit_position(
    u: NDArray[np.float64],
    q: NDArray[np.float64],
    q_min: NDArray[np.float64],
    q_max: NDArray[np.float64],
    dt: float,
    margin: float,
    band: float,
    u_min: NDArray[np.float64] | None = None,
    u_max: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Cap joint velocities ``u`` (rad/s) near the position limits ``q_min, q_max`` (rad).

    The speed towards a limit is at most ``level * clip((d - margin) / band, 0, 1)``, ``d``
    the distance to that limit, and one period of length ``dt`` never crosses
    ``limit -+ margin``; ``level`` is the velocity limit in that direction (``u_min``,
    ``u_max``), or the speed ``|u_i|`` itself when they are not given (then motion towards a
    limit is scaled down linearly). Motion away from a limit is untouched;
    ``|result| <= |u|``. The rule is :func:`shapeservo.joint_limits.position_box`.
    """
    a = np.abs(u)
    lo, hi, _, _ = position_box(
        q,
        q_min,
        q_max,
        a if u_min is None else -np.asarray(u_min),
        a if u_max is None else np.asarray(u_max),
        dt,
        margin,
        band,
    )
    return np.minimum(np.maximum(u, lo), hi)


def _columns(prefix: str, x: NDArray[np.float64]) -> dict[str, float]:
    return {f"{prefix}_{i}": float(v) for i, v in enumerate(x)}


def _takes_roi(world: Any) -> bool:
    """Whether ``world.render`` accepts ``roi=`` (renders only a region of interest)."""
    try:
        return "roi" in inspect.signature(world.render).parameters
    except (TypeError, ValueError):
        return False


def _grab(
    world: Any, perceiver: Perceiver, camera: int | str, keep: bool
) -> tuple[NDArray[np.uint8] | None, NDArray[np.uint8] | None]:
    """Render what this period needs: ``(whole frame or None, what perception sees or None)``.

    Perception sees only its region of interest (``perceiver.roi()``, black elsewhere), so it
    computes the same whether or not the whole frame is also rendered for the report
    (``keep``); without ``keep`` only that rectangle is rasterised when the world can.
    """
    needs = bool(getattr(perceiver, "needs_frame", True))
    if not (needs or keep):
        return None, None
    roi_of = getattr(perceiver, "roi", None)
    roi = roi_of() if (needs and roi_of is not None) else None
    if not keep and roi is not None and _takes_roi(world):
        return None, world.render(camera, roi=roi)
    full = world.render(camera)
    return (full if keep else None), (black_outside(full, roi) if needs else None)


def _next_valid(
    world: Any,
    perceiver: Perceiver,
    cfg: LoopConfig,
    dt: float,
    keep_frame: bool = False,
    retries: int = 10,
) -> tuple[NDArray[np.uint8] | None, Measurement]:
    """The next frame with a usable centreline, holding the arm still between tries.

    Returns the whole frame (rendered only when ``keep_frame``) and its measurement; raises
    :class:`ShapeServoError` after ``retries`` unusable frames.
    """
    q = world.velocity_limits()[0].size
    for k in range(retries):
        if k:
            world.step(np.zeros(q), dt)
        frame, seen = _grab(world, perceiver, cfg.camera, keep_frame)
        m = perceiver(seen, world)
        if m.centreline is not None:
            return frame, m
    raise ShapeServoError(f"perception failed {retries} frames in a row: {m.status}")


@dataclass(frozen=True)
class Exploration:
    """What the exploratory moves measured.

    Attributes
    ----------
    J0 : ndarray (p, q)
        Initial Jacobian estimate (feature units per rad).
    feature_noise : ndarray (p,)
        Standard deviation of each feature over the still frames of the measurements
        (pooled within each group of ``explore_frames`` frames; feature units); zeros with
        one frame per measurement.
    sim_s : float
        Simulated (or real) time the exploration took, s.
    wall_s : float
        Wall time it took, s.
    world_state : object or None
        ``world.snapshot()`` after the exploration (``None`` when the world has none): with
        it and ``perceiver`` the same exploration can start other episodes (e.g. other
        controllers on the same target; see :mod:`shapeservo.experiments.explore_cache`).
    perceiver : Perceiver or None
        The perceiver as the exploration left it (its tracker has seen the last frame).
    """

    J0: NDArray[np.float64]
    feature_noise: NDArray[np.float64]
    sim_s: float = 0.0
    wall_s: float = 0.0
    world_state: Any = field(default=None, repr=False)
    perceiver: Any = field(default=None, repr=False)


def explore(
    world: Any,
    perceiver: Perceiver,
    features: FeatureMap,
    u_min: NDArray[np.float64],
    u_max: NDArray[np.float64],
    config: LoopConfig | None = None,
    dt: float = 1.0 / 30.0,
) -> Exploration:
    """Initial ``J_hat`` and the feature noise, by exploratory moves of each joint.

    Each joint moves forth and back at ``explore_fraction`` of its smaller limit (see
    :func:`~shapeservo.estimation.explore_jacobian`); every measurement waits
    ``explore_settle`` s with the arm still and averages ``explore_frames`` frames, whose
    spread gives the feature noise. With ``explore_target > 0`` a joint whose features moved
    by less than half (or more than 4 times) that is moved again with an adapted speed, so
    every column is measured with a similar signal whatever the view. The arm ends where it
    started.
    """
    cfg = config or LoopConfig()
    q = np.asarray(u_min).size
    spreads: list[NDArray[np.float64]] = []
    t_world0, t_wall0 = world.time, time.perf_counter()

    def apply(u: NDArray[np.float64], seconds: float) -> None:
        for _ in range(max(1, round(seconds / dt))):
            world.step(u, dt)

    def measure() -> NDArray[np.float64]:
        if cfg.explore_settle > 0:
            apply(np.zeros(q), cfg.explore_settle)
        samples = [features(_next_valid(world, perceiver, cfg, dt)[1].centreline)]
        for _ in range(int(cfg.explore_frames) - 1):
            world.step(np.zeros(q), dt)
            samples.append(features(_next_valid(world, perceiver, cfg, dt)[1].centreline))
        if len(samples) > 1:
            spreads.append(np.var(samples, axis=0, ddof=1))
        return np.mean(samples, axis=0)

    J0 = explore_jacobian(
        apply,
        measure,
        u_min,
        u_max,
        fraction=cfg.explore_fraction,
        duration=cfg.explore_duration,
        target_response=cfg.explore_target if cfg.explore_target > 0 else None,
    )
    if cfg.explore_settle > 0:
        apply(np.zeros(q), cfg.explore_settle)
    p = J0.shape[0]
    noise = np.sqrt(np.mean(spreads, axis=0)) if spreads else np.zeros(p)
    return Exploration(
        J0=J0,
        feature_noise=noise,
        sim_s=float(world.time - t_world0),
        wall_s=time.perf_counter() - t_wall0,
        world_state=world.snapshot() if hasattr(world, "snapshot") else None,
        perceiver=perceiver,
    )


def initial_jacobian(
    world: Any,
    perceiver: Perceiver,
    features: FeatureMap,
    u_min: NDArray[np.float64],
    u_max: NDArray[np.float64],
    config: LoopConfig | None = None,
    dt: float = 1.0 / 30.0,
) -> NDArray[np.float64]:
    """Initial ``J_hat`` (p x q) by exploratory moves: :func:`explore`'s ``J0``."""
    return explore(world, perceiver, features, u_min, u_max, config, dt).J0


def run_episode(
    world: Any,
    target_px: NDArray[np.float64],
    controller: JacobianController,
    features: FeatureMap,
    config: LoopConfig | None = None,
    perceiver: Perceiver | None = None,
    *,
    target_3d: NDArray[np.float64] | None = None,
    J0: NDArray[np.float64] | None = None,
    progress: Callable[[float, float], None] | None = None,
    disturbance: Any = None,
    events: Sequence[tuple[float, Callable[[Any], Any]]] = (),
    target_measured: NDArray[np.float64] | None = None,
    feature_noise: NDArray[np.float64] | None = None,
    explored: Exploration | None = None,
) -> Episode:
    """Servo the cable from its current shape to ``target_px``; return the logged episode.

    Parameters
    ----------
    world : World
        Arm + camera (:class:`~shapeservo.robot.interface.World`); a simulated world with
        ground truth adds true errors (px and mm) to the log.
    target_px : ndarray (N, 2)
        Target centreline in the controller's camera, px, gripper end first.
    controller : JacobianController
        Controller with its estimator (``p = features.dim``).
    features : FeatureMap
        Centreline -> features.
    config : LoopConfig
        Episode settings.
    perceiver : Perceiver, optional
        Default: :class:`PerfectPerception` if ``config.perfect_perception`` else
        :class:`ImagePerception`.
    target_3d : ndarray (N, 3), optional
        Target centreline in 3-D (m) for the error in mm.
    J0 : ndarray (p, q), optional
        Initial Jacobian; estimated by exploratory moves when ``None`` and
        ``config.explore``, else zeros are refused.
    progress : callable ``(t, rms_px)``, optional
        Called after each step (for a progress bar).
    disturbance : MeasurementDisturbance, optional
        Corrupts the measurements (noise, drops, delay, failures); see
        :mod:`shapeservo.disturbances`.
    events : sequence of ``(t, callable(world))``
        Called once when the servoing time reaches ``t`` s (e.g. move the camera). A
        callable that returns an (N, 2) array gives a new target centreline (px) for the
        rest of the episode, or a pair ``(px, measured)`` for 3-D perception (the controller
        gets the new ``s_d``; nothing else is reset).
    target_measured : ndarray (N, 3), optional
        The target in the perceiver's space when it is not pixels (3-D perception: m,
        camera frame); the features of the target are computed from it.
    feature_noise : ndarray (p,), optional
        Standard deviation of the feature noise (feature units), given to the estimator
        unless it was configured with its own; measured by the exploration when ``J0`` is
        explored here (:class:`Exploration`).
    explored : Exploration, optional
        Start from this exploration (the world and ``perceiver`` already in the state it
        left them, see :func:`explore`) instead of exploring; its ``J0`` and feature noise
        are used and its times are reported. Ignored when ``J0`` is given.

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
    act after a second without; both also listed in ``summary["events"]``); vectors as
    ``s_i``, ``s_d_i``, ``e1_i``, ``sigma1_i``, ``sigma2_i``, ``v_j``, ``u_j``, ``u_min_j``,
    ``u_max_j``, ``q_j``;
    stage times ``ms_render``, ``ms_perceive``, ``ms_features``, ``ms_control``,
    ``ms_physics``, ``ms_log`` (building this row).
    """
    cfg = config or LoopConfig()
    n = int(cfg.n_points)
    cam = cfg.camera
    target_c = resample(np.asarray(target_px, dtype=np.float64), n)
    if perceiver is None:
        # the target is given gripper end first: its first point orients the first frame
        perceiver = (
            PerfectPerception(cam, n)
            if cfg.perfect_perception
            else ImagePerception(n, start_hint=target_c[0])
        )
    if disturbance is not None and disturbance.active:
        from shapeservo.disturbances import DisturbedPerception

        perceiver = DisturbedPerception(perceiver, disturbance)
    needs_frame = bool(getattr(perceiver, "needs_frame", True))
    target_m = target_c if target_measured is None else resample(target_measured, n)
    s_d = features(target_m)
    u_min, u_max = (np.asarray(a, dtype=np.float64) for a in world.velocity_limits())
    if controller.q != u_min.size or controller.p != features.dim:
        raise ConfigError(
            f"controller is p={controller.p}, q={controller.q} but the features give "
            f"p={features.dim} and the arm has q={u_min.size} joints"
        )
    ctl_lo, ctl_hi = controller.u_min, controller.u_max
    if np.any(ctl_lo < u_min - 1e-12) or np.any(ctl_hi > u_max + 1e-12):
        raise ConfigError("the controller's limits are wider than the arm's velocity limits")
    dt = float(controller.dt)
    has_truth = hasattr(world, "centreline_px")
    # 3-D runs are judged in mm (ground truth when known, else the perceived 3-D centreline)
    in_mm = bool(getattr(features, "three_d", False))
    thr = float(cfg.converge_mm if in_mm else cfg.converge_px)
    q_lim = world.position_limits() if hasattr(world, "position_limits") else None
    if q_lim is not None:
        controller.set_position_limits(
            PositionLimits.of(q_lim[0], q_lim[1], cfg.position_margin, cfg.position_band)
        )
    pending = sorted(events, key=lambda e: e[0])

    # ------------------------------------------------------------ initial estimate
    explore_s = wall_explore = 0.0
    if J0 is None:
        if explored is None:
            if not cfg.explore:
                raise ConfigError("no initial Jacobian J0 given and loop.explore is off")
            explored = explore(world, perceiver, features, ctl_lo, ctl_hi, cfg, dt)
        J0, explore_s, wall_explore = explored.J0, explored.sim_s, explored.wall_s
        if feature_noise is None:
            feature_noise = explored.feature_noise

    # ------------------------------------------------------------------ start
    frame, m = _next_valid(world, perceiver, cfg, dt, keep_frame=bool(cfg.frame_every))
    start_image = frame
    s0 = features(m.centreline)
    est = controller.estimator
    if feature_noise is not None and not np.any(est.feature_noise):
        est.set_feature_noise(feature_noise)
    controller.reset(s0, s_d, J0)
    start_px = resample(world.centreline_px(cam), n) if has_truth else m.pixels
    monitor: LyapunovMonitor | None = None
    if isinstance(controller, IntegralSMC):
        c = controller.config
        has2 = hasattr(est, "sigma2")
        monitor = LyapunovMonitor(
            dt,
            k1=c.k1,
            gamma1=c.gamma1,
            eps1=c.eps1,
            k2=getattr(est, "k2", None) if has2 else None,
            gamma2=getattr(est, "gamma2", None) if has2 else None,
            eps2=getattr(est, "eps2", None) if has2 else None,
            # the design bounds: the largest disturbances the adaptive gains can reach
            eta1_bound=c.eta1_max,
            eta2_bound=getattr(est, "eta2_max", None) if has2 else None,
        )

    alpha = 1.0 - math.exp(-dt / cfg.feature_tau) if cfg.feature_tau > 0 else 1.0
    s_filt = s0.copy()
    rows: list[dict[str, Any]] = []
    frames: list[tuple[float, NDArray[np.uint8], NDArray[np.float64] | None]] = []
    u_applied = np.zeros(u_min.size)
    push_since: float | None = None
    push_err = math.inf
    stall_open = False
    events_log: list[dict[str, Any]] = []
    floored_last = -math.inf
    last_valid_t = 0.0
    converged_since: float | None = None
    stopped_by = "time"
    n_steps = max(1, math.ceil(cfg.duration / dt - 1e-9))
    wall0 = time.perf_counter()
    pc = time.perf_counter
    for k in range(n_steps):
        t = k * dt
        while pending and pending[0][0] <= t + 1e-9:
            new_target = pending.pop(0)[1](world)
            if new_target is not None:
                px, measured = new_target if isinstance(new_target, tuple) else (new_target,) * 2
                target_c = resample(np.asarray(px, dtype=np.float64), n)
                target_m = resample(np.asarray(measured, dtype=np.float64), n)
                s_d = features(target_m)
                controller.set_target(s_d)
        t0 = pc()
        if k > 0:
            keep = bool(cfg.frame_every) and k % cfg.frame_every == 0
            frame, seen = _grab(world, perceiver, cam, keep)
        t1 = pc()
        m = perceiver(seen, world) if k > 0 else m
        t2 = pc()
        s = features(m.centreline) if m.centreline is not None else None
        if s is not None and alpha < 1.0:
            s_filt = s_filt + alpha * (s - s_filt)
            s = s_filt.copy()
        t3 = pc()
        # errors at the instant of the frame (before this period's motion)
        seen_px = m.pixels
        rms = rms_distance(seen_px, target_c) if seen_px is not None else math.nan
        rms_true = rms_mm_true = math.nan
        q_now = world.q
        if has_truth:
            rms_true = rms_distance(resample(world.centreline_px(cam), n), target_c)
            if target_3d is not None:
                c3 = resample(world.centreline_3d(), n)
                rms_mm_true = 1000.0 * rms_distance(c3, resample(target_3d, n))
        c_seen = m.centreline
        rms_mm = (
            1000.0 * rms_distance(resample(c_seen, n), target_m)
            if c_seen is not None and c_seen.shape[1] == 3 and target_m.shape[1] == 3
            else math.nan
        )
        tc = pc()
        if s is not None:
            out = controller.step(s, u_applied=u_applied, q=q_now)
            u_cmd, v, e1 = out.u, out.v, out.e1
            fault, reason, est_reason, cond = out.fault, out.reason, out.estimator, out.cond
            last_valid_t = t
        else:
            u_cmd = v = np.zeros(u_min.size)
            e1 = np.full(controller.p, np.nan)
            fault, reason, est_reason, cond = False, f"hold: {m.status}", "", float("nan")
        t4 = pc()
        u = np.minimum(np.maximum(u_cmd, u_min), u_max)  # safety net, never loosened
        violation = float(max(0.0, np.max(u_cmd - u_max), np.max(u_min - u_cmd)))
        if not np.all(np.isfinite(u)):
            u = np.zeros(u_min.size)
        position_scaled = False
        if q_lim is not None:
            u_pos = limit_position(
                u,
                q_now,
                q_lim[0],
                q_lim[1],
                dt,
                cfg.position_margin,
                cfg.position_band,
                u_min,
                u_max,
            )
            # the controller planned inside the same box: only a rounding-level difference
            position_scaled = bool(np.any(np.abs(u_pos - u) > 1e-12))
            u = u_pos
        world.step(u, dt)
        u_applied = u
        t5 = pc()
        # "saturated": the designed command reaches a limit (within 0.1 %)
        saturated = bool(np.any(np.abs(v) >= (1.0 - 1e-3) * np.where(v >= 0, u_max, -u_min)))
        sigma1 = getattr(controller, "sigma1", np.full(controller.p, np.nan))
        sigma2 = getattr(est, "sigma2", np.full(controller.p, np.nan))
        eta1 = float(getattr(controller, "eta1", math.nan))
        eta2 = float(getattr(est, "eta2", math.nan))
        if monitor is not None and s is not None:
            monitor.record(sigma1, eta1, sigma2 if monitor.has2 else None, eta2)
        row: dict[str, Any] = {
            "t": t,
            "rms_px": rms,
            "rms_px_true": rms_true,
            "rms_mm": rms_mm,
            "rms_mm_true": rms_mm_true,
            "status": m.status,
            "valid": s is not None,
            "confidence": m.confidence,
            "fault": fault,
            "reason": reason,
            "estimator": est_reason,
            "cond": cond,
            "eta1": eta1,
            "eta2": eta2,
            "saturated": saturated,
            "violation": violation,
            "position_scaled": position_scaled,
            "ms_render": 1e3 * (t1 - t0),
            "ms_perceive": 1e3 * (t2 - t1),
            "ms_features": 1e3 * (t3 - t2),
            "ms_control": 1e3 * (t4 - tc),
            "ms_physics": 1e3 * (t5 - t4),
        }
        for name, vec in (
            ("s", s if s is not None else np.full(controller.p, np.nan)),
            ("s_d", s_d),
            ("e1", e1),
            ("sigma1", sigma1),
            ("sigma2", sigma2),
            ("v", v),
            ("u", u),
            ("u_min", u_min),
            ("u_max", u_max),
            ("q", q_now),
        ):
            row.update(_columns(name, np.asarray(vec, dtype=np.float64)))
        row["ms_log"] = 1e3 * (pc() - t5)
        rows.append(row)
        if cfg.frame_every and frame is not None and k % cfg.frame_every == 0:
            frames.append((t, frame, m.pixels))
        err = _judged(in_mm, rms_true, rms, rms_mm_true, rms_mm)
        # stall at a limit: a joint's design pushes into a reached position limit while the
        # error does not fall (an event; the controller has already left that joint out)
        pushing: list[int] = []
        if q_lim is not None and s is not None and not fault:
            _, _, h_lo, h_hi = position_box(
                q_now,
                q_lim[0],
                q_lim[1],
                -u_min,
                u_max,
                dt,
                cfg.position_margin,
                cfg.position_band,
            )
            h_v = np.where(v >= 0.0, h_hi, h_lo)
            pushing = [int(j) for j in np.flatnonzero((h_v < 0.1) & (v != 0.0))]
        rows[-1]["at_limit"] = len(pushing)
        rows[-1]["event"] = ""
        if pushing and math.isfinite(err):
            if push_since is None or err < 0.95 * push_err:
                push_since, push_err = t, err
            elif not stall_open and t - push_since >= cfg.stall_s and err > thr:
                stall_open = True
                rows[-1]["event"] = "stall_at_limit"
                events_log.append(
                    {"t": t, "event": "stall_at_limit", "joints": pushing, "rms_px": err}
                )
        else:
            push_since, stall_open = None, False
        # the guard starting to act after a second without it is one event (it then often
        # acts every few steps while J_hat keeps drifting back; those are n_floored)
        if est_reason == "floored":
            if t - floored_last > 1.0:
                rows[-1]["event"] = (rows[-1]["event"] + " cond_guard").strip()
                events_log.append({"t": t, "event": "cond_guard", "cond": cond, "rms_px": err})
            floored_last = t
        if progress is not None:
            progress(t + dt, rms_true if has_truth else rms)
        if err <= thr:
            converged_since = t if converged_since is None else converged_since
            if cfg.hold_s > 0 and t + dt - converged_since >= cfg.hold_s:
                stopped_by = "converged"
                break
        else:
            converged_since = None
        if t + dt - last_valid_t > cfg.watchdog_s:
            stopped_by = "watchdog"
            break
    wall = time.perf_counter() - wall0
    final_image = world.render(cam) if cfg.frame_every else None
    final_px = resample(world.centreline_px(cam), n) if has_truth else m.pixels
    log = pd.DataFrame(rows)
    lyap = monitor.check() if monitor is not None and len(monitor) > 1 else None
    summary = _summarise(log, cfg, dt, stopped_by, wall, lyap, in_mm)
    summary.update(
        {
            "controller": getattr(controller, "label", controller.name),
            "events": events_log,
            "stall_events": sum(e["event"] == "stall_at_limit" for e in events_log),
            "cond_guard_events": sum(e["event"] == "cond_guard" for e in events_log),
            "estimator_name": est.name,
            "features": getattr(features, "label", features.name),
            "p": controller.p,
            "q": controller.q,
            "explore_s": explore_s,
            "controller_stats": {
                k: int(getattr(controller, k))
                for k in ("n_faults", "n_solver_failures")
                if hasattr(controller, k)
            },
            "estimator_stats": {
                k: int(getattr(est, k))
                for k in ("n_updates", "n_deadzone", "n_rejected", "n_noise", "n_floored")
            },
            "feature_noise": [float(x) for x in est.feature_noise],
            "explore_wall_s": wall_explore,
            "perfect_perception": not needs_frame,
        }
    )
    return Episode(
        log=log,
        summary=summary,
        frames=frames,
        start_image=start_image,
        final_image=final_image,
        target_px=target_c,
        start_px=start_px,
        final_px=np.asarray(final_px),
        lyapunov=lyap,
    )


def _judged(in_mm: bool, px_true: float, px: float, mm_true: float, mm: float) -> float:
    """The error a run is judged by: mm for 3-D runs, px otherwise; ground truth first."""
    if in_mm:
        return mm_true if math.isfinite(mm_true) else mm
    return px_true if math.isfinite(px_true) else px


def _truth_or_seen(log: pd.DataFrame, truth: str, seen: str) -> pd.Series:
    return log[truth] if log[truth].notna().any() else log[seen]


def _describe_3d(summary: dict[str, Any], converge_px: float, converge_mm: float) -> str:
    """In words: what the run's final error means for the cable's shape in 3-D."""
    px, mm = summary["final_rms_px"], summary["final_rms_mm"]
    mm_txt = f"{mm:.1f} mm" if math.isfinite(mm) else "an unknown distance"
    if summary["success_metric"] == "mm":
        verdict = "matched" if summary["converged"] else "not matched"
        return (
            f"3-D run, judged in 3-D: the cable's whole centreline is {mm_txt} RMS from the "
            f"target shape ({verdict} at <= {converge_mm:g} mm held {summary['hold_s']:g} s); "
            f"{px:.2f} px in the image"
        )
    if not math.isfinite(mm):
        return (
            "2-D run: an image match fixes what one camera sees, not the shape along its "
            "viewing rays; no 3-D ground truth here to say how far the shape is"
        )
    if not summary["converged"]:
        return f"not matched in the image ({px:.2f} px > {converge_px:g} px); {mm_txt} in 3-D"
    if mm <= converge_mm:
        return f"matched in the image ({px:.2f} px) and in 3-D ({mm_txt} <= {converge_mm:g} mm)"
    return (
        f"matched in the image only: {px:.2f} px, but the cable's whole centreline is "
        f"{mm_txt} RMS from the target shape in 3-D. One camera's features pin the image, "
        "not the depth along its viewing rays; servo with --features points3d (depth) or "
        "--perception stereo (two cameras) for a 3-D match"
    )


def _summarise(
    log: pd.DataFrame,
    cfg: LoopConfig,
    dt: float,
    stopped_by: str,
    wall: float,
    lyap: Any,
    in_mm: bool = False,
) -> dict[str, Any]:
    px = _truth_or_seen(log, "rms_px_true", "rms_px")
    mm = _truth_or_seen(log, "rms_mm_true", "rms_mm")
    err, thr = (mm, cfg.converge_mm) if in_mm else (px, cfg.converge_px)
    converged, since = held(err.to_numpy(), thr, dt, cfg.hold_s)
    final_mm = float(mm.iloc[-1])
    ok = log["valid"]
    ctl_ms = log.loc[ok, "ms_control"]
    summary = {
        "converged": converged,
        "success_metric": "mm" if in_mm else "px",
        "converge_threshold": float(thr),
        "hold_s": float(cfg.hold_s),
        "final_rms_px": float(px.iloc[-1]),
        "initial_rms_px": float(px.iloc[0]),
        "final_rms_mm": final_mm,
        "initial_rms_mm": float(mm.iloc[0]),
        "within_mm": bool(held(mm.to_numpy(), cfg.converge_mm, dt, cfg.hold_s)[0]),
        "time_to_converge_s": float(since * dt) if since is not None else None,
        "max_limit_violation": float(log["violation"].max()),
        "saturated_fraction": float(log["saturated"].mean()),
        "steps": len(log),
        "sim_time_s": len(log) * dt,
        "wall_s": wall,
        "realtime_factor": len(log) * dt / wall if wall > 0 else math.inf,
        "stopped_by": stopped_by,
        "perception_failures": int((~ok).sum()),
        "position_scaled_fraction": float(log["position_scaled"].mean()),
        "controller_faults": int(log["fault"].sum()),
        "step_time_us_median": float(1e3 * ctl_ms.median()) if len(ctl_ms) else math.nan,
        "step_time_us_p99": float(1e3 * ctl_ms.quantile(0.99)) if len(ctl_ms) else math.nan,
        "ms_per_step_median": {
            k[3:]: float(log[k].median())
            for k in (
                "ms_render",
                "ms_perceive",
                "ms_features",
                "ms_control",
                "ms_physics",
                "ms_log",
            )
        },
        "lyapunov_bound_holds": None if lyap is None else bool(lyap.holds),
        "lyapunov_parts": None if lyap is None else lyap.parts,
        "lyapunov_rate": None if lyap is None else lyap.a,
        "lyapunov_d1_max": None if lyap is None else lyap.d1_max,
    }
    summary["in_3d"] = _describe_3d(summary, cfg.converge_px, cfg.converge_mm)
    return summary
