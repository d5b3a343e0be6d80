"""Shared pieces of the UR adapter's tests: a quick ur-sim world and a short episode."""

from __future__ import annotations

from typing import Any

import numpy as np

from shapeservo.control import make_controller
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, PerfectPerception, Start, Task, run_episode
from shapeservo.sim.config import WorldConfig
from shapeservo.ur.sim import make_world

#: A quick scene: short settling.
SCENE = WorldConfig(settle_time=0.3)


def ur_sim(scene: WorldConfig = SCENE, **settings: Any) -> Any:
    """A ur-sim world (simulated clock unless ``clock="wall"``), short settles."""
    settings.setdefault("settle_s", 0.1)
    return make_world(scene, **settings)


class Scripted:
    """Perfect perception that runs ``action(world)`` before perceiving frame ``at``."""

    needs_frame = False

    def __init__(self, at: int, action: Any) -> None:
        self.inner, self.at, self.action, self.k = PerfectPerception(0, 32), at, action, 0

    def __call__(self, frame: Any, world: Any) -> Any:
        self.k += 1
        if self.k == self.at:
            out = self.action(world)
            if out is not None:
                return out
        return self.inner(frame, world)


def episode(world: Any, perceiver: Any, duration: float = 1.0, **loop: Any) -> Any:
    """A short SMC episode on ``world`` from a made-up J0 towards a made-up target."""
    fmap = make_features("bezier3")
    lo, hi = world.velocity_limits()
    ctl = make_controller(
        "smc", n_features=fmap.dim, n_joints=6, dt=world.dt, u_min=tuple(lo), u_max=tuple(hi)
    )
    rng = np.random.default_rng(0)
    J0 = rng.normal(0.0, 50.0, size=(fmap.dim, 6))
    target = world.centreline_px(0) + np.array([25.0, -15.0])
    cfg = LoopConfig(duration=duration, explore=False, frame_every=0, hold_s=0.5, **loop)
    task = Task(target_px=target, features=fmap, truth=world)
    return run_episode(world, task, ctl, perceiver, cfg, start=Start(J0=J0))


def stop_reasons(world: Any) -> list[str]:
    """What stopped the simulated arm, in order."""
    return [why for _, why in world.robot.stops]
