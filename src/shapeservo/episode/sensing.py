"""How a configured episode sees the cable: its perceivers and its measured target.

:class:`Sensing` builds a fresh perceiver of the run's kind (one colour camera, a depth
camera, two colour cameras; the simulator's ground truth of the same kind with perfect
perception) and measures the target through it: perception measures the cable with small
biases (the depth camera sees its near surface; the image centreline is shorter where the
post hides the cable's end), so the target is measured the same way, as a user records a
target with the sensor: a twin world is driven to the target configuration and observed.
Ground truth stays for scoring only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shapeservo.episode import parts
from shapeservo.episode.explore_cache import ExploreCache
from shapeservo.episode.failures import SegmenterWatch
from shapeservo.episode.scenes import EpisodeScenes
from shapeservo.errors import ShapeServoError
from shapeservo.experiments.config import RunConfig
from shapeservo.frames import world_to_camera
from shapeservo.loop import (
    DepthPerception,
    PerfectPerception,
    PerfectPerception3D,
)
from shapeservo.perception.stereo import PerfectStereoPerception, StereoPerception
from shapeservo.sim.depth_sensor import DepthSensor

__all__ = ["Sensing", "episode_cameras"]


def episode_cameras(config: RunConfig) -> tuple[int | str, ...]:
    """The cameras the episode looks through: the loop's, and a second one for stereo."""
    cam = config.loop.camera
    if config.sensing_kind != "stereo":
        return (cam,)
    assert config.world is not None  # stereo needs a scene (RunConfig checks)
    names = [c.name for c in config.world.cameras]
    first = cam if isinstance(cam, int) else names.index(cam)
    others = [i for i in range(len(names)) if i != first]
    if not others:
        raise ShapeServoError("two-view perception needs a world with two cameras")
    return (cam, others[0])


class Sensing:
    """Perceivers and target measurements of one configured episode.

    Parameters
    ----------
    config : RunConfig
        Sensing kind, perception, depth sensor, loop settings.
    scenes : EpisodeScenes
        Makes the twin world the target is measured in.
    target : Target
        The episode's target (its first pixel orients the tracker).
    three_d : bool
        Whether the features are 3-D (the target is then measured in m, camera frame).
    """

    def __init__(
        self, config: RunConfig, scenes: EpisodeScenes, target: Any, three_d: bool
    ) -> None:
        self.config = config
        self.scenes = scenes
        self.target = target
        self.three_d = three_d
        self.kind = config.sensing_kind
        self.cameras = episode_cameras(config)
        self.perfect = config.loop.perfect_perception
        #: The watch on a user segmenter, shared by the perceivers made here (made with the
        #: first that segments; ``None`` until then and for a built-in segmenter).
        self.watch: SegmenterWatch | None = None

    def _segmenter(self) -> SegmenterWatch | None:
        if self.watch is None:
            self.watch = SegmenterWatch.of(self.config.perception)
        return self.watch

    def perceiver(self, world: Any, role: int = 0) -> Any:
        """A fresh perceiver; ``role`` seeds the depth sensor (0 episode, 1 target).

        ``world`` gives the second camera's view for stereo (its first target pixel).
        """
        from shapeservo.sim.camera import project

        cfg, n, cam = self.config, self.config.loop.n_points, self.cameras[0]
        hint = np.asarray(self.target.centreline_px)[0]
        if self.kind == "stereo":
            if self.perfect:
                return PerfectStereoPerception(self.cameras, n)
            px_b, _ = project(
                np.asarray(self.target.centreline_3d),
                world.camera_intrinsics(self.cameras[1]),
                world.camera_pose(self.cameras[1]),
            )
            return StereoPerception(n, self.cameras, (hint, px_b[0]))
        if self.kind == "depth":
            if self.perfect:
                return PerfectPerception3D(cam, n)
            sensor = DepthSensor(
                cfg.depth_sensor, seed=[cfg.depth_sensor.seed, cfg.disturbance.seed, role]
            )
            scene = self.scenes.episode
            return DepthPerception(
                n,
                start_hint=hint,
                camera=cam,
                radius=_cable_radius(scene, world),
                sensor=sensor,
                perception=cfg.perception,
                segmenter=self._segmenter(),
            )
        if self.perfect:
            return PerfectPerception(cam, n)
        return parts.image_perceiver(cfg, hint, segmenter=self._segmenter())

    def measure_target(self, world: Any) -> np.ndarray | None:
        """The target as the episode's own perception sees it from ``world``'s cameras.

        ``None`` with perfect 2-D perception (the controller uses the pixels of the target
        itself). Camera frame, m, for depth (averaging ``loop.explore_frames`` frames of a
        noisy depth sensor); both image centrelines, px, for two views; px in 2-D.
        """
        cam = self.cameras[0]
        if self.perfect and self.kind in ("depth", "image"):
            if not self.three_d:
                return None
            return world_to_camera(self.target.centreline_3d, world.camera_pose(cam))
        twin = self.scenes.make("target")
        try:
            twin.reset()
            if hasattr(twin, "set_camera_pose"):
                for c in self.cameras:
                    twin.set_camera_pose(c, world.camera_pose(c))
            twin.set_joint_positions(np.asarray(self.target.q))
            per = self.perceiver(world, role=1)
            k = self.config.loop.explore_frames if self.kind == "depth" and not self.perfect else 1
            n_joints = np.asarray(twin.q).size
            seen = []
            for _ in range(k):
                frame = twin.render(cam) if getattr(per, "needs_frame", True) else None
                m = per(frame, twin)
                if m.centreline is None:
                    raise ShapeServoError(f"perception could not see the target: {m.status}")
                seen.append(m.centreline)
                twin.step(np.zeros(n_joints))
        finally:
            twin.close()
        return np.mean(seen, axis=0)

    def seen_target(
        self, world: Any, cache: ExploreCache | None, key: str | None
    ) -> np.ndarray | None:
        """:meth:`measure_target` at the start, from ``cache`` when it has it (the same
        scene, target, perception and seeds give the same measurement)."""
        if cache is None or key is None:
            return self.measure_target(world)
        with cache.locked(key + "-target"):
            hit = cache.get(key + "-target")
            if hit is None:
                hit = {"target": self.measure_target(world)}
                cache.put(key + "-target", hit)
        return hit["target"]


def _cable_radius(scene: Any, world: Any) -> float:
    """The cable's radius (m): from the scene, else the world's ``cable_radius``."""
    if scene is not None:
        return float(scene.cable.radius)
    radius = getattr(world, "cable_radius", None)
    if radius is None:
        raise ShapeServoError(
            f"depth perception needs the cable's radius; {type(world).__name__} has no "
            "cable_radius attribute (m)"
        )
    return float(radius)
