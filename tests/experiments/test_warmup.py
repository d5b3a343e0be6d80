"""The perception warm-up reaches the colour checks' kernels whatever the drawn frame gives
(a first frame runs them only on a usable path: the learned segmenter refuses the drawn one)."""

from __future__ import annotations

from shapeservo.episode import warmup
from shapeservo.experiments.config import RunConfig
from shapeservo.perception import colour_path


def test_the_perception_warm_up_runs_the_colour_checks(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(warmup, "_WARM", set())
    monkeypatch.setattr(colour_path, "colour_doubts", lambda *a, **k: calls.append(a) or [])
    warmup.warm_up_perception(RunConfig(), 160, 120)
    assert len(calls) == 1
    frame, path, width = calls[0]
    assert frame.shape == (120, 160, 3) and path.shape == (60, 2) and width >= 3
