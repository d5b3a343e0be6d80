"""Disturbance scenarios: parsing, validation, configuration files."""

from __future__ import annotations

from pathlib import Path

import pytest

from shapeservo.errors import ConfigError
from shapeservo.experiments.config import load_config
from shapeservo.experiments.scenario import DISTURBANCES, Scenario, parse_disturbance


@pytest.mark.parametrize(
    ("text", "field", "value"),
    [
        ("noise=1", "noise_px", 1.0),
        ("drop=0.2", "drop_prob", 0.2),
        ("delay=3", "delay_frames", 3),
        ("failure=0.1", "failure_prob", 0.1),
        ("occlusion=0.2", "occlusion", 0.2),
        ("stiffness=2", "stiffness_scale", 2.0),
        ("length=1.1", "length_scale", 1.1),
        ("drift=5", "post_drift", (0.0, 0.005, 0.0)),
        ("camera=5", "camera_rotation_deg", (0.0, 5.0, 0.0)),
    ],
)
def test_parse(text: str, field: str, value: object) -> None:
    label, sc = parse_disturbance(text, seed=4)
    assert label == text and sc.seed == 4 and sc.active
    assert getattr(sc, field) == value


def test_none_and_every_name_builds() -> None:
    assert not parse_disturbance("none")[1].active
    for name in DISTURBANCES:
        level = "2" if name in ("delay", "latency") else "0.5"  # they count frames
        parse_disturbance(name if name == "none" else f"{name}={level}")


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("wind=3", "unknown disturbance 'wind'"),
        ("noise", "needs a level"),
        ("noise=abc", "bad level 'abc'"),
        ("drop=1.5", r"drop_prob must be in \[0, 1\)"),
        ("occlusion=0.9", r"occlusion must be in \[0, 0.8\)"),
        ("stiffness=0", "stiffness_scale must be finite and > 0"),
        ("length=20", r"length_scale must be in \[0.1, 10\]"),
        ("delay=2.7", "counts frames: a whole number, got 2.7"),  # not silently 2
    ],
)
def test_bad(text: str, msg: str) -> None:
    with pytest.raises(ConfigError, match=msg):
        parse_disturbance(text)


def test_from_file(tmp_path: Path) -> None:
    p = tmp_path / "r.toml"
    p.write_text(
        "[disturbance]\nnoise_px = 0.5\ncamera_move_time = 3.0\ncamera_rotation_deg = [0, 4, 0]\n"
    )
    c = load_config(p)
    assert c.disturbance.noise_px == 0.5 and c.disturbance.camera_move_time == 3.0
    assert c.to_dict()["disturbance"]["camera_rotation_deg"] == (0.0, 4.0, 0.0)
    p.write_text("[disturbance]\nrain = 1\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) in \[disturbance\]: \['rain'\]"):
        load_config(p)
    with pytest.raises(ConfigError, match="camera_translation must be 3 numbers"):
        Scenario(camera_translation=(1.0, 2.0))  # type: ignore[arg-type]
