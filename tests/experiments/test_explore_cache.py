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
        assert (tmp_path / "k.npz").is_file()


def test_a_delayed_perceiver_restored_from_disk_gives_the_same_episode(tmp_path) -> None:
    # the delay queue, the disturbance's random stream and the tracker all come back from
    # plain data into a perceiver built fresh from the configuration
    cfg = replace(_cfg(), disturbance=Scenario(noise_px=1.0, delay_frames=2, seed=5))
    run_configured(cfg, explore_cache=ExploreCache(tmp_path))
    again, _ = run_configured(cfg, explore_cache=ExploreCache(tmp_path))
    plain, _ = run_configured(cfg)
    assert again.summary["explore_cached"]
    assert _values(again).equals(_values(plain))


def test_entries_hold_no_pickles(tmp_path) -> None:
    run_configured(_cfg(), explore_cache=ExploreCache(tmp_path))
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == 2 and not list(tmp_path.glob("*.pkl"))
    for f in files:
        with np.load(f, allow_pickle=False) as z:  # would raise on an object array
            assert all(z[n].dtype != object for n in z.files)


def _entry(tmp_path, key="k", value=None):
    cache = ExploreCache(tmp_path)
    assert cache.put(key, {"a": np.arange(3.0)} if value is None else value)
    return tmp_path / f"{key}.npz"


def test_an_entry_under_another_key_is_ignored_with_a_warning(tmp_path) -> None:
    _entry(tmp_path, "k").rename(tmp_path / "other.npz")
    with pytest.warns(RuntimeWarning, match="key does not match"):
        assert ExploreCache(tmp_path).get("other") is None


@pytest.mark.parametrize("data", [b"", b"not a zip", b"PK\x03\x04garbage"])
def test_a_damaged_entry_is_ignored_with_a_warning(tmp_path, data) -> None:
    _entry(tmp_path).write_bytes(data)
    cache = ExploreCache(tmp_path)
    with pytest.warns(RuntimeWarning, match="ignored"):
        assert cache.get("k") is None
    assert cache.ignored == 1 and cache.hits == 0


def _forge(path, value) -> None:
    import io
    import json

    head = {"format": 1, "key": path.stem, "value": value}
    buf = io.BytesIO()
    np.savez(buf, doc=np.frombuffer(json.dumps(head).encode(), dtype=np.uint8))
    path.write_bytes(buf.getvalue())


@pytest.mark.parametrize(
    "value",
    [
        {"object": "os:system", "attrs": {}},
        {"object": "subprocess:Popen", "attrs": {"args": "touch pwned"}},
        {"enum": "builtins:type", "name": "x"},
        {"rng": "os:system", "state": {"dict": {}}},
        {"object": "shapeservo.errors:nope", "attrs": {}},
        {"array": "missing"},
        {"what": 1},
    ],
)
def test_a_forged_entry_builds_nothing_outside_the_package(tmp_path, value) -> None:
    path = tmp_path / "k.npz"
    _forge(path, value)
    with pytest.warns(RuntimeWarning, match="ignored"):
        assert ExploreCache(tmp_path).get("k") is None
    assert not (tmp_path / "pwned").exists()


def test_state_round_trips_into_a_template() -> None:
    from collections import deque

    from shapeservo.episode.explore_cache import decode_state, encode_state
    from shapeservo.perception.types import Status

    class Holder:  # not a shapeservo class: kept from the template
        pass

    seg = Holder()
    rng = np.random.default_rng(4)
    rng.random(3)
    value = {
        "q": deque([np.ones(2), None], maxlen=5),
        "t": (1, 2.5, float("nan"), np.float64(3.0)),
        "s": Status.GAP,
        "rng": rng,
        "seg": seg,
        "ints": {1: "a"},
    }
    doc, arrays = encode_state(value)
    got = decode_state(doc, arrays, {"seg": seg})
    assert got["q"].maxlen == 5 and np.array_equal(got["q"][0], np.ones(2))
    assert got["t"][:2] == (1, 2.5) and np.isnan(got["t"][2])
    assert type(got["t"][3]) is np.float64 and got["s"] is Status.GAP
    assert got["rng"].random() == rng.random() and got["seg"] is seg and got["ints"] == {1: "a"}
    from shapeservo.episode.explore_cache import BadEntry

    with pytest.raises(BadEntry, match="template"):
        decode_state(doc, arrays)  # the Holder is only in the template
