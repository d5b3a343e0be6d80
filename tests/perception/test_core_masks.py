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


def _drop_far_blobs_ref(keep, areas, labels, boxes, cfg, dists=None):
    """``centreline._drop_far_blobs`` as it was before its kernels (numpy throughout); the
    small pieces' distances (px) go to ``dists``."""
    a = areas[keep]
    big = a >= cfg.far_blob_fraction * a.max()
    if big.all():
        return keep
    bk = keep[big]
    x0, y0 = int(boxes[bk, 0].min()), int(boxes[bk, 1].min())
    x1, y1 = int(boxes[bk, 2].max()), int(boxes[bk, 3].max())
    lut = np.zeros(len(areas), bool)
    lut[bk] = True
    ys, xs = np.nonzero(lut[labels[y0:y1, x0:x1]])
    step = max(1, len(xs) // 4000)
    bxy = np.column_stack([xs[::step] + x0, ys[::step] + y0]).astype(np.float64)
    out = list(keep[big])
    for k in keep[~big]:
        ks = np.nonzero(labels[boxes[k, 1] : boxes[k, 3], boxes[k, 0] : boxes[k, 2]] == k)
        c = np.array([ks[1].mean() + boxes[k, 0], ks[0].mean() + boxes[k, 1]])
        d = float(np.min(np.hypot(*(bxy - c).T)))
        if dists is not None:
            dists.append(d)
        if d <= cfg.max_gap_px:
            out.append(k)
    return np.sort(np.array(out, dtype=keep.dtype))


def _pieces(rng: np.random.Generator, shape=(240, 320)):
    """Labels, areas, boxes and kept labels of a few strokes among many specks."""
    m = np.zeros(shape, np.uint8)
    for _ in range(int(rng.integers(1, 4))):
        pts = rng.uniform([5, 5], [shape[1] - 5, shape[0] - 5], (3, 2)).astype(np.int32)
        cv2.polylines(m, [pts.reshape(-1, 1, 2)], False, 1, int(rng.integers(3, 12)))
    for _ in range(int(rng.integers(1, 40))):
        x, y = (int(v) for v in rng.integers(3, [shape[1] - 3, shape[0] - 3]))
        cv2.circle(m, (x, y), int(rng.integers(0, 3)), 1, -1)
    n, labels = cv2.connectedComponents(m, connectivity=8, ltype=cv2.CV_32S)
    areas, boxes = _core.component_stats(labels, n, 0, shape[0], 0, shape[1])
    return labels, areas, boxes, np.arange(1, n)


def test_points_and_centroids_of_the_pieces_are_numpys() -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        labels, areas, boxes, keep = _pieces(rng)
        lut = rng.random(len(areas)) < 0.3
        lut[0] = False
        y0, x0 = (int(v) for v in rng.integers(0, 30, 2))
        y1, x1 = y0 + int(rng.integers(1, 200)), x0 + int(rng.integers(1, 280))
        ys, xs = np.nonzero(lut[labels[y0:y1, x0:x1]])
        step = int(rng.integers(1, 9))
        ref = np.column_stack([xs[::step] + x0, ys[::step] + y0]).astype(np.float64)
        out = np.full((len(ref) + 3, 2), -7.0)
        assert _core.label_points(labels, lut, y0, y1, x0, x1, step, out) == len(ref)
        np.testing.assert_array_equal(out[: len(ref)], ref)
        cx, cy, state = np.empty(len(keep)), np.empty(len(keep)), np.empty(len(keep), np.int8)
        _core.blob_centroids_near(
            labels, keep, boxes, ref[:1] if len(ref) else out[:1], -1.0, -1.0, cx, cy, state
        )
        for k, x, y in zip(keep, cx, cy, strict=True):
            ks = np.nonzero(labels[boxes[k, 1] : boxes[k, 3], boxes[k, 0] : boxes[k, 2]] == k)
            assert x == ks[1].mean() + boxes[k, 0] and y == ks[0].mean() + boxes[k, 1]
        assert (state == 0).all()


def test_far_pieces_are_dropped_as_before() -> None:
    from dataclasses import replace

    from shapeservo.perception.centreline import DEFAULT_CONFIG, _drop_far_blobs

    rng = np.random.default_rng(4)
    n_dropped = n_kept = 0
    for i in range(60):
        labels, areas, boxes, keep = _pieces(rng)
        if len(keep) < 2:
            continue
        # gaps of every size, and some exactly at a small piece's distance (the tie)
        gap = [0.0, 0.7, 5.0, 20.0, 60.0, 120.0, 1e9][i % 7]
        dists: list[float] = []
        gaps = [gap]
        _drop_far_blobs_ref(keep, areas, labels, boxes, DEFAULT_CONFIG, dists)
        if dists:
            d = dists[int(rng.integers(len(dists)))]
            gaps += [d, float(np.nextafter(d, 0.0)), float(np.nextafter(d, np.inf))]
        for gap in gaps:
            cfg = replace(DEFAULT_CONFIG, max_gap_px=gap)
            ref = _drop_far_blobs_ref(keep, areas, labels, boxes, cfg)
            new = _drop_far_blobs(keep, areas, labels, boxes, cfg)
            assert new.dtype == ref.dtype
            np.testing.assert_array_equal(new, ref)
            n_dropped += len(keep) - len(ref)
            n_kept += len(ref)
    assert n_dropped > 20 and n_kept > 20  # both outcomes were tested
