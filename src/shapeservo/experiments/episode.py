"""Run one configured episode (shared by ``shapeservo run`` and the benchmark).

Given a :class:`~shapeservo.experiments.config.RunConfig` this makes the episode's world
through the run's world factory, draws (or takes) a reachable target, and runs
:func:`shapeservo.loop.run_episode`, each in a piece of its own:

- :class:`~shapeservo.experiments.episode_scenes.EpisodeScenes`: the worlds of the episode
  under its disturbance scenario (where it servos, where the target is made, where the
  initial Jacobian is explored);
- :class:`~shapeservo.experiments.sensing.Sensing`: the perceivers, and the target the
  controller servos to, measured through the episode's own perception (a twin world at the
  target configuration, observed; ground truth with perfect perception), so the
  perception's bias cancels; the ground truth scores the episode;
- here: the initial Jacobian of a changed scene, the controller, the camera-move event
  (at the scenario's time the camera moves and the target centreline is re-expressed in
  the new view; the controller is not told), and the exploration taken from the cache.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from shapeservo.control import make_controller
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import RunConfig
from shapeservo.experiments.episode_scenes import EpisodeScenes
from shapeservo.experiments.explore_cache import ExploreCache, exploration_key
from shapeservo.experiments.sensing import Sensing
from shapeservo.features import FeatureMap, make_features
from shapeservo.features.reduce import reduce_to_range
from shapeservo.features.two_view import TwoViewFeatures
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
from shapeservo.perception.disturbed import DisturbedPerception
from shapeservo.worlds import ground_truth_of

__all__ = ["run_configured"]


def _make_controller(config: RunConfig, n_features: int, lo: Any, hi: Any, dt: float) -> Any:
    """The configured controller with its estimator for ``n_features`` and the arm's limits."""
    return make_controller(
        config.controller,
        n_features=n_features,
        n_joints=lo.size,
        dt=dt,
        u_min=tuple(lo),
        u_max=tuple(hi),
        estimator=config.estimator_name,
        controller_params=config.resolved_controller_params,
        estimator_params=config.resolved_estimator_params,
        preset=config.preset,
    )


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


def episode_features(config: RunConfig) -> FeatureMap:
    """The feature map; for two views each view's 2-D features (``fourier1`` for points3d)."""
    fmap = make_features(config.features, **dict(config.feature_params))
    if config.sensing_kind == "stereo":
        fmap = TwoViewFeatures(make_features("fourier1") if fmap.three_d else fmap)
    if config.sensing_kind == "depth" and config.disturbance.measurement.noise_px > 0:
        raise ConfigError(
            f"noise_px = {config.disturbance.measurement.noise_px} is image noise in px and "
            "would be added to 3-D points in m; depth noise is the [depth_sensor] model's "
            "noise_at_1m"
        )
    return fmap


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

    On a hit the world is restored to the state the exploration left it in and the
    exploration's perceiver (with its tracker state) replaces ``perceiver``; the episode
    is then bit-identical to one that explored.
    """
    with cache.locked(key):
        explored = cache.get(key)
        if explored is None:
            explored = explore(world, perceiver, fmap, ctl.u_min, ctl.u_max, config.loop, dt)
            cache.put(key, explored)
            return explored, perceiver, False
    world.restore(explored.world_state)
    return explored, explored.perceiver, True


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
    """
    sc = config.disturbance
    scenes = EpisodeScenes.of(config)
    world = scenes.make("episode")
    try:
        if target is None:
            target = draw_target(config, scenes, world)
        fmap = episode_features(config)
        sensing = Sensing(config, scenes, target, fmap.three_d)
        lo, hi = world.velocity_limits()
        dt = control_period(scenes, world)
        fmap, J0, explore_s = nominal_jacobian(
            config, scenes, sensing, fmap, (lo, hi), dt, reset_seed
        )
        ctl = _make_controller(config, fmap.dim, lo, hi, dt)
        events = camera_move_events(config, sensing, world)
        world.reset(seed=reset_seed)
        perceiver = sensing.perceiver(world)
        if sc.measurement.active:
            perceiver = DisturbedPerception(perceiver, sc.measurement)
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
        ep = run_episode(
            world,
            task,
            ctl,
            perceiver,
            config.loop,
            start=Start(J0=J0, explored=explored),
            progress=progress,
            observer=observer,
        )
        ep.summary["explore_cached"] = cached
    finally:
        world.close()
    if explore_s:
        ep.summary["explore_s"] = explore_s
    ep.summary["perception"] = config.sensing_kind
    ep.summary["world"] = config.world_factory
    ep.summary["dt"] = dt
    ep.summary["target_seed"] = config.seed
    ep.summary["target_rms_px_from_start"] = float(target.meta.get("rms_px_from_start", np.nan))
    ep.summary["disturbance"] = sc.to_dict() if sc.active else None
    return ep, target
