"""The exploration cache: a cached start is bit-identical, and any change of scene misses."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shapeservo.episode.assemble import run_configured
from shapeservo.episode.explore_cache import ExploreCache, exploration_key
from shapeservo.experiments.config import RunConfig
from shapeservo.experiments.scenario import Scenario
from shapeservo.loop import LoopConfig
from shapeservo.sim import WorldConfig


def _cfg(**loop: float) -> RunConfig:
    cfg = RunConfig(disturbance=Scenario(noise_px=1.0, seed=3))
    return replace(cfg, loop=replace(cfg.loop, duration=1.0, frame_every=0, **loop))


def _values(ep):  # the log without the wall-clock columns
    return ep.log[[c for c in ep.log.columns if not c.startswith("ms_")]]


def test_cached_exploration_gives_the_same_episode(tmp_path) -> None:
    cfg = _cfg()
    cache = ExploreCache(tmp_path)
    first, _ = run_configured(cfg, explore_cache=cache)
    again, _ = run_configured(cfg, explore_cache=cache)
    other_process = ExploreCache(tmp_path)  # reads the file, not the memory
    third, _ = run_configured(replace(cfg, controller="classic"), explore_cache=other_process)
    plain, _ = run_configured(replace(cfg, controller="classic"))
    assert not first.summary["explore_cached"]
    assert again.summary["explore_cached"] and third.summary["explore_cached"]
    # two entries per start: the exploration and the measured target
    assert cache.misses == 2 and cache.hits == 2 and other_process.hits == 2
    assert _values(first).equals(_values(again))
    assert _values(third).equals(_values(plain))
    assert again.summary["explore_s"] == first.summary["explore_s"] > 0


def _key(**change):
    kw = dict(
        world=WorldConfig().to_dict(),
        loop=LoopConfig(),
        features="bezier3",
        feature_params={},
        u_min=[-0.1] * 6,
        u_max=[0.1] * 6,
        target_px=np.zeros((32, 2)),
        reset_seed=None,
        disturbance=Scenario().to_dict(),
    )
    kw.update(change)
    return exploration_key(**kw)


@pytest.mark.parametrize(
    "change",
    [
        {"world": replace(WorldConfig(), timestep=1 / 300).to_dict()},
        {"world": WorldConfig.from_dict({"cable": {"length": 0.5}}).to_dict()},
        {"loop": LoopConfig(explore_fraction=0.2)},
        {"loop": LoopConfig(camera=1)},
        {"loop": LoopConfig(perfect_perception=True)},
        {"features": "points3"},
        {"u_max": [0.1] * 5 + [0.2]},
        {"target_px": np.ones((32, 2))},
        {"reset_seed": 4},
        {"disturbance": Scenario(noise_px=1.0).to_dict()},
        {"disturbance": Scenario(noise_px=1.0, seed=1).to_dict()},
    ],
)
def test_a_change_of_what_the_exploration_sees_changes_the_key(change) -> None:
    assert _key(**change) != _key()


def test_settings_after_the_start_keep_the_key() -> None:
    assert _key(loop=LoopConfig(duration=5.0, converge_px=1.0, frame_every=0)) == _key()


def test_a_change_of_the_code_changes_the_key(monkeypatch) -> None:
    from shapeservo.episode import explore_cache as mod

    before = _key()
    monkeypatch.setattr(mod, "source_digest", lambda: "another program")
    assert _key() != before


def test_get_returns_a_copy(tmp_path) -> None:
    cache = ExploreCache(tmp_path)
    assert cache.get("k") is None
    cache.put("k", {"a": np.zeros(3)})
    got = cache.get("k")
    got["a"][:] = 1.0
    assert np.array_equal(cache.get("k")["a"], np.zeros(3))
    with cache.locked("k"):
        assert (tmp_path / "k.pkl").is_file()
