"""Perception looks only at the neighbourhood of the cable, and sees the same there."""

from __future__ import annotations

import numpy as np

from shapeservo.loop import ImagePerception
from shapeservo.loop.capture import grab
from shapeservo.sim import CableWorld


def _whole_frame_perception() -> ImagePerception:
    p = ImagePerception(32)
    p.tracker.roi_margin_px = 0.0  # the tracker never narrows: every frame is looked at whole
    return p


def test_roi_follows_the_cable_and_resets_after_a_bad_frame() -> None:
    with CableWorld() as w:
        p = ImagePerception(32)
        assert p.roi() is None  # nothing seen yet: the whole frame
        m = p(w.render(0), w)
        x0, y0, x1, y1 = p.roi()
        pts = m.centreline
        assert x0 <= pts[:, 0].min() - 40 and x1 >= pts[:, 0].max() + 40
        assert y0 <= pts[:, 1].min() - 40 and y1 >= pts[:, 1].max() + 40
        p(np.zeros_like(w.render(0)), w)  # an empty frame: no cable
        assert p.roi() is None
        whole = _whole_frame_perception()
        whole(w.render(0), w)
        assert whole.roi() is None


def test_roi_frames_give_the_same_centreline_as_whole_frames() -> None:
    with CableWorld() as w:
        roi_p, full_p = ImagePerception(32), _whole_frame_perception()
        lo, hi = w.velocity_limits()
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(40):
            w.step(rng.uniform(lo, hi))
            a = roi_p(grab(w, roi_p, 0, keep=False)[1], w)
            kept, seen = grab(w, full_p, 0, keep=True)
            assert seen is kept  # no region of interest: perception sees the whole frame
            b = full_p(seen, w)
            assert a.status == b.status == "ok"
            worst = max(worst, float(np.abs(a.centreline - b.centreline).max()))
        assert worst < 0.05  # px; measurement noise is ~0.1 px


def test_kept_frame_is_whole_while_perception_sees_only_its_region() -> None:
    with CableWorld() as w:
        p = ImagePerception(32)
        p(w.render(0), w)
        kept, seen = grab(w, p, 0, keep=True)
        x0, y0, x1, y1 = p.roi()
        assert kept.shape == seen.shape == (480, 640, 3)
        assert kept[:y0].max() > 0 and seen[:y0].max() == 0
        assert np.array_equal(kept[y0:y1, x0:x1], seen[y0:y1, x0:x1])
