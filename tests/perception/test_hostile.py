"""Hostile masks and frames: never a silent wrong answer, never an exception out of a frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from shapeservo.perception import (
    CentrelineTracker,
    ExtractorConfig,
    Status,
    extract_centreline,
    synth,
)
from shapeservo.perception.metrics import evaluate
from shapeservo.perception.multi import extract_centrelines, pick_cable

USABLE = (Status.OK, Status.GAP)


def _well_formed(r, n: int) -> None:
    assert r.points.shape == (n, 2)
    if r.has_points:
        assert np.isfinite(r.points).all()
    else:
        assert np.isnan(r.points).all() and r.confidence == 0.0
    if r.status in USABLE:  # the threshold applies to every usable status
        assert r.confidence >= ExtractorConfig().min_confidence


@pytest.mark.parametrize("fraction", [0.5, 0.3, 0.2, 0.1])
@pytest.mark.parametrize("seed", [2, 3])
def test_random_noise_is_never_usable(fraction: float, seed: int) -> None:
    m = np.random.default_rng(seed).random((480, 640)) < fraction
    r = extract_centreline(m, 32)
    _well_formed(r, 32)
    assert r.status not in USABLE, r.message


def test_issue_noise_mask_is_bad_input() -> None:
    r = extract_centreline(np.random.default_rng(2).random((480, 640)) < 0.5)
    assert r.status is Status.BAD_INPUT and "branches" in r.message


def test_chain_of_specks_is_not_a_gap() -> None:
    m = np.zeros((480, 640), np.uint8)
    for k in range(4):  # four 20 px dashes, 30 px apart: chained, mostly bridged
        x = 100 + 50 * k
        cv2.line(m, (x, 200 + 4 * k), (x + 20, 202 + 4 * k), 1, 5)
    r = extract_centreline(m, 16)
    _well_formed(r, 16)
    assert r.status is Status.LOW_CONFIDENCE and "pieces chained" in r.message


def test_two_ends_meeting_at_right_angles_is_low_confidence() -> None:
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (100, 300), (300, 300), 1, 8)
    cv2.line(m, (300, 300), (300, 100), 1, 8)
    r = extract_centreline(m, 32)
    assert r.status is Status.LOW_CONFIDENCE and "bends" in r.message
    assert r.confidence < ExtractorConfig().min_confidence


def test_tight_but_possible_bends_stay_ok() -> None:
    # a U-turn of radius 2.5 widths
    t = np.linspace(0, np.pi, 200)
    arc = np.column_stack([320 + 20 * np.cos(t), 200 + 20 * np.sin(t)])
    left = np.column_stack([np.full(100, 340.0), np.linspace(100, 200, 100)])
    right = np.column_stack([np.full(100, 300.0), np.linspace(200, 100, 100)])
    curve = np.vstack([left[:-1], arc, right[1:]])
    r = extract_centreline(synth.render_tube(curve, 8.0), 32, start_hint=curve[0])
    assert r.ok, r.message
    assert evaluate(r.points, curve, 8.0).ordered


@pytest.mark.parametrize("stub", [18, 30, 45])
def test_turning_onto_another_cable_at_a_crossing_is_not_ok(stub: int) -> None:
    # cable A from the left ends shortly after crossing cable B, which runs top to bottom
    # with a short upper arm: the best single walk turns from A onto B
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (60, 250), (300 + stub, 250), 1, 7)
    cv2.line(m, (300, 250 - stub), (300, 460), 1, 7)
    r = extract_centreline(m, 32)
    _well_formed(r, 32)
    assert r.status not in USABLE, (stub, r.status, r.confidence, r.message)


def test_minimum_length_from_the_config() -> None:
    c = synth.make_case(np.random.default_rng(5), "smooth", 6.0)
    s = synth.arc_length(c.centreline)
    frag = synth.render_tube(c.centreline[s < 60.0], 6.0)
    assert extract_centreline(frag).ok
    r = extract_centreline(frag, config=ExtractorConfig(min_length_px=150.0))
    assert r.status is Status.LOW_CONFIDENCE and "min_length_px" in r.message


def test_minimum_length_from_the_previous_frame() -> None:
    c = synth.make_case(np.random.default_rng(6), "smooth", 6.0)
    tr = CentrelineTracker(32, start_hint=c.centreline[0], max_slide_px=1e3, max_motion_px=1e3)
    assert tr.update(c.mask).ok
    s = synth.arc_length(c.centreline)
    r = tr.update(synth.render_tube(c.centreline[s < 0.3 * s[-1]], 6.0))
    assert r.status is Status.LOW_CONFIDENCE and "previous" in r.message


def test_far_small_blobs_are_dropped_not_refused() -> None:
    c = synth.make_case(np.random.default_rng(7), "smooth", 7.0)
    m = c.mask.copy()
    corners = [(10, 10), (620, 10), (10, 460), (620, 460)]
    far = [p for p in corners if np.min(np.hypot(*(c.centreline - p).T)) > 150]
    for x, y in far:
        m[y : y + 8, x : x + 7] = True  # 56 px red specks in the corners
    r = extract_centreline(m, 32, start_hint=c.centreline[0])
    assert r.ok, r.message
    assert "dropped" in r.message
    assert evaluate(r.points, c.centreline, 7.0).ordered


def test_failing_segmenter_is_bad_input_not_a_crash() -> None:
    def broken(rgb):
        raise RuntimeError("camera driver hiccup")

    tr = CentrelineTracker(8, segmenter=broken)
    r = tr.update(np.zeros((40, 50, 3), np.uint8))
    assert r.status is Status.BAD_INPUT and "hiccup" in r.message


# ----------------------------------------------------------------------------- issue 20 item 3
def _line(p, q, n: int = 200) -> np.ndarray:
    return np.linspace(p, q, n)


def _usable_multi(mask) -> list:
    return [c for c in extract_centrelines(mask).cables if c.ok]


@pytest.mark.parametrize("width", [4, 8, 16])
@pytest.mark.parametrize("angle", [90, 120, 135])
def test_two_cables_meeting_end_to_end_are_flagged(width: int, angle: int) -> None:
    t = np.radians(180 - angle)
    a = _line((100, 300), (300, 300))
    b = _line((300, 300), (300 + 200 * np.cos(t), 300 - 200 * np.sin(t)))
    m = synth.render_tube(a, width) | synth.render_tube(b, width)
    r = extract_centreline(m, 32)
    _well_formed(r, 32)
    assert r.status is Status.LOW_CONFIDENCE, (r.status, r.message)
    assert "corner" in r.message or "bends" in r.message
    assert all(c.length_px < 250 for c in _usable_multi(m))  # never one 400 px "cable"


@pytest.mark.parametrize("width", [4, 6, 8])
def test_a_t_junction_is_not_one_ok_cable(width: int) -> None:
    bar = _line((100, 300), (500, 300))
    stem = _line((300, 300 + width / 2), (300, 340 + width / 2))
    m = synth.render_tube(bar, width) | synth.render_tube(stem, width)
    r = extract_centreline(m, 32)
    assert r.status not in USABLE and "branch" in r.message, r.message
    # as several cables: the stem's end on the bar is said to be uncertain
    stem = _line((300, 300 + width / 2), (300, 380 + width / 2))
    m = synth.render_tube(bar, width) | synth.render_tube(stem, width)
    cables = extract_centrelines(m)
    cs = cables.cables
    assert len(cs) == 2 and any("a T" in c.message for c in cs), [c.message for c in cs]
    # picked by a hint at the stem's free end, the stem's far end lies on the bar
    p = pick_cable(cables, start_hint=stem[-1])
    assert p is not None and p.status is Status.LOW_CONFIDENCE and "on another cable" in p.message


def test_short_fragments_are_not_ok_and_are_counted() -> None:
    m = synth.render_tube(_line((200, 200), (214, 200)), 3.0)
    r = extract_centreline(m, 16)
    assert r.status is Status.LOW_CONFIDENCE and "min_length_widths" in r.message
    long = synth.render_tube(_line((100, 300), (500, 300)), 6.0)
    cr = extract_centrelines(long | synth.render_tube(_line((300, 100), (318, 100)), 3.0))
    assert len(cr.cables) == 1 and "1 path(s) shorter" in cr.message, cr.message


def test_a_long_bridge_is_below_the_threshold() -> None:
    a = _line((50, 300), (250, 300))
    b = _line((350, 300), (600, 300))
    m = synth.render_tube(a, 6.0) | synth.render_tube(b, 6.0)
    r = extract_centreline(m, 32)
    assert r.status is Status.LOW_CONFIDENCE and "max_bridge_widths" in r.message, r.message
    assert r.confidence < ExtractorConfig().min_confidence


@pytest.mark.parametrize("density", [0.1, 0.2, 0.3])
def test_noise_yields_no_ok_cable(density: float) -> None:
    for seed in range(6):
        m = np.random.default_rng(seed).random((480, 640)) < density
        assert not _usable_multi(m), (density, seed)
        assert extract_centreline(m).status not in USABLE


def test_a_hint_far_from_every_end_is_not_ok() -> None:
    c = synth.make_case(np.random.default_rng(3), "smooth", 8.0)
    far = np.array([600.0, 20.0])
    assert np.min(np.hypot(*(c.centreline[[0, -1]] - far).T)) > 200
    r = extract_centreline(c.mask, 32, start_hint=far)
    assert r.status is Status.LOW_CONFIDENCE and "max_hint_px" in r.message
    assert extract_centreline(c.mask, 32, start_hint=c.centreline[0] + 10).ok
    # 42 px is within max_hint_px but 5 widths of this 8 px cable: max_hint_widths (3)
    near = c.centreline[0] + 30
    r = extract_centreline(c.mask, 32, start_hint=near)
    assert r.status is Status.LOW_CONFIDENCE and "max_hint_widths" in r.message
    assert extract_centreline(
        c.mask, 32, start_hint=near, config=ExtractorConfig(max_hint_widths=0.0)
    ).ok


def test_the_loops_hint_only_orients() -> None:
    """The closed loop's hint is the target's gripper end, which may lie far from the cable
    now: its tracker (``hint_locates=False``) orients by it and never refuses for distance;
    a hint that claims where the cable is (the default) is refused when far."""
    from shapeservo.perception import CentrelineTracker

    c = synth.make_case(np.random.default_rng(3), "smooth", 8.0)
    far = np.array([600.0, 20.0])
    located = CentrelineTracker(32, start_hint=far).update(c.mask)
    assert located.status is Status.LOW_CONFIDENCE and "max_hint_px" in located.message
    oriented = CentrelineTracker(32, start_hint=far, hint_locates=False).update(c.mask)
    assert oriented.ok
    end = oriented.points[0]
    assert np.hypot(*(end - far)) <= np.hypot(*(oriented.points[-1] - far))  # nearest end first


def test_every_message_agrees_with_its_status() -> None:
    rng = np.random.default_rng(8)
    results = []
    for i in range(24):
        c = synth.make_case(
            rng, synth.KINDS[i % 4], noise=0.3 * (i % 2), occlusion=15.0 * (i % 3 == 0)
        )
        results.append(extract_centreline(c.mask, 16, start_hint=c.centreline[0]))
    for i in range(8):
        results += extract_centrelines(synth.make_multi(rng, 2 + i % 2).mask, 16).cables
    results += extract_centrelines(np.random.default_rng(1).random((200, 200)) < 0.2, 16).cables
    for r in results:
        _well_formed(r, 16)
        if r.status is not Status.OK:
            assert r.message != "ok", r
        if r.status is Status.LOW_CONFIDENCE:
            assert r.confidence < ExtractorConfig().min_confidence, r
