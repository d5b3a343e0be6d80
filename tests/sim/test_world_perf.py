"""``perf_world``: numbers, table and JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shapeservo.perf.world import perf_world
from shapeservo.sim import WorldConfig


def test_perf_world_writes_the_documented_keys(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "perf.json"
    res = perf_world(json_path=out, seconds=0.5, config=WorldConfig(settle_time=0.5))
    doc = json.loads(out.read_text())
    for key in ("realtime_factor_with_camera", "realtime_factor_physics_only"):
        assert doc[key] == pytest.approx(res[key])
        assert doc[key] > 0.0
    assert res["render_ms_per_frame"] > 0.0
    assert isinstance(res["meets_goal"], bool)
    assert res["camera"] == {"name": "main", "width": 640, "height": 480}
    text = capsys.readouterr().out
    assert "physics only" in text and "640x480 camera @ 30 Hz" in text
