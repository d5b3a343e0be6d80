"""The benchmark entry point the CLI calls (a tiny run)."""

from __future__ import annotations

import json
from pathlib import Path

from shapeservo.perf.perception import perf_perception


def test_perf_perception_small_run(tmp_path: Path, capsys) -> None:
    out = perf_perception(json_path=tmp_path / "p.json", n_scale=0.04, repeats=1)
    for key in (
        "median_ms",
        "p90_ms",
        "cpu_median_ms",
        "baseline_median_ms",
        "ordered_fraction",
        "mean_error_px",
    ):
        assert key in out and out[key] == out[key]  # present and not NaN
    assert set(out["per_case"]) == {"smooth", "noisy", "loop", "shallow", "double"}
    assert 0.0 <= out["ordered_fraction"] <= 1.0 and out["median_ms"] > 0
    assert out["ordered_fraction"] >= 0.9
    saved = json.loads((tmp_path / "p.json").read_text())
    assert saved["median_ms"] == out["median_ms"]
    text = capsys.readouterr().out
    assert "| case" in text and "baseline" in text
