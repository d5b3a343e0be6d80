"""The initial Jacobian estimate: small exploratory moves of each joint, measured with the
arm still (the measurements' spread is the feature noise)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from shapeservo.estimation import explore_jacobian
from shapeservo.features import FeatureMap
from shapeservo.loop.capture import next_valid
from shapeservo.loop.config import LoopConfig
from shapeservo.perception.perceivers import Perceiver

__all__ = ["Exploration", "explore", "initial_jacobian"]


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
        controllers on the same target; see :mod:`shapeservo.episode.explore_cache`).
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
        samples = [features(next_valid(world, perceiver, cfg, dt)[1].centreline)]
        for _ in range(int(cfg.explore_frames) - 1):
            world.step(np.zeros(q), dt)
            samples.append(features(next_valid(world, perceiver, cfg, dt)[1].centreline))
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
