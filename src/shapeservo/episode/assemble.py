"""Run one configured episode (shared by ``shapeservo run`` and the benchmark).

Given a :class:`~shapeservo.experiments.config.RunConfig` this makes the episode's world
through the run's world factory, draws (or takes) a reachable target, and runs
:func:`shapeservo.loop.run_episode`, each in a piece of its own:

- :class:`~shapeservo.episode.scenes.EpisodeScenes`: the worlds of the episode
  under its disturbance scenario (where it servos, where the target is made, where the
  initial Jacobian is explored);
- :class:`~shapeservo.episode.sensing.Sensing`: the perceivers, and the target the
  controller servos to, measured through the episode's own perception (a twin world at the
  target configuration, observed; ground truth with perfect perception), so the
  perception's bias cancels; the ground truth scores the episode;
- :mod:`~shapeservo.episode.parts`: the features, the controller, the perceiver's disturbance;
- :mod:`~shapeservo.episode.failures`: a world that raises during the episode (the arm
  held, an :class:`~shapeservo.errors.EpisodeError` with the steps that ran), a user
  segmenter that raises (said once in the summary);
- here: the initial Jacobian of a changed scene, the camera-move event
  (at the scenario's time the camera moves and the target centreline is re-expressed in
  the new view; the controller is not told), and the exploration taken from the cache.

:func:`assembled` resolves the configuration once into the parts of the episode (world,
task, controller, perceiver, start: an :class:`Assembled`); :func:`run_configured` runs
them and adds the run's settings to the summary.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from shapeservo.episode import parts
from shapeservo.episode.explore_cache import ExploreCache, exploration_key
from shapeservo.episode.failures import KeptRows, SegmenterWatch, perception_said, world_errors
from shapeservo.episode.scenes import EpisodeScenes
from shapeservo.episode.sensing import Sensing
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import RunConfig
from shapeservo.features import FeatureMap
from shapeservo.features.reduce import reduce_to_range
from shapeservo.loop import (
    Episode,
    Exploration,
    Start,
    Task,
    explore,
    initial_jacobian,
    run_episode,
)
from shapeservo.loop.observer import StepObserver
from shapeservo.worlds import ground_truth_of

__all__ = ["Assembled", "assembled", "run_configured"]


def control_period(scenes: EpisodeScenes, world: Any) -> float:
    """The control period (s): the scene's ``dt``, else the world's ``dt`` attribute."""
    if scenes.episode is not None:
        return float(scenes.episode.dt)
    dt = getattr(world, "dt", None)
    if dt is None:
        raise ConfigError(
            f"{type(world).__name__} has no dt attribute: a world from a factory without a "
            "scene must tell its control period (s)"
        )
    return float(dt)


def draw_target(config: RunConfig, scenes: EpisodeScenes, world: Any) -> Any:
    """A reachable target drawn with ``config.seed`` (in the target scene, see
    :class:`EpisodeScenes`)."""
    from shapeservo.sim.targets import make_targets

    twin = world if scenes.target_is_episode else scenes.make("target")
    try:
        return make_targets(
            None,
            1,
            seed=config.seed,
            min_rms_px=config.target_min_rms_px,
            max_rms_px=config.target_max_rms_px,
            camera=config.loop.camera,
            world=twin,
        )[0]
    finally:
        if twin is not world:
            twin.close()


def nominal_jacobian(
    config: RunConfig,
    scenes: EpisodeScenes,
    sensing: Sensing,
    fmap: FeatureMap,
    limits: tuple[Any, Any],
    dt: float,
    reset_seed: int | None,
) -> tuple[FeatureMap, Any, float]:
    """``(features, J0, explore_s)``: the initial Jacobian explored outside the episode.

    A changed cable or a drifting clamp is explored in the undisturbed (nominal, still)
    scene, so the drift starts with the servoing; more features than joints are projected
    on the range of this Jacobian (:func:`~shapeservo.features.reduce.reduce_to_range`).
    Otherwise ``J0`` is ``None``: the episode explores (or takes the cached exploration).
    """
    sc, lo = config.disturbance, limits[0]
    if not (sc.cable_changed or any(sc.post_drift) or fmap.dim > lo.size):
        return fmap, None, 0.0
    nominal_world = scenes.make("explore")
    try:
        nominal_world.reset(seed=reset_seed)
        J0 = initial_jacobian(
            nominal_world, sensing.perceiver(nominal_world), fmap, *limits, config.loop, dt
        )
        explore_s = nominal_world.time
    finally:
        nominal_world.close()
    fmap, J0 = reduce_to_range(fmap, J0, lo.size)
    return fmap, J0, explore_s


def camera_move_events(
    config: RunConfig, sensing: Sensing, world: Any
) -> list[tuple[float, Callable[[Any], Any]]]:
    """The scenario's camera move as a loop event: move, then re-express the target."""
    from shapeservo.sim.camera import project

    sc = config.disturbance
    if sc.camera_move_time is None:
        return []
    need = ("move_camera", "camera_intrinsics", "camera_pose", "set_camera_pose")
    missing = [m for m in need if not hasattr(world, m)]
    if missing:
        raise ConfigError(f"a camera move needs a world with {missing}")
    cam = config.loop.camera
    target_3d = np.asarray(sensing.target.centreline_3d)

    def move(w: Any) -> Any:
        w.move_camera(cam, sc.camera_translation, sc.camera_rotation_deg)
        px, _ = project(target_3d, w.camera_intrinsics(cam), w.camera_pose(cam))
        seen = sensing.measure_target(w)
        return px if seen is None else (px, seen)

    return [(sc.camera_move_time, move)]


