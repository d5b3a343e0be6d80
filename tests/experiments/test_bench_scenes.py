"""The scene files of benchmarks/scenes/ are valid run configurations, each changing the
default scene as its comment says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shapeservo.experiments.config import DEFAULT_WORLD, RunConfig, load_config

SCENES = sorted((Path(__file__).parents[2] / "benchmarks" / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_file_loads_and_changes_the_default_scene(path: Path) -> None:
    cfg = load_config(path)
    assert cfg.world is not None
    assert cfg.to_dict() != RunConfig().to_dict(), path.name
    assert path.read_text().startswith("#")  # says what it changes


def test_the_held_out_scenes_of_issue_22() -> None:
    tele = load_config(SCENES[0].parent / "telephoto-rot-32.toml").world
    cam = tele.cameras[0]
    assert (cam.width, cam.height) == (1280, 720) and cam.fovy < 45.0
    look, pos = np.asarray(cam.lookat), np.asarray(cam.position)
    default = np.array([0.63, -0.22]) - [0.62, 0.12]
    turned = pos[:2] - look[:2]
    cross = default[0] * turned[1] - default[1] * turned[0]
    angle = np.degrees(np.arctan2(cross, default @ turned))
    assert 30.0 <= abs(angle) <= 40.0
    lim = load_config(SCENES[0].parent / "limits-x4-asym3.toml")
    hi, lo = np.asarray(lim.world.u_max), -np.asarray(lim.world.u_min)
    d_hi, d_lo = np.asarray(DEFAULT_WORLD["u_max"]), -np.asarray(DEFAULT_WORLD["u_min"])
    np.testing.assert_allclose((hi + lo) / 2, (d_hi + d_lo) / 8, rtol=0.01)  # 4x tighter
    ratio = np.maximum(hi, lo) / np.minimum(hi, lo)
    np.testing.assert_allclose(ratio, 3.0, rtol=0.02)  # 3x asymmetric
    assert lim.loop.duration == 120.0
