"""WorldConfig / CableConfig / CameraConfig validation and round trips."""

from __future__ import annotations

import dataclasses
import json

import pytest

from shapeservo.errors import ConfigError, LimitError
from shapeservo.sim import CableConfig, CameraConfig, WorldConfig


def test_defaults_are_valid_and_asymmetric() -> None:
    c = WorldConfig()
    assert c.dt == pytest.approx(1 / 30)
    assert c.cameras[0].width == 640 and c.cameras[0].height == 480
    assert any(-lo != hi for lo, hi in zip(c.u_min, c.u_max, strict=True))
    assert all(lo < 0 < hi for lo, hi in zip(c.u_min, c.u_max, strict=True))
    assert c.n_substeps * c.timestep >= c.dt
    assert c.cable.end == "post"
    assert c.cable.bending_stiffness > 0 and c.cable.twist_stiffness > 0


def test_roundtrip_through_json_dict() -> None:
    c = WorldConfig(
        cable=CableConfig(length=0.6, end="free"),
        cameras=(CameraConfig(), CameraConfig(name="side", position=(1.5, 0.1, 0.5))),
    )
    d = json.loads(json.dumps(c.to_dict()))
    assert WorldConfig.from_dict(d) == c
    assert WorldConfig.from_dict({}) == WorldConfig()


@pytest.mark.parametrize(
    ("kwargs", "err", "match"),
    [
        ({"u_min": (0.1, -1, -1, -1, -1, -1)}, LimitError, "u_min"),
        ({"u_max": (0.3,) * 5, "u_min": (-0.3,) * 5}, ConfigError, "6 entries"),
        ({"dt": 0.0}, ConfigError, "dt"),
        ({"timestep": 0.05}, ConfigError, "timestep"),
        ({"q0": (0.0,) * 6}, ConfigError, r"q0\[0\]"),
        ({"n_centreline": 1}, ConfigError, "n_centreline"),
        ({"cameras": ()}, ConfigError, "cameras"),
        ({"cameras": (CameraConfig(), CameraConfig())}, ConfigError, "unique"),
    ],
)
def test_world_config_errors_name_the_value(kwargs: dict, err: type, match: str) -> None:
    with pytest.raises(err, match=match):
        WorldConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length": -1.0}, "cable.length"),
        ({"end": "floor"}, "cable.end"),
        ({"rgba": (1.0, 0.0, 0.0)}, r"cable\.rgba"),
        ({"post_offset": (0.69, 0.0, 0.0)}, "post_offset"),
        ({"n_segments": 2}, "n_segments"),
        ({"max_stretch": 1.0}, "max_stretch"),
    ],
)
def test_cable_config_errors(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        CableConfig(**kwargs)


def test_camera_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"camera\.width"):
        CameraConfig(width=10)
    with pytest.raises(ConfigError, match="lookat"):
        CameraConfig(position=(0, 0, 1), lookat=(0, 0, 1))
    with pytest.raises(ConfigError, match="parallel"):
        CameraConfig(position=(0, 0, 1), lookat=(0, 0, 0), up=(0, 0, 1))


def test_unknown_keys_are_rejected() -> None:
    with pytest.raises(ConfigError, match="unknown key"):
        WorldConfig.from_dict({"dtt": 0.1})
    with pytest.raises(ConfigError, match="unknown key"):
        WorldConfig.from_dict({"cable": {"lenght": 0.5}})


def test_frozen() -> None:
    c = WorldConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.dt = 0.1  # type: ignore[misc]
