"""Build and run one configured episode (shared by ``shapeservo run`` and the benchmark).

Given a :class:`~shapeservo.experiments.config.RunConfig` this draws (or takes) a reachable
target, applies the disturbance scenario and runs :func:`shapeservo.loop.run_episode`:

- a different cable: the target is made on the episode's cable; the initial Jacobian is
  explored on the *nominal* cable;
- a drifting clamp: the initial Jacobian is explored on the still scene and the drift starts
  with the servoing;
- an occluder or a drifting clamp: present while servoing, absent when the target is made;
- the target the controller servos to is measured through the episode's own perception
  (a twin world at the target configuration, observed; ground truth with perfect
  perception), so the perception's bias cancels; the ground truth scores the episode;
- a camera move: at the scenario's time the camera moves and the target centreline is
  re-expressed in the new view (the same 3-D target shape, observed again); the
  controller is not told about the move.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from shapeservo.control import make_controller
from shapeservo.disturbances import DisturbedPerception
from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.experiments.config import RunConfig
from shapeservo.experiments.explore_cache import ExploreCache, exploration_key
from shapeservo.features import make_features
from shapeservo.features.reduce import reduce_to_range
from shapeservo.features.two_view import TwoViewFeatures
from shapeservo.geometry import world_to_camera
from shapeservo.loop import (
    DepthPerception,
    Episode,
    ImagePerception,
    PerfectPerception,
    PerfectPerception3D,
    explore,
    initial_jacobian,
    run_episode,
)
from shapeservo.sim.depth_sensor import DepthSensor
from shapeservo.stereo import PerfectStereoPerception, StereoPerception

__all__ = ["run_configured"]


def _other_camera(world: Any, cam: int | str) -> int:
    """The index of the first camera of ``world`` (a WorldConfig) other than ``cam``."""
    names = [c.name for c in world.cameras]
    first = cam if isinstance(cam, int) else names.index(cam)
    others = [i for i in range(len(names)) if i != first]
    if not others:
        raise ShapeServoError("two-view perception needs a world with two cameras")
    return others[0]


def run_configured(
    config: RunConfig,
    target: Any = None,
    progress: Callable[[float, float], None] | None = None,
    reset_seed: int | None = None,
    explore_cache: ExploreCache | None = None,
) -> tuple[Episode, Any]:
    """Run the episode described by ``config``; return it and its target.

    Parameters
    ----------
    config : RunConfig
        Scene, loop, controller, estimator, features, disturbance scenario, seed.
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
    """
    from shapeservo.sim import CableWorld
    from shapeservo.sim.camera import project
    from shapeservo.sim.disturbances import occluder_hiding, perturbed
    from shapeservo.sim.targets import make_targets

    sc = config.disturbance
    nominal = config.world
    episode_cfg = (
        perturbed(nominal, sc.stiffness_scale, sc.length_scale) if sc.cable_changed else nominal
    )
    target_cfg = episode_cfg
    if sc.occlusion > 0:
        occ = occluder_hiding(episode_cfg, sc.occlusion, sc.occlusion_where, config.loop.camera)
        episode_cfg = replace(episode_cfg, occluders=(*episode_cfg.occluders, occ))
    if any(sc.post_drift):
        episode_cfg = replace(episode_cfg, post_drift=sc.post_drift)

    world = CableWorld(episode_cfg)
    try:
        if target is None:
            twin = world if target_cfg == episode_cfg else CableWorld(target_cfg)
            try:
                target = make_targets(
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
        fmap = make_features(config.features, **dict(config.feature_params))
        kind = config.sensing_kind
        cam = config.loop.camera
        cams = (cam, _other_camera(episode_cfg, cam)) if kind == "stereo" else (cam,)
        if kind == "stereo":  # each view's 2-D features; for points3d fourier1 (docs)
            fmap = TwoViewFeatures(make_features("fourier1") if fmap.three_d else fmap)
        if kind == "depth" and sc.measurement.noise_px > 0:
            raise ConfigError(
                f"noise_px = {sc.measurement.noise_px} is image noise in px and would be added "
                "to 3-D points in m; depth noise is the [depth_sensor] model's noise_at_1m"
            )
        lo, hi = world.velocity_limits()
        n = config.loop.n_points
        three_d = fmap.three_d
        perfect = config.loop.perfect_perception

        def perceiver_for(role: int = 0) -> Any:
            """A fresh perceiver; ``role`` seeds the depth sensor (0 episode, 1 target)."""
            hint = np.asarray(target.centreline_px)[0]
            if kind == "stereo":
                if perfect:
                    return PerfectStereoPerception(cams, n)
                px_b, _ = project(
                    np.asarray(target.centreline_3d),
                    world.camera_intrinsics(cams[1]),
                    world.camera_pose(cams[1]),
                )
                return StereoPerception(n, cams, (hint, px_b[0]))
            if kind == "depth":
                if perfect:
                    return PerfectPerception3D(cam, n)
                sensor = DepthSensor(
                    config.depth_sensor, seed=[config.depth_sensor.seed, sc.seed, role]
                )
                return DepthPerception(
                    n,
                    start_hint=hint,
                    camera=cam,
                    radius=episode_cfg.cable.radius,
                    sensor=sensor,
                    perception=config.perception,
                )
            if perfect:
                return PerfectPerception(cam, n)
            return ImagePerception(n, start_hint=hint, perception=config.perception)

        def measured_target(w: Any) -> np.ndarray | None:
            """The target as the episode's own perception sees it, or None (ground truth).

            Perception measures the cable with small biases (the depth camera sees its near
            surface; the image centreline is shorter where the post hides the cable's end),
            so the target is measured the same way, as a user records a target with the
            sensor: a twin world is driven to the target configuration and observed
            (averaging ``loop.explore_frames`` frames of a noisy depth sensor): camera frame,
            m, for depth; both image centrelines, px, for two views; px in 2-D. Ground truth
            stays for scoring only.
            """
            if perfect and kind in ("depth", "image"):
                return (
                    world_to_camera(target.centreline_3d, w.camera_pose(cam)) if three_d else None
                )
            with CableWorld(target_cfg) as twin:
                twin.reset()
                for c in cams:
                    twin.set_camera_pose(c, w.camera_pose(c))
                twin.set_joint_positions(np.asarray(target.q))
                per = perceiver_for(role=1)
                k = config.loop.explore_frames if kind == "depth" and not perfect else 1
                seen = []
                for _ in range(k):
                    frame = twin.render(cam) if getattr(per, "needs_frame", True) else None
                    m = per(frame, twin)
                    if m.centreline is None:
                        raise ShapeServoError(f"perception could not see the target: {m.status}")
                    seen.append(m.centreline)
                    twin.step(np.zeros(lo.size))
            return np.mean(seen, axis=0)

        def seen_target(w: Any, key: str | None) -> np.ndarray | None:
            """:func:`measured_target` at the start, from ``explore_cache`` when it has it
            (the same scene, target, perception and seeds give the same measurement)."""
            if key is None:
                return measured_target(w)
            with explore_cache.locked(key + "-target"):
                hit = explore_cache.get(key + "-target")
                if hit is None:
                    hit = {"target": measured_target(w)}
                    explore_cache.put(key + "-target", hit)
            return hit["target"]

        J0 = None
        explore_s = 0.0
        if sc.cable_changed or any(sc.post_drift) or fmap.dim > lo.size:
            # the initial Jacobian comes from the undisturbed (nominal, still) scene, so the
            # drift starts with the servoing; more features than joints are projected on
            # the range of this Jacobian (shapeservo.features.reduce)
            explore_cfg = replace(nominal, occluders=episode_cfg.occluders)
            if not (sc.cable_changed or any(sc.post_drift)):
                explore_cfg = episode_cfg
            with CableWorld(explore_cfg) as nominal_world:
                nominal_world.reset(seed=reset_seed)
                J0 = initial_jacobian(
                    nominal_world,
                    perceiver_for(),
                    fmap,
                    lo,
                    hi,
                    config.loop,
                    episode_cfg.dt,
                )
                explore_s = nominal_world.time
            fmap, J0 = reduce_to_range(fmap, J0, lo.size)
        ctl = make_controller(
            config.controller,
            n_features=fmap.dim,
            n_joints=lo.size,
            dt=episode_cfg.dt,
            u_min=tuple(lo),
            u_max=tuple(hi),
            estimator=config.estimator_name,
            controller_params=config.resolved_controller_params,
            estimator_params=config.resolved_estimator_params,
            preset=config.preset,
        )
        events = []
        if sc.camera_move_time is not None:
            target_3d = np.asarray(target.centreline_3d)

            def move(w: Any) -> Any:
                w.move_camera(cam, sc.camera_translation, sc.camera_rotation_deg)
                px, _ = project(target_3d, w.camera_intrinsics(cam), w.camera_pose(cam))
                seen = measured_target(w)
                return px if seen is None else (px, seen)

            events.append((sc.camera_move_time, move))
        world.reset(seed=reset_seed)
        perceiver = perceiver_for()
        if sc.measurement.active:
            perceiver = DisturbedPerception(perceiver, sc.measurement)
        explored, cached, key = None, False, None
        if explore_cache is not None:
            key = exploration_key(
                world=episode_cfg.to_dict(),
                loop=config.loop,
                features=config.features,
                feature_params=config.feature_params,
                u_min=ctl.u_min,
                u_max=ctl.u_max,
                target_px=target.centreline_px,
                reset_seed=reset_seed,
                disturbance=sc.to_dict(),
                perception={
                    **config.perception.to_dict(),
                    "sensing": kind,
                    "depth_sensor": config.depth_sensor.to_dict(),
                },
            )
        if key is not None and J0 is None and config.loop.explore:
            with explore_cache.locked(key):
                explored = explore_cache.get(key)
                if explored is None:
                    explored = explore(
                        world, perceiver, fmap, ctl.u_min, ctl.u_max, config.loop, episode_cfg.dt
                    )
                    explore_cache.put(key, explored)
                else:
                    world.restore(explored.world_state)
                    perceiver, cached = explored.perceiver, True
        ep = run_episode(
            world,
            target.centreline_px,
            ctl,
            fmap,
            config.loop,
            perceiver,
            truth=world,
            target_3d=target.centreline_3d,
            J0=J0,
            progress=progress,
            events=events,
            target_measured=seen_target(world, key),
            explored=explored,
        )
        ep.summary["explore_cached"] = cached
    finally:
        world.close()
    if explore_s:
        ep.summary["explore_s"] = explore_s
    ep.summary["perception"] = kind
    ep.summary["target_seed"] = config.seed
    ep.summary["target_rms_px_from_start"] = float(target.meta.get("rms_px_from_start", np.nan))
    ep.summary["disturbance"] = sc.to_dict() if sc.active else None
    return ep, target
