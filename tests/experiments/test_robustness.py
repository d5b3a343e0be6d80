"""The robustness sweep: one resumable benchmark per disturbance and the combined table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shapeservo.bench.driver import BenchConfig
from shapeservo.bench.robustness import run_robustness
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import RunConfig


def test_table_per_disturbance_and_controller(tmp_path: Path) -> None:
    run = RunConfig().with_overrides(
        loop_perfect_perception=True, loop_duration=1.5, loop_frame_every=0, loop_explore_frames=1
    )
    cfg = BenchConfig(n_targets=1, controllers=("classic",), seeds=(0,), run=run, timing_steps=0)
    rows = run_robustness(cfg, ["none", "drop=0.3"], tmp_path, workers=1, verbose=False)
    assert [(r["disturbance"], r["controller"]) for r in rows] == [
        ("none", "classic"),
        ("drop=0.3", "classic"),
    ]
    assert all(r["n"] == 1 and r["limit_violations_total"] == 0 for r in rows)
    md = (tmp_path / "robustness.md").read_text()
    assert "drop=0.3" in md and "classic" in md
    data = json.loads((tmp_path / "robustness.json").read_text())
    assert data["disturbances"] == ["none", "drop=0.3"]
    assert (tmp_path / "drop_0.3" / "episodes.jsonl").exists()
    # resuming reruns nothing and gives the same table
    again = run_robustness(cfg, ["none", "drop=0.3"], tmp_path, workers=1, verbose=False)
    assert again == rows


def test_bad_sweeps(tmp_path: Path) -> None:
    cfg = BenchConfig(n_targets=1, controllers=("classic",))
    with pytest.raises(ConfigError, match="unknown disturbance 'hail'"):
        run_robustness(cfg, ["none", "hail=1"], tmp_path)
    with pytest.raises(ConfigError, match="repeat"):
        run_robustness(cfg, ["none", "none"], tmp_path)
