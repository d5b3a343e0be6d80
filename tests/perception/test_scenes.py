"""RGB scenes closer to a camera: texture, clutter, lighting, colours, thickness, blur."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import HSVSegmenter, Status, extract_centreline, synth
from shapeservo.perception.metrics import evaluate
from shapeservo.perf.scenes import _calibrated

RAW = HSVSegmenter(min_blob_px=0, max_hole_px=0)


@pytest.mark.parametrize("kind", ["plain", "textured", "distractors", "lighting", "motion_blur"])
def test_orange_scenes_with_the_default_range(kind: str) -> None:
    rng = np.random.default_rng(sum(map(ord, kind)))
    for _ in range(3):
        sc = synth.make_scene(rng, kind)
        r = extract_centreline(RAW(sc.rgb), 32, start_hint=sc.centreline[0])
        assert r.ok, (kind, r.message)
        a = evaluate(r.points, sc.centreline, sc.width)
        assert a.ordered and a.mean_error_px < 0.6


@pytest.mark.parametrize("kind", synth.SCENES)
def test_never_usable_and_wrong(kind: str) -> None:
    rng = np.random.default_rng(7 + len(kind))
    for _ in range(3):
        sc = synth.make_scene(rng, kind)
        for seg in (RAW, _calibrated(sc)):
            if seg is None:
                continue
            r = extract_centreline(seg(sc.rgb), 32, start_hint=sc.centreline[0])
            if r.status in (Status.OK, Status.GAP):
                assert evaluate(r.points, sc.centreline, sc.width).ordered, (kind, r.message)


def test_a_highlight_along_the_cable_is_filled_not_split() -> None:
    curve, _ = synth.random_curve(np.random.default_rng(3), "smooth", 12.0)
    mask = synth.render_tube(curve, 12.0)
    stripe = synth.render_tube(curve + np.array([0.0, -2.4]), 3.0) & mask
    r = extract_centreline(mask & ~stripe, 32, start_hint=curve[0])
    assert r.ok, r.message
    assert evaluate(r.points, curve, 12.0).ordered


def test_calibration_picks_lab_for_a_black_cable() -> None:
    from shapeservo.perception.config import learn_colour_range

    curve, _ = synth.random_curve(np.random.default_rng(5), "smooth", 9.0)
    rgb, _ = synth.rgb_scene(curve, 9.0, synth.CABLE_COLOURS["black"], 5)
    x, y = curve[len(curve) // 2]
    *_, rep = learn_colour_range(rgb, (int(x) - 30, int(y) - 30, 60, 60), "auto")
    assert rep["space"] == "lab" and rep["recall"] > 0.9
    with pytest.raises(ConfigError, match="kind"):
        synth.make_scene(np.random.default_rng(0), "underwater")
