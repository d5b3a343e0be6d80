"""Frame-to-frame tracking: no flips, no jumps, statuses."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import CentrelineTracker, Status, synth


def _frames(n: int = 8, kind: str = "loop"):
    rng = np.random.default_rng(21)
    curve, _ = synth.random_curve(rng, kind, 7.0)
    c = curve.mean(0)
    for k in range(n):
        a = np.radians(1.5 * k)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        cur = (curve - c) @ rot.T + c + np.array([1.5 * k, -k])
        yield synth.render_tube(cur, 7.0), cur


def test_sequence_keeps_orientation() -> None:
    tr = CentrelineTracker(32)
    starts = []
    for i, (mask, curve) in enumerate(_frames()):
        r = tr.update(mask, start_hint=curve[0] if i == 0 else None)
        assert r.status is Status.OK, r.message
        starts.append(np.hypot(*(r.points[0] - curve[0])))
    assert max(starts) < 3.0


def test_previous_overrides_a_wrong_hint() -> None:
    frames = list(_frames(3))
    tr = CentrelineTracker(32, start_hint=frames[0][1][0])
    tr.update(frames[0][0])
    r = tr.update(frames[1][0], start_hint=frames[1][1][-1])  # hint now at the wrong end
    assert np.hypot(*(r.points[0] - frames[1][1][0])) < 3.0


def test_jump_and_motion_are_reported() -> None:
    rng = np.random.default_rng(22)
    curve, _ = synth.random_curve(rng, "smooth", 6.0)
    tr = CentrelineTracker(32, max_slide_px=15.0, max_motion_px=40.0)
    assert tr.update(synth.render_tube(curve, 6.0), start_hint=curve[0]).ok
    s = synth.arc_length(curve)
    cut = curve[s > 80.0]  # the gripper end disappeared: the indices slide along the cable
    r = tr.update(synth.render_tube(cut, 6.0))
    assert r.status is Status.LOW_CONFIDENCE and "slid" in r.message
    far = curve + np.array([0.0, 80.0])
    far = far[(far[:, 1] < 470)]
    r = tr.update(synth.render_tube(far, 6.0))
    assert r.status is Status.LOW_CONFIDENCE and "moved" in r.message


def test_reference_dropped_after_misses_and_rgb_frames() -> None:
    tr = CentrelineTracker(16, max_misses=2)
    rgb = np.full((120, 160, 3), 128, np.uint8)
    rgb[60:64, 20:140] = (242, 89, 25)  # the orange cable
    assert tr.update(rgb).ok
    empty = np.full((120, 160, 3), 128, np.uint8)
    assert tr.update(empty).status is Status.NO_OBJECT
    assert tr.last_good is not None
    tr.update(empty)
    assert tr.last_good is None and tr.misses == 2
    tr.reset()
    assert tr.last is None


def test_tracker_validation() -> None:
    with pytest.raises(ConfigError, match="n_points"):
        CentrelineTracker(1)
    with pytest.raises(ConfigError, match="max_slide_px"):
        CentrelineTracker(8, max_slide_px=-1.0)
    with pytest.raises(ConfigError, match="segmenter"):
        CentrelineTracker(8, segmenter=3)  # type: ignore[arg-type]
    tr = CentrelineTracker(8)
    with pytest.raises(ShapeError, match="frame"):
        tr.update(np.zeros((4, 4, 4, 4), np.uint8))
    with pytest.raises(ShapeError, match="frame"):
        tr.update("image")  # type: ignore[arg-type]


def _line(p, q, n: int = 200) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(p, float) + t * np.asarray(q, float)


def _curl(width: float, end_y: float) -> np.ndarray:
    """A cable that runs right, curls round and comes back up to stop at ``end_y``: on its
    own first stretch (y = 100) when ``end_y`` is about 100 (its end hidden in a crossing)."""
    ang = np.radians(np.linspace(-90, 180, 400))
    arc = np.column_stack([205 + 55 * np.cos(ang), 155 + 55 * np.sin(ang)])
    return np.vstack([_line((40, 100), (205, 100)), arc[1:], _line((150, 155), (150, end_y), 100)])


@pytest.mark.parametrize("width", [6.0, 8.0, 10.0])
def test_acquiring_an_end_hidden_in_a_crossing_is_not_sure(width: float) -> None:
    # the end lies on the cable's own first stretch: where it stops is known to a width
    # only, so a first frame is refused (the extractor alone says ok at 0.6)
    hidden = synth.render_tube(_curl(width, 100.0 + 0.5 * width), width, (240, 320))
    r = CentrelineTracker(32, None, (40, 100)).update(hidden)
    assert r.status is Status.LOW_CONFIDENCE and r.confidence < 0.5
    assert "acquire_confidence" in r.message and "hidden in a crossing" in r.message
    assert CentrelineTracker(32, None, (40, 100), acquire_confidence=0.0).update(hidden).ok
    # a cable tracked from a clear frame keeps being followed when its end touches
    free = synth.render_tube(_curl(width, 100.0 + 3.0 * width), width, (240, 320))
    tr = CentrelineTracker(32, None, (40, 100))
    assert tr.update(free).ok
    assert tr.update(hidden).status in (Status.OK, Status.GAP)
    for bad in (-0.1, 1.5, True):
        with pytest.raises(ConfigError, match="acquire_confidence"):
            CentrelineTracker(8, acquire_confidence=bad)


def test_acquiring_a_cable_across_an_occluder_is_not_refused_for_the_gap() -> None:
    # a gap bridged across an occluder lowers the confidence by its share of the length:
    # that is no doubt about an end or a crossing, so a first frame stays usable
    curve = _line((30, 120), (290, 120), 400)
    m = synth.render_tube(curve, 8.0, (240, 320))
    m[:, 140:185] = False  # an occluder across a fifth of the cable
    r = CentrelineTracker(32, None, (30, 120)).update(m)
    assert r.status is Status.GAP and r.confidence < 0.7, (r.status, r.confidence)
