"""Replay a recorded episode (``shapeservo run --record``) offline: the recorded frames
go through the same perception and the same controller again, and the commands are
compared with the recorded ones (for debugging a lab run at a desk).

The bag holds what the replay needs: every frame, the joint positions at it, the run's
configuration, the initial Jacobian and feature noise the controller started from, the
target and the limits. Replayed here: 2-D image perception (``sensing = image``) without
a measurement disturbance or a camera move (their random draws and world events are not
in the bag).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.episode import parts
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import RunConfig
from shapeservo.loop import Episode, Start, Task, run_episode
from shapeservo.record import ReplayWorld

__all__ = ["Replay", "replay"]


@dataclass(frozen=True)
class Replay:
    """A replayed episode beside its recording.

    Attributes
    ----------
    episode : Episode
        The replayed episode (its log has the replayed ``v_j``, ``u_j``).
    recorded_v, recorded_u : ndarray (K, n)
        The recorded commanded and applied joint velocities, rad/s, over the ``K`` steps
        both have.
    replayed_v, replayed_u : ndarray (K, n)
        The same from the replay.
    dt : float
        The control period, s.
    """

    episode: Episode
    recorded_v: NDArray[np.float64]
    recorded_u: NDArray[np.float64]
    replayed_v: NDArray[np.float64]
    replayed_u: NDArray[np.float64]
    dt: float

    @property
    def max_abs_diff(self) -> float:
        """The largest difference between a replayed and a recorded applied velocity,
        rad/s (over the steps both have)."""
        if not len(self.replayed_u):
            return float("nan")
        return float(np.max(np.abs(self.replayed_u - self.recorded_u)))

    @property
    def steps(self) -> int:
        """Steps compared."""
        return len(self.replayed_u)


def _as_recorded(config: dict[str, Any]) -> dict[str, Any]:
    """The recorded configuration as the code of its run read it: a bag recorded before
    ``loop.executed`` existed (issue 22) told the controller the command it sent, and its
    ``smc`` was the law now named ``smc-vector``."""
    loop = config.get("loop")
    if not isinstance(loop, dict) or "executed" in loop:
        return config
    old = {**config, "loop": {**loop, "executed": "command"}}
    if config.get("controller", "smc") == "smc":
        old["controller"] = "smc-vector"
    return old


def replay(path: str | Path) -> Replay:
    """Replay the recorded episode ``path`` through its perception and controller.

    Raises
    ------
    ConfigError
        The bag is not a recorded episode, or records what cannot be replayed (see the
        module doc).
    """
    world = ReplayWorld(path)
    try:
        info = world.info
        if "config" not in info:
            raise ConfigError(f"{str(path)!r} does not hold the run configuration")
        config = RunConfig.from_dict(_as_recorded(info["config"]))
        why = _not_replayable(config)
        if why:
            raise ConfigError(f"{str(path)!r} cannot be replayed: {why}")
        fmap = parts.features(config)
        lo, hi = world.velocity_limits()
        J0 = np.array(info["J0"], dtype=np.float64)
        if J0.shape != (fmap.dim, lo.size):
            raise ConfigError(
                f"the recorded J0 is {J0.shape}, the configured features and arm give "
                f"{(fmap.dim, lo.size)} (features reduced to the Jacobian's range are not "
                "replayed)"
            )
        ctl = parts.controller(config, fmap.dim, lo, hi, world.dt)
        target_px = np.array(info["target_px"], dtype=np.float64)
        measured = info["target_measured"]
        measured = None if measured is None else np.array(measured, dtype=np.float64)
        task = Task(target_px, fmap, target_measured=measured)
        perceiver = parts.image_perceiver(config, target_px[0])
        start = Start(J0=J0, feature_noise=np.array(info["feature_noise"], dtype=np.float64))
        ep = run_episode(world, task, ctl, perceiver, config.loop, start=start)
        rec = [s for s in world.recorded if s.u is not None and s.v is not None]
        k = min(len(rec), len(ep.log))
        q = lo.size
        cols = lambda p: [f"{p}_{j}" for j in range(q)]  # noqa: E731
        return Replay(
            episode=ep,
            recorded_v=np.array([s.v for s in rec[:k]]).reshape(k, q),
            recorded_u=np.array([s.u for s in rec[:k]]).reshape(k, q),
            replayed_v=ep.log[cols("v")].to_numpy(float)[:k],
            replayed_u=ep.log[cols("u")].to_numpy(float)[:k],
            dt=world.dt,
        )
    finally:
        world.close()


def _not_replayable(config: RunConfig) -> str | None:
    """Why a recorded run cannot be replayed here (``None``: it can)."""
    if config.sensing_kind != "image":
        return f"sensing is {config.sensing_kind!r} (only image perception is replayed)"
    if config.loop.perfect_perception:
        return "it used the simulator's ground truth (perfect perception), not the images"
    sc = config.disturbance
    if sc.measurement.active:
        return "a measurement disturbance (its random draws are not recorded)"
    if sc.camera_move_time is not None:
        return "a camera move (the moved target is not replayed)"
    return None
