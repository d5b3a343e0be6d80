"""World factories: resolving, calling and checking them; a world of one's own end to end."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.experiments.config import RunConfig
from shapeservo.worlds import WORLDS, load_factory

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture()
def planar(monkeypatch: pytest.MonkeyPatch) -> str:
    """``examples/planar_world.py`` importable here and in worker processes."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    old = [p for p in (os.environ.get("PYTHONPATH", ""),) if p]
    monkeypatch.setenv("PYTHONPATH", ":".join([str(EXAMPLES), *old]))
    return "planar_world:make_world"


def test_builtin_names_resolve_to_scene_factories() -> None:
    f = load_factory("mujoco")
    assert f.takes_scene and f.spec == "mujoco"
    assert set(WORLDS) >= {"mujoco", "elastica"}


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("nope", "unknown world 'nope'"),
        ("", "world factory must be"),
        ("no_such_module_xyz:make", "cannot import world factory"),
        ("os.path:no_such_function", "has no 'no_such_function'"),
        ("math:pi", "is not callable"),
    ],
)
def test_bad_factories_are_named(spec: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_factory(spec)


def _not_a_world(**kw: object) -> object:
    return object()


def test_a_factory_must_return_a_world_and_take_its_table() -> None:
    f = load_factory(f"{__name__}:_not_a_world")
    with pytest.raises(ConfigError, match=r"not a shapeservo\.robot\.interface\.World"):
        f(None, {})
    with pytest.raises(ConfigError, match="does not take its"):
        load_factory("mujoco")(None, {"rod": 1})


def test_world_table_splits_into_scene_factory_and_params(planar: str) -> None:
    cfg = RunConfig.from_dict({"world": {"factory": "mujoco", "settle_time": 2.0}})
    assert cfg.world is not None and cfg.world.settle_time == 2.0
    assert cfg.world_factory == "mujoco" and not cfg.world_params
    with pytest.raises(ConfigError, match=r"unknown key\(s\) in \[world\]: \['settle_tme'\]"):
        RunConfig.from_dict({"world": {"settle_tme": 2.0}})
    with pytest.raises(ConfigError, match="unexpected keyword argument 'n_link'"):
        RunConfig.from_dict({"world": {"factory": planar, "n_link": 4}})  # refused on reading
    own = RunConfig.from_dict({"world": {"factory": planar, "n_links": 4}})
    assert own.world is None and dict(own.world_params) == {"n_links": 4}
    assert RunConfig.from_dict(own.to_dict()).to_dict() == own.to_dict()  # config.json replays


@pytest.mark.parametrize(
    "table",
    [
        {"disturbance": {"stiffness_scale": 0.5}},
        {"disturbance": {"occlusion": 0.2}},
        {"disturbance": {"post_drift": [0.01, 0.0, 0.0]}},
        {"sensing": "stereo", "features": "points3d"},
    ],
)
def test_scene_edits_are_refused_for_a_world_of_its_own(planar: str, table: dict) -> None:
    with pytest.raises(ConfigError, match="takes its own table"):
        RunConfig.from_dict({"world": {"factory": planar}, **table})


@pytest.mark.parametrize("n_links", [3, 5])
def test_targets_for_any_number_of_joints(planar: str, n_links: int) -> None:
    from shapeservo.sim.targets import make_targets

    world = load_factory(planar)(None, {"n_links": n_links})
    targets = make_targets(None, 3, seed=1, world=world, min_rms_px=10.0)
    assert [t.q.size for t in targets] == [n_links] * 3
    lo, hi = world.position_limits()
    assert all(np.all((lo <= t.q) & (t.q <= hi)) for t in targets)


def test_a_world_of_its_own_servos_from_images_and_caches(planar: str, tmp_path: Path) -> None:
    from shapeservo.episode.assemble import run_configured
    from shapeservo.episode.explore_cache import ExploreCache

    cfg = RunConfig.from_dict({"world": {"factory": planar, "n_links": 6}, "seed": 2})
    cache = ExploreCache(tmp_path)
    first, target = run_configured(cfg, explore_cache=cache)
    again, _ = run_configured(cfg, target=target, explore_cache=cache)
    assert first.summary["converged"] and first.summary["world"] == planar
    assert first.summary["max_limit_violation"] == 0.0
    assert not first.summary["explore_cached"] and again.summary["explore_cached"]
    cols = [c for c in first.log.columns if not c.startswith("ms_")]
    assert first.log[cols].equals(again.log[cols])


def test_bench_runs_a_world_of_its_own(planar: str, tmp_path: Path) -> None:
    from shapeservo.bench.driver import BenchConfig, run_bench

    run = RunConfig.from_dict({"world": {"factory": planar}, "loop": {"frame_every": 0}})
    cfg = BenchConfig(n_targets=2, controllers=("smc", "classic"), run=run, timing_steps=50)
    res = run_bench(cfg, tmp_path / "bench", workers=1, verbose=False)
    assert res.summary["n_errors"] == 0  # the micro timing (it needs a scene) is skipped
    assert cfg.episode_settings()["world_factory"] == planar


def test_robustness_sweep_runs_a_world_of_its_own(planar: str, tmp_path: Path) -> None:
    from shapeservo.bench.driver import BenchConfig
    from shapeservo.bench.robustness import run_robustness

    run = RunConfig.from_dict({"world": {"factory": planar}, "loop": {"frame_every": 0}})
    cfg = BenchConfig(n_targets=2, controllers=("smc",), run=run, timing_steps=0)
    rows = run_robustness(cfg, ["none", "noise=1"], tmp_path, workers=1, verbose=False)
    assert [r["n"] for r in rows] == [2, 2]
    assert all(r["limit_violations_total"] == 0 for r in rows)


def test_ground_truth_is_declared_not_guessed(planar: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A world whose centreline is a measurement (ground_truth() -> None) is never scored
    against itself: no true errors in the log, and no targets drawn in it."""
    from planar_world import PlanarWorld

    from shapeservo.episode.assemble import run_configured
    from shapeservo.sim.targets import make_targets
    from shapeservo.worlds import ground_truth_of

    class Tracked(PlanarWorld):
        def ground_truth(self) -> None:
            return None

    seen = Tracked()
    assert ground_truth_of(seen) is None and ground_truth_of(PlanarWorld()) is not None
    with pytest.raises(ConfigError, match="declares no ground truth"):
        make_targets(None, 1, seed=0, world=seen)
    target = make_targets(None, 1, seed=0, world=PlanarWorld(), min_rms_px=10.0)[0]
    monkeypatch.setattr(sys.modules["planar_world"], "Tracked", Tracked, raising=False)
    cfg = RunConfig.from_dict({"world": {"factory": "planar_world:Tracked"}})
    ep, _ = run_configured(cfg, target=target)
    assert ep.log["rms_px_true"].isna().all() and ep.log["rms_px"].notna().all()
    assert ep.summary["converged"]


def test_a_scenario_the_world_cannot_take_is_refused_before_any_work() -> None:
    pytest.importorskip("elastica")
    from shapeservo.bench.driver import BenchConfig
    from shapeservo.experiments.scenario import Scenario

    for sc, what in [
        (Scenario(occlusion=0.2), "occluders"),
        (Scenario(post_drift=(0.01, 0.0, 0.0)), "post_drift"),
    ]:
        run = RunConfig().with_overrides(world_factory="elastica", disturbance=sc)
        with pytest.raises(ConfigError, match=f"world 'elastica' does not support: {what}"):
            BenchConfig(run=run, n_targets=2)
    BenchConfig(run=RunConfig().with_overrides(disturbance=Scenario(occlusion=0.2)), n_targets=2)


def test_world_from_the_command_line_reads_the_table_as_its_own(
    planar: str, tmp_path: Path
) -> None:
    from shapeservo.experiments.config import load_config

    own = tmp_path / "own.toml"
    own.write_text("[world]\nn_links = 4\n")
    cfg = load_config(own, world_factory=planar)  # --world planar_world:make_world
    assert cfg.world is None and dict(cfg.world_params) == {"n_links": 4}
    scene = tmp_path / "scene.toml"
    scene.write_text("[world]\nsettle_time = 2.0\n")
    assert load_config(scene, world_factory="elastica").world.settle_time == 2.0
    with pytest.raises(ConfigError, match="scene settings of \\[world\\]"):
        load_config(scene).with_overrides(world_factory=planar)
    back = RunConfig.from_dict({"world": {"factory": planar}}).with_overrides(
        world_factory="mujoco"
    )
    assert back.world == RunConfig().world


def test_world_params_are_kept_as_plain_values() -> None:
    pytest.importorskip("elastica")
    import json

    from shapeservo.sim.elastica_world import RodConfig

    cfg = RunConfig(world_factory="elastica", world_params={"rod": RodConfig(damping=5.0)})
    assert cfg.world_params["rod"]["damping"] == 5.0
    json.dumps(cfg.to_dict())  # config.json and the bench manifest can hold it
    with pytest.raises(ConfigError, match="not a plain value"):
        RunConfig(world_factory="elastica", world_params={"rod": object()})


def test_a_world_without_snapshots_explores_every_episode(planar: str, tmp_path: Path) -> None:
    from planar_world import PlanarWorld

    from shapeservo.episode.assemble import run_configured
    from shapeservo.episode.explore_cache import ExploreCache

    skip = ("snapshot", "restore", "__dict__", "__weakref__")
    plain = type("NoSnapshots", (), {k: v for k, v in vars(PlanarWorld).items() if k not in skip})
    assert not hasattr(plain(), "snapshot")
    sys.modules["planar_world"].NoSnapshots = plain  # type: ignore[attr-defined]
    try:
        cfg = RunConfig.from_dict({"world": {"factory": "planar_world:NoSnapshots", "n_links": 6}})
        cache = ExploreCache(tmp_path / "cache")
        first, target = run_configured(cfg, explore_cache=cache)
        again, _ = run_configured(cfg, target=target, explore_cache=cache)
    finally:
        del sys.modules["planar_world"].NoSnapshots
    assert first.summary["converged"] and again.summary["converged"]
    assert not again.summary["explore_cached"]