def cache_key(
    config: RunConfig, scenes: EpisodeScenes, ctl: Any, target: Any, reset_seed: int | None
) -> str:
    """The exploration cache key of this episode (see :mod:`.explore_cache`)."""
    return exploration_key(
        world=scenes.key(),
        loop=config.loop,
        features=config.features,
        feature_params=config.feature_params,
        u_min=ctl.u_min,
        u_max=ctl.u_max,
        target_px=target.centreline_px,
        reset_seed=reset_seed,
        disturbance=config.disturbance.to_dict(),
        perception={
            **config.perception.to_dict(),
            "sensing": config.sensing_kind,
            "depth_sensor": config.depth_sensor.to_dict(),
        },
    )


def cached_exploration(
    cache: ExploreCache,
    key: str,
    world: Any,
    perceiver: Any,
    fmap: FeatureMap,
    ctl: Any,
    config: RunConfig,
    dt: float,
) -> tuple[Exploration, Any, bool]:
    """``(exploration, perceiver, cached)``: explore once per key (locked across workers).

    On a hit the world is restored to the state the exploration left it in and
    ``perceiver`` (built fresh from the configuration) takes the state the exploration left
    its perceiver in (plain data, see :mod:`.explore_cache`); the episode is then
    bit-identical to one that explored. An entry the world refuses is explored again.
    """
    template = Exploration(np.zeros(0), np.zeros(0), perceiver=perceiver)
    with cache.locked(key):
        explored = cache.get(key, template)
        if explored is not None:
            try:
                world.restore(explored.world_state)
            except (ConfigError, KeyError, TypeError, ValueError) as exc:
                warnings.warn(
                    f"exploration cache in {cache.folder}: an entry the world refuses "
                    f"({exc}); exploring again",
                    RuntimeWarning,
                    stacklevel=2,
                )
            else:
                return explored, explored.perceiver, True
        explored = explore(world, perceiver, fmap, ctl.u_min, ctl.u_max, config.loop, dt)
        cache.put(key, explored, template)
    return explored, perceiver, False


@dataclass(frozen=True)
class Assembled:
    """The parts of one configured episode, ready for :func:`~shapeservo.loop.run_episode`.

    Attributes
    ----------
    world : World
        The episode's world (reset, or restored to where the cached exploration left it).
    task : Task
        Target (as drawn and as the episode's perception measures it), features, events
        (the scenario's camera move), ground truth.
    controller : JacobianController
        The configured controller with its estimator.
    perceiver : callable
        The episode's perceiver under the scenario's measurement disturbance.
    start : Start
        ``J0`` explored in the nominal scene, or the cached exploration.
    target : Target
        The target drawn (or given).
    dt : float
        Control period, s.
    explore_s : float
        Simulated seconds of an exploration outside the episode (0 when none).
    cached : bool
        Whether the exploration came from the cache.
    segmenter : SegmenterWatch or None
        The watch on a user segmenter (``None`` for a built-in one).
    """

    world: Any
    task: Task
    controller: Any
    perceiver: Any
    start: Start
    target: Any
    dt: float
    explore_s: float
    cached: bool
    segmenter: SegmenterWatch | None = None


