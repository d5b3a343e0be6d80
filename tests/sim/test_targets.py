"""Target generation, reproducibility and the targets file format."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.sim import CableWorld
from shapeservo.sim.targets import (
    Target,
    inside_image,
    load_targets,
    make_targets,
    rms_px,
    save_targets,
)


@pytest.fixture(scope="module")
def targets(world: CableWorld) -> list[Target]:
    return make_targets(None, n=3, seed=11, world=world)


def test_targets_differ_from_start_and_stay_in_the_image(
    world: CableWorld, targets: list[Target]
) -> None:
    world.reset()
    start = world.centreline_px()
    q_lo, q_hi = world.position_limits()
    for t in targets:
        assert t.centreline_px.shape == (world.config.n_centreline, 2)
        assert t.centreline_3d.shape == (world.config.n_centreline, 3)
        assert rms_px(t.centreline_px, start) >= 20.0
        assert t.meta["rms_px_from_start"] == pytest.approx(rms_px(t.centreline_px, start))
        assert inside_image(t.centreline_px, 640, 480, margin=10.0)
        assert np.all(t.q >= q_lo) and np.all(t.q <= q_hi)
        assert t.camera == "main"
    assert len({tuple(t.q) for t in targets}) == 3


def test_targets_are_reachable_and_reproducible(world: CableWorld, targets: list[Target]) -> None:
    t = targets[0]
    world.reset()
    world.set_joint_positions(t.q)
    world.wait_until_still(tol=1e-4, max_seconds=5.0)
    # (bit-identical only for bit-identical commands; the solver tolerance allows ~1e-6 m)
    np.testing.assert_allclose(world.centreline_3d(), t.centreline_3d, atol=1e-4)
    np.testing.assert_allclose(world.centreline_px(), t.centreline_px, atol=0.1)
    again = make_targets(None, n=1, seed=11, world=world)
    np.testing.assert_array_equal(again[0].q, t.q)
    np.testing.assert_array_equal(again[0].centreline_px, t.centreline_px)


@pytest.mark.parametrize("suffix", [".npz", ".json"])
def test_save_load_roundtrip(tmp_path: Path, targets: list[Target], suffix: str) -> None:
    path = save_targets(tmp_path / f"targets{suffix}", targets)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temp files left
    back = load_targets(path)
    assert len(back) == len(targets)
    for a, b in zip(targets, back, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.centreline_px, b.centreline_px)
        np.testing.assert_array_equal(a.centreline_3d, b.centreline_3d)
        assert a.camera == b.camera
        assert dict(a.meta) == dict(b.meta)


def test_load_rejects_bad_files(tmp_path: Path, targets: list[Target]) -> None:
    with pytest.raises(ShapeServoError, match="does not exist"):
        load_targets(tmp_path / "none.npz")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other", "version": 1}))
    with pytest.raises(ShapeServoError):
        load_targets(bad)
    doc = json.loads(save_targets(tmp_path / "t.json", targets).read_text())
    doc["q"] = doc["q"][:1]
    bad.write_text(json.dumps(doc))
    with pytest.raises(ShapeServoError, match="inconsistent"):
        load_targets(bad)
    with pytest.raises(ConfigError, match=r"\.npz or \.json"):
        save_targets(tmp_path / "t.txt", targets)


def test_target_arrays_are_read_only(targets: list[Target]) -> None:
    with pytest.raises(ValueError):
        targets[0].q[0] = 1.0


def test_impossible_requirements_fail_clearly(world: CableWorld) -> None:
    with pytest.raises(ShapeServoError, match="only 0 of 1"):
        make_targets(None, n=1, seed=0, min_rms_px=500.0, max_tries=2, world=world)
    with pytest.raises(ConfigError, match="max_joint_offset"):
        make_targets(None, n=1, seed=0, max_joint_offset=0.0, world=world)
