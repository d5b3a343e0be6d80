"""The worlds of one configured episode: where it servos, where its target is made, where
its initial Jacobian is explored.

A disturbance scenario (:mod:`shapeservo.experiments.scenario`) changes the scene in
different ways for each of these:

- another cable: the target is made on the episode's cable, the Jacobian is explored on
  the *nominal* cable;
- an occluder or a drifting clamp: present while servoing, absent when the target is made;
  the drift starts with the servoing (the exploration sees a still clamp);
- the arm's actuators (latency, acceleration limit, lag): in every world of the episode.

:class:`EpisodeScenes` holds the three scenes and makes a fresh world of each through the
run's world factory (:mod:`shapeservo.worlds`). A factory without a scene gets its own
table for all three (the run refuses scenarios that would edit it, see
:class:`~shapeservo.experiments.config.RunConfig`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal

from shapeservo.experiments.config import RunConfig
from shapeservo.sim.config import WorldConfig
from shapeservo.worlds import WORLDS, WorldFactory

__all__ = ["EpisodeScenes", "Role"]


def _source_digest(obj: Any) -> str:
    """SHA-256 of the source file of ``obj``'s module ("" when it has none)."""
    import hashlib
    import inspect

    try:
        path = inspect.getsourcefile(obj)
    except TypeError:
        path = None
    if not path:
        return ""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


#: Which world of the episode.
Role = Literal["episode", "target", "explore"]


@dataclass(frozen=True)
class EpisodeScenes:
    """The scene of each world of an episode (``None`` for a factory without scenes).

    Attributes
    ----------
    factory : WorldFactory
        Makes the worlds.
    params : mapping
        The factory's own settings (``world_params``).
    episode, target, explore : WorldConfig or None
        The servoing scene (with the scenario's occluder and drift), the scene the target
        is made in, the scene of the initial Jacobian's exploration.
    """

    factory: WorldFactory
    params: Mapping[str, Any]
    episode: WorldConfig | None
    target: WorldConfig | None
    explore: WorldConfig | None

    @classmethod
    def of(cls, config: RunConfig) -> EpisodeScenes:
        """The scenes of ``config``'s episode under its disturbance scenario."""
        from shapeservo.sim.disturbances import occluder_hiding, perturbed

        cls.check(config)
        factory, params = config.factory, config.world_params
        nominal = config.world
        if nominal is None:
            return cls(factory, params, None, None, None)
        sc = config.disturbance
        if sc.actuators:  # the arm's actuators act in every world of the episode
            nominal = replace(nominal, **sc.actuators)
        episode = (
            perturbed(nominal, sc.stiffness_scale, sc.length_scale) if sc.cable_changed else nominal
        )
        target = episode
        if sc.occlusion > 0:
            occ = occluder_hiding(episode, sc.occlusion, sc.occlusion_where, config.loop.camera)
            episode = replace(episode, occluders=(*episode.occluders, occ))
        if any(sc.post_drift):
            episode = replace(episode, post_drift=sc.post_drift)
        explore = episode
        if sc.cable_changed or any(sc.post_drift):
            explore = replace(nominal, occluders=episode.occluders)
        return cls(factory, params, episode, target, explore)

    @staticmethod
    def check(config: RunConfig) -> None:
        """Refuse, at once and without building a world, a scenario the run's world cannot
        take (e.g. an occluder in a world that cannot draw one): see
        :meth:`~shapeservo.worlds.WorldFactory.check`."""
        from shapeservo.sim.config import OccluderConfig

        nominal, sc = config.world, config.disturbance
        if nominal is None:
            return
        occluders = (*nominal.occluders, OccluderConfig()) if sc.occlusion > 0 else ()
        probe = replace(
            nominal,
            occluders=occluders or nominal.occluders,
            post_drift=sc.post_drift if any(sc.post_drift) else nominal.post_drift,
            **sc.actuators,
        )
        config.factory.check(probe)

    @property
    def target_is_episode(self) -> bool:
        """Whether the target can be made in the episode's own world."""
        return self.target == self.episode

    def make(self, role: Role = "episode") -> Any:
        """A new world of ``role``'s scene (the caller closes it)."""
        return self.factory(getattr(self, role), self.params)

    def key(self) -> dict[str, Any]:
        """What identifies the episode's world in a cache key (JSON-able): its scene, the
        factory's settings and name, and for a factory from outside this package the
        SHA-256 of its module's source (the package's own is in every key already)."""
        scene = {} if self.episode is None else self.episode.to_dict()
        out = {**scene, **dict(self.params), "factory": self.factory.spec}
        if self.factory.spec not in WORLDS:
            out["factory_source"] = _source_digest(self.factory.make)
        return out