@contextmanager
def assembled(
    config: RunConfig,
    target: Any = None,
    reset_seed: int | None = None,
    explore_cache: ExploreCache | None = None,
) -> Iterator[Assembled]:
    """The parts of the episode described by ``config`` (see :func:`run_configured` for the
    parameters); the episode's world is closed on leaving the ``with`` block."""
    scenes = EpisodeScenes.of(config)
    world = scenes.make("episode")
    try:
        with world_errors(config.world_factory, world):
            if target is None:
                target = draw_target(config, scenes, world)
            sensing = Sensing(config, scenes, target, parts.features(config).three_d)
            with perception_said(lambda: sensing.watch):
                a = _assemble(config, scenes, sensing, world, reset_seed, explore_cache)
        yield a
    finally:
        world.close()


def _assemble(
    config: RunConfig,
    scenes: EpisodeScenes,
    sensing: Sensing,
    world: Any,
    reset_seed: int | None,
    explore_cache: ExploreCache | None,
) -> Assembled:
    """:func:`assembled`'s parts around the episode's ``world``, for ``sensing.target``."""
    target = sensing.target
    fmap = parts.features(config)
    lo, hi = world.velocity_limits()
    dt = control_period(scenes, world)
    fmap, J0, explore_s = nominal_jacobian(config, scenes, sensing, fmap, (lo, hi), dt, reset_seed)
    ctl = parts.controller(config, fmap.dim, lo, hi, dt)
    events = camera_move_events(config, sensing, world)
    world.reset(seed=reset_seed)
    perceiver = parts.with_disturbance(sensing.perceiver(world), config)
    key = None
    if explore_cache is not None:
        key = cache_key(config, scenes, ctl, target, reset_seed)
    explored, cached = None, False
    restorable = hasattr(world, "snapshot") and hasattr(world, "restore")
    if key is not None and J0 is None and config.loop.explore and restorable:
        explored, perceiver, cached = cached_exploration(
            explore_cache, key, world, perceiver, fmap, ctl, config, dt
        )
    task = Task(
        target.centreline_px,
        fmap,
        target_measured=sensing.seen_target(world, explore_cache, key),
        target_3d=target.centreline_3d,
        events=events,
        truth=ground_truth_of(world),
    )
    start = Start(J0=J0, explored=explored)
    return Assembled(
        world, task, ctl, perceiver, start, target, dt, explore_s, cached, sensing.watch
    )


def run_configured(
    config: RunConfig,
    target: Any = None,
    progress: Callable[[float, float], None] | None = None,
    reset_seed: int | None = None,
    explore_cache: ExploreCache | None = None,
    observer: StepObserver | None = None,
) -> tuple[Episode, Any]:
    """Run the episode described by ``config``; return it and its target.

    Parameters
    ----------
    config : RunConfig
        World, loop, controller, estimator, features, disturbance scenario, seed.
    target : shapeservo.sim.targets.Target, optional
        Use this target instead of drawing one from ``config.seed``.
    progress : callable ``(t, rms_px)``, optional
        Per-step callback.
    reset_seed : int, optional
        Seed of the world's start perturbation (``world.reset_noise``); the same seed gives
        the same start.
    explore_cache : ExploreCache, optional
        Take the exploration from this cache when it holds it (the episode is then
        bit-identical to one that explored), else explore and store it there.
    observer : StepObserver, optional
        Told how the episode starts and what each step did (``run --record``'s
        :class:`~shapeservo.record.BagRecorder`).

    Raises
    ------
    EpisodeError
        When the world raises during the episode (see :mod:`.failures`): the arm is held,
        the error holds the log of the steps that ran.
    """
    kept = KeptRows(observer)
    with assembled(config, target, reset_seed, explore_cache) as a:
        with (
            perception_said(lambda: a.segmenter),
            world_errors(config.world_factory, a.world, a.task.truth, kept, a.dt),
        ):
            ep = run_episode(
                a.world,
                a.task,
                a.controller,
                a.perceiver,
                config.loop,
                start=a.start,
                progress=progress,
                observer=kept,
            )
    if a.segmenter is not None and a.segmenter.first is not None:
        ep.summary["perception_error"] = a.segmenter.first
        ep.summary["perception_error_frames"] = a.segmenter.failures
    sc = config.disturbance
    ep.summary["explore_cached"] = a.cached
    if a.explore_s:
        ep.summary["explore_s"] = a.explore_s
    ep.summary["perception"] = config.sensing_kind
    ep.summary["world"] = config.world_factory
    ep.summary["dt"] = a.dt
    ep.summary["target_seed"] = config.seed
    ep.summary["target_rms_px_from_start"] = float(a.target.meta.get("rms_px_from_start", np.nan))
    ep.summary["disturbance"] = sc.to_dict() if sc.active else None
    return ep, a.target
