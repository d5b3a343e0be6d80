"""The parts of one configured episode, each built from the run configuration by one function.

``shapeservo run`` and the benchmark's episodes
(:func:`~shapeservo.episode.assemble.run_configured`), the kernel warm-up before them
(:mod:`shapeservo.episode.warmup`) and the benchmark's controller timing
(:mod:`shapeservo.bench.timing`) all build through these, so the controller they compile,
time and run is the same one:

- :func:`features`: the feature map (each view's 2-D features for two views);
- :func:`controller`: the named controller with its estimator, parameters and preset;
- :func:`image_perceiver`: the colour-image perceiver with the ``[perception]`` settings and
  the loop's number of points (the one place its defaults are chosen);
- :func:`with_disturbance`: a perceiver under the scenario's measurement disturbance.

The world and its scenes are :class:`~shapeservo.episode.scenes.EpisodeScenes`, the other
perceivers and the measured target :class:`~shapeservo.episode.sensing.Sensing`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from shapeservo.experiments.config import RunConfig
from shapeservo.features import FeatureMap, make_features
from shapeservo.features.two_view import TwoViewFeatures
from shapeservo.loop import ImagePerception
from shapeservo.perception.disturbed import DisturbedPerception

__all__ = ["controller", "features", "image_perceiver", "with_disturbance"]


def features(config: RunConfig) -> FeatureMap:
    """The feature map; for two views each view's 2-D features (``fourier1`` for points3d)."""
    fmap = make_features(config.features, **dict(config.feature_params))
    if config.sensing_kind == "stereo":
        fmap = TwoViewFeatures(make_features("fourier1") if fmap.three_d else fmap)
    return fmap


def controller(
    config: RunConfig, n_features: int, u_min: ArrayLike, u_max: ArrayLike, dt: float
) -> Any:
    """The configured controller with its estimator for ``n_features`` features and the
    arm's limits ``u_min``, ``u_max`` (rad/s, one per joint) at control period ``dt`` (s)."""
    return config.build_controller(n_features, np.ravel(u_min), np.ravel(u_max), dt)


def image_perceiver(
    config: RunConfig, start_hint: ArrayLike, segmenter: Any = None
) -> ImagePerception:
    """The loop's colour-image perceiver: ``config.loop.n_points`` points, the
    ``[perception]`` settings, the tracker oriented by ``start_hint`` (px, the gripper end);
    ``segmenter`` replaces the configured one (the episode's watch on a user segmenter)."""
    return ImagePerception(
        config.loop.n_points,
        start_hint=np.asarray(start_hint),
        perception=config.perception,
        segmenter=segmenter,
    )


def with_disturbance(perceiver: Any, config: RunConfig) -> Any:
    """``perceiver`` under the scenario's measurement disturbance (itself when there is none)."""
    m = config.disturbance.measurement
    return DisturbedPerception(perceiver, m) if m.active else perceiver
