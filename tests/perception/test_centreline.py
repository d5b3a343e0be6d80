"""The extractor on generated masks with known centrelines."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import (
    CentrelineResult,
    ExtractorConfig,
    Status,
    extract_centreline,
    synth,
)
from shapeservo.perception.metrics import evaluate

CASES = [(kind, seed) for kind in synth.KINDS for seed in range(5)]


@pytest.mark.parametrize("kind, seed", CASES)
def test_ordered_and_subpixel(kind: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    c = synth.make_case(rng, kind)
    r = extract_centreline(c.mask, 40, start_hint=c.centreline[0])
    acc = evaluate(r.points, c.centreline, c.width)
    assert r.status is Status.OK, r.message
    assert acc.ordered, f"deviation {acc.max_ordered_dev_px:.1f} px (w={c.width})"
    assert acc.mean_error_px < 0.35
    assert r.n_crossings == c.n_crossings
    assert abs(r.width_px - c.width) < 0.25 * c.width + 1.0
    true_len = synth.arc_length(c.centreline)[-1]
    assert abs(r.length_px - true_len) < 0.03 * true_len + 3.0


@pytest.mark.parametrize("width", [3.0, 15.0])
@pytest.mark.parametrize("kind", ["loop", "shallow"])
def test_extreme_widths_through_crossings(width: float, kind: str) -> None:
    c = synth.make_case(np.random.default_rng(int(width) * 7), kind, width)
    r = extract_centreline(c.mask, 32, start_hint=c.centreline[0])
    acc = evaluate(r.points, c.centreline, width)
    assert r.ok and acc.ordered and acc.mean_error_px < 0.4


@pytest.mark.parametrize("seed", range(4))
def test_noise_and_holes(seed: int) -> None:
    c = synth.make_case(np.random.default_rng(200 + seed), "smooth", noise=0.15, holes=3)
    r = extract_centreline(c.mask, 32, start_hint=c.centreline[0])
    acc = evaluate(r.points, c.centreline, c.width)
    assert r.has_points and acc.ordered
    assert acc.mean_error_px < 0.6


def test_equal_arc_length_spacing() -> None:
    c = synth.make_case(np.random.default_rng(5), "loop", 6.0)
    r = extract_centreline(c.mask, 50)
    d = np.hypot(*np.diff(r.points, axis=0).T)
    assert d.std() / d.mean() < 0.02
    assert r.points.shape == (50, 2) and r.points.dtype == np.float64


def test_orientation_follows_hint_then_previous() -> None:
    c = synth.make_case(np.random.default_rng(6), "loop", 8.0)
    a, b = c.centreline[0], c.centreline[-1]
    r_a = extract_centreline(c.mask, 32, start_hint=a)
    r_b = extract_centreline(c.mask, 32, start_hint=b)
    assert np.hypot(*(r_a.points[0] - a)) < 3 and np.hypot(*(r_b.points[0] - b)) < 3
    assert np.allclose(r_a.points, r_b.points[::-1], atol=1e-6)
    # a decisive previous frame wins over a wrong hint (no index flip between frames)
    r = extract_centreline(c.mask, 32, start_hint=b, previous=r_a.points)
    assert np.hypot(*(r.points[0] - a)) < 3
    # without any hint: the topmost end first
    r0 = extract_centreline(c.mask, 32)
    assert r0.points[0, 1] <= r0.points[-1, 1]


def test_gap_is_bridged_and_reported() -> None:
    c = synth.make_case(np.random.default_rng(3), "smooth", 6.0, occlusion=30.0)
    r = extract_centreline(c.mask, 32, start_hint=c.centreline[0])
    assert r.status is Status.GAP and r.has_points and not r.ok
    assert r.n_components == 2 and r.gap_px > 20.0
    acc = evaluate(r.points, c.centreline, c.width)
    assert acc.ordered and acc.mean_error_px < 0.4 and acc.max_error_px < 2.0


def test_two_cables_far_apart_are_several_objects() -> None:
    rng = np.random.default_rng(8)
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (20, 40), (300, 60), 1, 6)
    cv2.line(m, (400, 300), (620, 460), 1, 6)
    cv2.line(m, (40, 400), (60, 460), 1, 6)
    r = extract_centreline(m.astype(bool), 16, rng.uniform(0, 100, 2))
    assert r.status is Status.SEVERAL_OBJECTS and np.isnan(r.points).all()
    assert r.confidence == 0.0 and "pieces" in r.message


def test_two_crossing_cables_are_not_silently_one() -> None:
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (100, 100), (500, 400), 1, 7)
    cv2.line(m, (100, 400), (500, 100), 1, 7)
    r = extract_centreline(m, 16)
    assert r.status in (Status.SEVERAL_OBJECTS, Status.LOW_CONFIDENCE)


def test_specks_are_ignored() -> None:
    c = synth.make_case(np.random.default_rng(9), "smooth", 5.0)
    m = c.mask.copy()
    m[5:7, 5:7] = True
    m[470:473, 600:602] = True
    r = extract_centreline(m, 32, start_hint=c.centreline[0])
    assert r.ok and evaluate(r.points, c.centreline, 5.0).ordered
    only_specks = np.zeros_like(m)
    only_specks[5:7, 5:7] = True
    assert extract_centreline(only_specks).status is Status.NO_OBJECT


def test_result_is_immutable() -> None:
    c = synth.make_case(np.random.default_rng(10), "smooth", 5.0)
    r = extract_centreline(c.mask)
    assert isinstance(r, CentrelineResult)
    with pytest.raises(ValueError):
        r.points[0, 0] = 1.0
    with pytest.raises(AttributeError):
        r.status = Status.NO_OBJECT  # type: ignore[misc]
    assert 0.0 <= r.confidence <= 1.0 and r.time_ms > 0


# ------------------------------------------------------------------ bad input at the door
def test_empty_and_full_masks_get_a_status() -> None:
    z = np.zeros((480, 640), bool)
    r = extract_centreline(z, 8)
    assert r.status is Status.NO_OBJECT and r.points.shape == (8, 2) and np.isnan(r.points).all()
    r = extract_centreline(np.ones((480, 640), np.uint8), 8)
    assert r.status is Status.BAD_INPUT and "foreground" in r.message
    blob = np.zeros((480, 640), np.uint8)
    cv2.circle(blob, (320, 240), 90, 1, -1)
    assert extract_centreline(blob).status is Status.BAD_INPUT


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((0, 0), bool), "at least 3 x 3"),
        (np.zeros((480, 640), np.float32), "dtype bool or uint8"),
        (np.zeros((480, 640, 3), np.uint8), "2-D"),
        ([[0, 1], [1, 0]], "numpy array"),
        (np.zeros((480, 640), np.int64), "dtype bool or uint8"),
    ],
)
def test_malformed_masks_raise_shape_error(bad: object, match: str) -> None:
    with pytest.raises(ShapeError, match=match):
        extract_centreline(bad)  # type: ignore[arg-type]


def test_malformed_arguments_raise() -> None:
    m = np.zeros((10, 10), bool)
    with pytest.raises(ConfigError, match="n_points"):
        extract_centreline(m, 1)
    with pytest.raises(ConfigError, match="n_points"):
        extract_centreline(m, 3.5)  # type: ignore[arg-type]
    with pytest.raises(ShapeError, match="start_hint"):
        extract_centreline(m, 8, start_hint=[1, 2, 3])
    with pytest.raises(ShapeError, match="start_hint"):
        extract_centreline(m, 8, start_hint=[np.nan, 2])
    with pytest.raises(ShapeError, match="previous"):
        extract_centreline(m, 8, previous=np.zeros((5, 3)))
    with pytest.raises(ConfigError, match="config"):
        extract_centreline(m, 8, config={"min_blob_px": 3})  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="min_confidence"):
        ExtractorConfig(min_confidence=2.0)
    with pytest.raises(ConfigError, match="min_blob_px"):
        ExtractorConfig(min_blob_px=-1)


def test_uint8_255_and_bool_masks_agree() -> None:
    c = synth.make_case(np.random.default_rng(11), "loop", 7.0)
    a = extract_centreline(c.mask, 32, c.centreline[0])
    b = extract_centreline(c.mask.astype(np.uint8) * 255, 32, c.centreline[0])
    assert np.allclose(a.points, b.points)


@pytest.mark.parametrize("width", [4.0, 6.0, 9.0])
def test_a_piece_left_out_near_an_end_makes_a_first_frame_doubtful(width: float) -> None:
    # the cable's own far stretch beyond a gap of the mask, too small to chain across it
    # (dropped as clutter): the path is maybe only part of the cable
    t = np.linspace(0.0, 1.0, 200)[:, None]
    main = (1 - t) * np.array([30.0, 120.0]) + t * np.array([220.0, 120.0])
    shape = (240, 360)
    for gap, doubtful in ((20.0, True), (30.0, True), (70.0, False)):
        tip = np.column_stack([np.linspace(220 + gap, 250 + gap, 50), np.full(50, 120.0)])
        m = synth.render_tube(main, width, shape) | synth.render_tube(tip, width, shape)
        r = extract_centreline(m, 32, start_hint=(30, 120))
        assert "dropped (clutter)" in r.message
        if doubtful:  # within max_dropped_widths (6) widths of >= 8 px
            assert r.status is Status.LOW_CONFIDENCE and "left out as clutter" in r.message
            assert r.confidence < 0.5
        else:
            assert r.ok, r.message
        # tracking (a previous frame), or the check off: the path as before
        assert extract_centreline(m, 32, previous=r.points).ok
        off = ExtractorConfig(max_dropped_widths=0.0)
        assert extract_centreline(m, 32, start_hint=(30, 120), config=off).ok
    with pytest.raises(ConfigError, match="max_dropped_widths"):
        ExtractorConfig(max_dropped_widths=-1.0)
