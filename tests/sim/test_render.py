"""Offscreen rendering: the region-of-interest frame is the whole frame's pixels there."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.roi import black_outside, clip_roi
from shapeservo.sim import CableWorld

ROI = (100, 140, 540, 350)


def test_roi_frame_equals_the_whole_frame_inside_and_is_black_outside(fresh: CableWorld) -> None:
    full = fresh.render(0)
    part = fresh.render(0, roi=ROI)
    x0, y0, x1, y1 = ROI
    inside = np.abs(part[y0:y1, x0:x1].astype(int) - full[y0:y1, x0:x1])
    assert inside.max() <= 1  # rasterisation rounding on a few edge pixels at most
    assert np.mean(inside > 0) < 1e-3
    assert np.array_equal(black_outside(part, ROI), part)
    assert part[:y0].max() == 0 and part[y1:].max() == 0
    assert part[:, :x0].max() == 0 and part[:, x1:].max() == 0
    assert full[:y0].max() > 0  # the floor is there in the whole frame


def test_roi_depth_equals_the_whole_depth_inside(fresh: CableWorld) -> None:
    full = fresh.render_depth(0)
    part = fresh.render_depth(0, roi=ROI)
    x0, y0, x1, y1 = ROI
    np.testing.assert_allclose(part[y0:y1, x0:x1], full[y0:y1, x0:x1], atol=1e-4)
    assert part[:y0].max() == 0.0
    assert 0.2 < float(np.median(full)) < 10.0  # metres along the optical axis


def test_roi_outside_or_covering_the_image_renders_everything(fresh: CableWorld) -> None:
    full = fresh.render(0)
    assert np.array_equal(fresh.render(0, roi=(-50, -50, 700, 500)), full)
    assert np.array_equal(fresh.render(0, roi=(700, 10, 800, 20)), full)
    assert clip_roi((-5, 10, 50, 60), 640, 480) == (0, 10, 50, 60)
    assert clip_roi((0, 0, 640, 470), 640, 480) is None
    assert clip_roi(None, 640, 480) is None


def test_same_state_renders_the_same_frame(fresh: CableWorld) -> None:
    a = fresh.render(0, roi=ROI)
    fresh.render(0)
    assert np.array_equal(fresh.render(0, roi=ROI), a)


def test_too_large_image_is_refused(fresh: CableWorld) -> None:
    from shapeservo.sim.render import FrameRenderer

    with pytest.raises(ConfigError, match="offscreen buffer"):
        FrameRenderer(fresh.model, 10_000, 10)
