"""HSV segmentation and mask clean-up."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import HSVSegmenter, Segmenter, clean_mask, segment_hsv, synth

ORANGE = np.array([0.95, 0.35, 0.1]) * 255


def _scene(seed: int = 0):
    rng = np.random.default_rng(seed)
    c = synth.make_case(rng, "loop", 9.0)
    img = np.empty((480, 640, 3), np.float64)
    img[:, :320] = (128, 130, 135)  # grey
    img[:, 320:] = (60, 90, 170)  # blue
    shade = 0.6 + 0.4 * np.linspace(0, 1, 640)[None, :, None]  # lighting falls off
    img[c.mask] = (ORANGE * shade * np.ones((480, 1, 1)))[c.mask]
    img += rng.normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8), c.mask


def test_segments_the_orange_cable_on_grey_and_blue() -> None:
    rgb, truth = _scene()
    m = segment_hsv(rgb)
    inter = (m & truth).sum()
    union = (m | truth).sum()
    assert inter / union > 0.97


def test_red_hue_wraps_around() -> None:
    rgb = np.zeros((50, 50, 3), np.uint8)
    rgb[10:20, :] = (220, 20, 40)  # red with a hint of blue: hue about 175
    rgb[30:40, :] = (220, 60, 20)  # red-orange: hue about 6
    m = segment_hsv(rgb, lower=(170, 100, 50), upper=(15, 255, 255), min_blob_px=0, max_hole_px=0)
    assert m[10:20].all() and m[30:40].all() and not m[:10].any()
    m2 = segment_hsv(rgb, lower=(0, 100, 50), upper=(15, 255, 255), min_blob_px=0, max_hole_px=0)
    assert not m2[10:20].any() and m2[30:40].all()


def test_clean_mask_removes_specks_fills_holes_keeps_loops() -> None:
    m = np.zeros((200, 200), bool)
    cv2.circle(m.view(np.uint8), (100, 100), 60, 1, 8)  # a loop: its inside must stay empty
    m[40, 100] = False  # a hole in the ring
    m[5:7, 5:7] = True  # a speck
    out = clean_mask(m, min_blob_px=10, max_hole_px=20)
    assert out[40, 100] and not out[5, 5] and not out[100, 100]


def test_segmenter_protocol() -> None:
    seg = HSVSegmenter()
    assert isinstance(seg, Segmenter)
    rgb, _ = _scene(1)
    assert np.array_equal(seg(rgb), segment_hsv(rgb))


def test_bad_input() -> None:
    with pytest.raises(ShapeError, match="uint8"):
        segment_hsv(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(ShapeError, match=r"\(H, W, 3\)"):
        segment_hsv(np.zeros((10, 10), np.uint8))
    with pytest.raises(ConfigError, match=r"h in 0\.\.179"):
        segment_hsv(np.zeros((10, 10, 3), np.uint8), lower=(200, 0, 0))
    with pytest.raises(ConfigError, match="three integers"):
        segment_hsv(np.zeros((10, 10, 3), np.uint8), upper=(1, 2))
    with pytest.raises(ConfigError, match="min_blob_px"):
        HSVSegmenter(min_blob_px=-3)
