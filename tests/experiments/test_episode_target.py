"""The 2-D target is measured through the episode's own perception (ground truth scores)."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.episode import assemble as episode_mod
from shapeservo.experiments.config import RunConfig


class _Captured(Exception):
    pass


def _capture(monkeypatch, cfg: RunConfig) -> dict:
    seen: dict = {}

    def fake_run_episode(world, task, *args, **kw):
        seen.update(
            target_px=np.asarray(task.target_px),
            target_measured=task.target_measured,
            target_3d=task.target_3d,
            events=task.events,
            truth=task.truth,
        )
        raise _Captured

    monkeypatch.setattr(episode_mod, "run_episode", fake_run_episode)
    with pytest.raises(_Captured):
        episode_mod.run_configured(cfg)
    return seen


def test_image_target_is_perceived_not_ground_truth(monkeypatch) -> None:
    seen = _capture(monkeypatch, RunConfig(seed=1))
    measured, truth = seen["target_measured"], seen["target_px"]
    assert measured is not None and measured.shape == (32, 2)
    from shapeservo.polyline import resample

    d = np.hypot(*(measured - resample(truth, 32)).T)
    assert 0.2 < d.mean() < 8.0  # the perception's own bias, a few px
    assert np.hypot(*(measured[0] - truth[0])) < 15.0  # gripper end first


def test_perfect_perception_keeps_the_ground_truth_target(monkeypatch) -> None:
    cfg = RunConfig(seed=1).with_overrides(loop_perfect_perception=True)
    assert _capture(monkeypatch, cfg)["target_measured"] is None
