"""Run configuration: defaults, TOML loading, overrides, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from shapeservo.errors import ConfigError
from shapeservo.experiments.config import DEFAULT_WORLD, RunConfig, load_config


def test_defaults_are_the_demo_scene() -> None:
    c = RunConfig()
    assert c.world.u_max == tuple(DEFAULT_WORLD["u_max"])
    assert c.controller == "smc" and c.estimator_name == "paper"
    # one source of defaults: the run adds nothing to the library's (tuned) defaults
    assert c.resolved_estimator_params == {} and c.resolved_controller_params == {}
    assert c.preset == "tuned"
    assert RunConfig(controller="classic").estimator_name == "broyden"


def test_library_defaults_are_the_tuned_settings_and_paper_is_a_preset() -> None:
    from shapeservo.control import make_controller

    kw = {"n_features": 6, "n_joints": 6, "dt": 1 / 30, "u_min": (-0.1,) * 6, "u_max": (0.1,) * 6}
    tuned = make_controller("smc", **kw)
    from shapeservo.control.factory import SMC_LAW

    assert tuned.config.eps1 == 1.0
    assert all(getattr(tuned.config, k) == v for k, v in SMC_LAW.items())
    est = tuned.estimator
    assert (est.lambda2, est.k2, est.eps2, est.deadzone) == (9.0, 0.0, 1.0, 0.003)
    assert est.window == 5 and not est.auto_window
    assert make_controller("classic", **kw).estimator.alpha == 0.3
    paper = make_controller("smc", preset="paper", **kw)
    assert (paper.config.k1, paper.config.lambda1, paper.config.eps1) == (1.0, 1.0, 0.05)
    # the paper's saturation: no box allocation, no gate, the robust term as given
    assert (paper.config.allocation, paper.config.innovation_gate) == ("saturation", 0.0)
    assert paper.config.robust == "fixed" and paper.config.saturation == "erf-vector"
    pe = paper.estimator
    assert (pe.lambda2, pe.k2, pe.eps2, pe.window) == (1.0, 1.0, 0.05, 1)
    assert make_controller("classic", preset="paper", **kw).estimator.alpha == 0.3
    with pytest.raises(ConfigError, match="unknown preset"):
        make_controller("smc", preset="fast", **kw)
    with pytest.raises(ConfigError, match="unknown preset"):
        RunConfig(preset="fast")
    assert RunConfig.from_dict({"preset": "paper"}).to_dict()["preset"] == "paper"


def test_toml_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "run.toml"
    p.write_text(
        """
seed = 3
controller = "smc-clip"
features = "points3"
[controller_params]
eps1 = 2.0
[world]
u_max = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
[loop]
duration = 5.0
perfect_perception = true
"""
    )
    c = load_config(p)
    assert c.seed == 3 and c.controller == "smc-clip" and c.features == "points3"
    params = c.resolved_controller_params
    assert params == {"eps1": 2.0}
    assert RunConfig(controller="classic").resolved_controller_params == {}
    assert c.world.u_max == (0.1,) * 6
    assert c.loop.duration == 5.0 and c.loop.perfect_perception
    d = c.to_dict()
    assert d["world"]["u_max"] == [0.1] * 6 or tuple(d["world"]["u_max"]) == (0.1,) * 6
    o = c.with_overrides(seed=9, loop_duration=2.0, controller=None)
    assert o.seed == 9 and o.loop.duration == 2.0 and o.controller == "smc-clip"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('controller = "pid"', "unknown controller 'pid'"),
        ('estimator = "ukf"', "unknown estimator 'ukf'"),
        ('features = "wavelets"', "unknown feature map 'wavelets'"),
        ("colour = 1", r"unknown key\(s\) \['colour'\]"),
        ("[loop]\nspeed = 1", r"unknown key\(s\) in \[loop\]: \['speed'\]"),
        ("[loop]\nduration = -3", "loop.duration must be finite and > 0"),
        ("[world]\nu_min = [0.1, -0.1, -0.1, -0.1, -0.1, -0.1]", "u_min"),
        ('seed = "x"', "seed must be an integer"),
        ("seed = -1", "seed must be an integer >= 0, got -1"),
        ("seed = [", "invalid TOML"),
    ],
)
def test_bad_files_give_clear_errors(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(p)


def test_missing_and_wrong_suffix(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    p = tmp_path / "run.ini"
    p.write_text("")
    with pytest.raises(ConfigError, match=r"\.toml, \.yaml, \.yml or \.json"):
        load_config(p)


def test_animation_frames_must_fit_in_memory() -> None:
    # 20 min at 30 Hz, every 3rd 640x480 frame: 11 GiB of frames -> refused up front
    with pytest.raises(ConfigError, match=r"loop.frame_every >= \d+ \(or 0: no animation\)"):
        RunConfig().with_overrides(loop_duration=1200.0)
    assert RunConfig().with_overrides(loop_duration=1200.0, loop_frame_every=0)
    assert RunConfig().with_overrides(loop_duration=1200.0, loop_frame_every=20)


def test_sensing_kinds_and_the_depth_sensor(tmp_path: Path) -> None:
    assert RunConfig().sensing_kind == "image"
    assert RunConfig(features="points3d").sensing_kind == "depth"
    stereo = RunConfig(features="points3d", sensing="stereo")
    assert [c.name for c in stereo.world.cameras] == ["main", "side"]
    with pytest.raises(ConfigError, match="sensing"):
        RunConfig(sensing="lidar")
    with pytest.raises(ConfigError, match="points3d"):
        RunConfig(features="points3d", sensing="image")
    with pytest.raises(ConfigError, match="depth"):
        RunConfig(features="bezier3", sensing="depth")
    p = tmp_path / "d.toml"
    p.write_text('features = "points3d"\nsensing = "stereo"\n[depth_sensor]\nnoise_at_1m = 0.004\n')
    c = load_config(p)
    assert c.depth_sensor.noise_at_1m == 0.004 and c.sensing == "stereo"
    back = RunConfig.from_dict(c.to_dict())
    assert back.depth_sensor == c.depth_sensor and back.world == c.world
    p.write_text("[depth_sensor]\nnoise = 1\n")
    with pytest.raises(ConfigError, match="depth_sensor"):
        load_config(p)


def test_image_noise_on_3d_depth_features_is_refused_when_the_config_is_made() -> None:
    from shapeservo.experiments.scenario import Scenario

    with pytest.raises(ConfigError, match=r"noise_px = 1\.0 is image noise in px"):
        RunConfig(features="points3d", disturbance=Scenario(noise_px=1.0))
    RunConfig(features="points3d", sensing="stereo", disturbance=Scenario(noise_px=1.0))


def test_every_bound_refuses_a_larger_value() -> None:
    import numpy as np

    from shapeservo.experiments.config import BOUNDS
    from shapeservo.loop import LoopConfig

    assert {"loop.duration", "world.reset_noise"} <= set(BOUNDS)  # one table of bounds
    for key, (limit, _unit) in BOUNDS.items():
        shown = key.replace("extractor.", "")  # a [perception] key in the file
        *sections, name = shown.split(".")
        table: dict = {name: limit * 2}
        for sec in reversed(sections):
            table = {sec: table}
        with pytest.raises(ConfigError, match=f"{shown} must be at most"):
            RunConfig.from_dict(table)
    # a numpy number made in Python (no file) is bounded as well
    for name in ("duration", "hold_s", "stall_s"):
        with pytest.raises(ConfigError, match=f"loop.{name} must be at most 3600 s"):
            RunConfig(loop=LoopConfig(**{name: np.int64(10**6)}))
