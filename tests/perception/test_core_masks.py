"""The mask kernels of ``_prepare`` (``perception._core``: ``keep_labels``, ``open_holes``,
``fill_narrow``) give what the numpy and OpenCV calls they replaced give, on random masks."""

from __future__ import annotations

import math

import cv2
import numpy as np

from shapeservo.perception import _core
from shapeservo.perception.centreline import _fill_narrow_holes


def _fill_narrow_holes_ref(crop: np.ndarray, outside: np.ndarray) -> int:
    holes = ((outside == 3) & (crop == 0)).view(np.uint8)
    if not holes.any():
        return 0
    w_full = _core.width_estimate(crop | holes)
    r = max(1, math.floor(0.2 * w_full))
    n, lab = cv2.connectedComponents(holes, connectivity=4)
    wide = np.zeros(n, bool)
    wide[lab[cv2.erode(holes, np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0]] = True
    wide[0] = True
    if wide.all():
        return 0
    fill = ~wide[lab]
    crop[fill] = 1
    return int(fill.sum())


def _blobby(rng: np.random.Generator, shape=(90, 120)) -> np.ndarray:
    """A 0/1 mask of thick random strokes with holes of many sizes, a zero border."""
    m = np.zeros(shape, np.uint8)
    for _ in range(int(rng.integers(1, 6))):
        pts = rng.uniform([5, 5], [shape[1] - 5, shape[0] - 5], (4, 2)).astype(np.int32)
        cv2.polylines(
            m, [pts.reshape(-1, 1, 2)], bool(rng.integers(2)), 1, int(rng.integers(3, 14))
        )
    m[rng.random(shape) < rng.uniform(0, 0.08)] = 0  # pinholes and wider gaps
    m[[0, -1]] = 0
    m[:, [0, -1]] = 0
    return m


def test_keep_labels_is_the_lookup_of_the_window() -> None:
    rng = np.random.default_rng(1)
    for _ in range(30):
        m = _blobby(rng)
        n, labels = cv2.connectedComponents(m, connectivity=8, ltype=cv2.CV_32S)
        lut = (rng.random(n) < 0.5).astype(np.uint8)
        y0, x0 = (int(v) for v in rng.integers(0, 20, 2))
        out = np.full((int(rng.integers(1, 70)), int(rng.integers(1, 100))), 7, np.uint8)
        _core.keep_labels(labels, lut, y0, x0, out)
        h, w = out.shape
        np.testing.assert_array_equal(out, lut[labels[y0 : y0 + h, x0 : x0 + w]])


def test_narrow_holes_are_filled_as_before() -> None:
    rng = np.random.default_rng(2)
    filled = 0
    for _ in range(60):
        crop = _blobby(rng)
        outside = crop.copy()
        cv2.floodFill(outside, None, (0, 0), 2)
        _core.fill_holes(crop, outside, int(rng.integers(0, 30)))
        ref = crop.copy()
        n_ref = _fill_narrow_holes_ref(ref, outside)
        assert _fill_narrow_holes(crop, outside) == n_ref
        np.testing.assert_array_equal(crop, ref)
        filled += n_ref > 0
    assert filled >= 5  # the cases fill some holes, not only none


def test_the_thinning_table_is_the_guo_hall_test_of_every_neighbourhood() -> None:
    table = _core._deletable_table()
    rng = np.random.default_rng(3)
    img = (rng.random((40, 40)) < 0.55).astype(np.uint8)
    img[[0, -1]] = 0
    img[:, [0, -1]] = 0
    codes = set()
    for y in range(1, 39):
        for x in range(1, 39):
            c = _core._code(img, y, x)
            codes.add(c)
            for sub in (0, 1):
                assert table[sub, c] == _core._guo_hall_deletable(img, y, x, sub)
    assert len(codes) > 200  # most of the 256 neighbourhoods were seen
