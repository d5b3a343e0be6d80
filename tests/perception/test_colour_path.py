"""The image's colours along a path, picking by a calibrated colour, and the acquisition
checks of ``pick_cable`` (a first frame among several cables asks more than tracking)."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import (
    CentrelineTracker,
    ExtractorConfig,
    HSVSegmenter,
    Status,
    extract_centreline,
    extract_centrelines,
    pick_cable,
    synth,
)
from shapeservo.perception.colour_path import (
    ColourCheck,
    check_colours,
    colour_doubts,
    colour_fraction,
)
from shapeservo.perception.config import PerceptionConfig
from shapeservo.perception.segment import segment_region

ORANGE = np.array(synth.ORANGE, np.float64)
BLUE = np.array((30.0, 70.0, 190.0))
GREY = (120.0, 118.0, 115.0)


def _line(p, q, n: int = 400) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) * np.asarray(p, float) + t * np.asarray(q, float)


def _paint(img: np.ndarray, curve: np.ndarray, width: float, colour, gain=None) -> np.ndarray:
    m = synth.render_tube(curve, width, img.shape[:2])
    col = np.broadcast_to(np.asarray(colour, np.float64), img.shape)
    if gain is not None:
        col = col * gain
    img[m] = col[m]
    return m


class _AllCables:
    """A segmenter marking every cable of a frame (a fixed mask), as the learned one does."""

    all_cables = True

    def __init__(self, mask: np.ndarray) -> None:
        self.mask = mask

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        return self.mask


def _frame(rng_seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(rng_seed)
    img = np.empty((240, 320, 3), np.float64)
    img[:] = GREY
    return img + rng.normal(0, 3, img.shape)


def test_a_path_running_onto_another_colour_at_its_end_is_refused() -> None:
    img = _frame()
    a, b = _line((30, 120), (220, 120)), _line((222, 120), (290, 120), 100)
    mask = _paint(img, a, 8.0, ORANGE) | _paint(img, b, 8.0, BLUE)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    # the mask alone: one straight cable, ok
    r = extract_centreline(mask, 32, start_hint=(30, 120))
    assert r.ok, r.message
    out = check_colours(rgb, r)
    assert out.status is Status.LOW_CONFIDENCE and out.confidence < 0.5
    assert "another colour" in out.message and "far end" in out.message
    # the tracker checks it on RGB frames from a segmenter of every cable
    t = CentrelineTracker(32, _AllCables(mask), (30, 120)).update(rgb)
    assert t.status is Status.LOW_CONFIDENCE and "another colour" in t.message
    # ... not for a colour range unless asked to
    t = CentrelineTracker(32, lambda im: mask, (30, 120)).update(rgb)
    assert t.ok


def test_one_cable_in_changing_light_and_a_shadow_passes() -> None:
    img = _frame(1)
    curve = np.column_stack([np.linspace(30, 290, 500), 120 + 30 * np.sin(np.linspace(0, 4, 500))])
    ramp = np.linspace(0.45, 1.1, 320)[None, :, None] * np.ones((240, 1, 1))
    mask = _paint(img, curve, 9.0, ORANGE, gain=ramp)
    img[:, 150:190] *= 0.5  # a cast shadow across the cable
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    r = extract_centreline(mask, 32, start_hint=curve[0])
    assert r.ok
    assert colour_doubts(rgb, r.points, r.width_px) == []
    assert check_colours(rgb, r) is r
    # a black cable: judged by brightness only
    img = _frame(2)
    mask = _paint(img, curve, 9.0, (25, 25, 28))
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    assert colour_doubts(rgb, extract_centreline(mask, 32).points, 9.0) == []


def test_colour_check_refuses_bad_thresholds() -> None:
    for kw in ({"max_chroma": 0}, {"max_brightness_ratio": 1.0}, {"min_run_widths": -1}):
        with pytest.raises(ConfigError):
            ColourCheck(**kw)
    with pytest.raises(ConfigError):
        CentrelineTracker(32, pick_colour=lambda im: im[..., 0] > 0)  # not pixelwise
    with pytest.raises(ConfigError):
        CentrelineTracker(32, pick_colour=HSVSegmenter(), min_colour_fraction=0)


def _two_cables():
    img = _frame(3)
    a, b = _line((40, 60), (280, 70)), _line((40, 180), (280, 170))
    mask = _paint(img, a, 8.0, ORANGE) | _paint(img, b, 8.0, BLUE)
    return np.clip(img, 0, 255).astype(np.uint8), mask, a, b


def test_the_calibrated_colour_picks_the_cable_among_all_cables() -> None:
    rgb, mask, _a, b = _two_cables()
    orange = HSVSegmenter(min_blob_px=0, max_hole_px=0)
    cables = extract_centrelines(mask, 32)
    assert len(cables.cables) == 2
    fr = sorted(colour_fraction(rgb, c.points, c.width_px, orange) for c in cables.cables)
    assert fr[0] < 0.1 and fr[1] > 0.9
    # no hint: the one cable of the calibrated colour; without colour, nothing to go by
    p = pick_cable(cables, image=rgb, colour=orange)
    assert p is not None and p.ok and abs(np.mean(p.points[:, 1]) - 65) < 3, p.message
    assert "calibrated colour" in p.message
    assert pick_cable(cables) is None
    # a hint at the blue cable's end: the blue one is no candidate
    assert pick_cable(cables, start_hint=b[0], image=rgb, colour=orange) is None
    with pytest.raises(ConfigError):
        pick_cable(cables, start_hint=b[0], colour=orange)  # no image
    # the tracker: segmenter of every cable + the calibrated colour, no hint
    t = CentrelineTracker(32, _AllCables(mask), pick_colour=orange).update(rgb)
    assert t.ok and abs(np.mean(t.points[:, 1]) - 65) < 3, t.message
    # only the blue cable in view: its path is refused, not servoed
    only_blue = synth.render_tube(b, 8.0, mask.shape)
    t = CentrelineTracker(32, _AllCables(only_blue), b[0], pick_colour=orange).update(rgb)
    assert t.status is Status.LOW_CONFIDENCE and "calibrated colour" in t.message


def test_config_learned_with_a_colour_range_picks_by_it() -> None:
    cfg = PerceptionConfig(segmenter="learned", lower=(170, 110, 50), upper=(22, 255, 255))
    tr = cfg.make_tracker()
    assert isinstance(tr.pick_colour, HSVSegmenter) and tr.colour_check
    assert PerceptionConfig().make_tracker().pick_colour is None
    assert not PerceptionConfig().make_tracker().colour_check


def _cable(points, width=8.0, confidence=1.0):
    from shapeservo.perception.types import CentrelineResult

    p = np.asarray(points, float)
    length = float(np.hypot(*np.diff(p, axis=0).T).sum())
    return CentrelineResult(p, Status.OK, confidence, length, width)


def test_acquiring_a_doubtful_cable_among_several_is_refused() -> None:
    from shapeservo.perception import CablesResult

    a = _cable(_line((50, 50), (300, 60), 32), confidence=0.6)  # an end hidden in a crossing
    b = _cable(_line((50, 300), (300, 300), 32))
    cables = CablesResult((a, b), Status.OK, "2 cable(s)")
    p = pick_cable(cables, start_hint=(50, 50))
    assert p.status is Status.LOW_CONFIDENCE and "acquire_confidence" in p.message
    assert pick_cable(cables, start_hint=(50, 50), acquire_confidence=0.5).ok
    # tracking it (a previous frame): no acquisition check
    assert pick_cable(cables, previous=a.points).ok


def test_a_hint_many_widths_from_the_end_is_refused() -> None:
    curve = _line((100, 100), (400, 100))
    mask = synth.render_tube(curve, 4.0)
    # 60 px from the end: within max_hint_px (80) but 15 widths of a 4 px cable
    r = extract_centreline(mask, 32, start_hint=(40, 100))
    assert r.status is Status.LOW_CONFIDENCE and "max_hint_widths" in r.message
    assert extract_centreline(mask, 32, start_hint=(85, 100)).ok  # a click's precision
    off = ExtractorConfig(max_hint_widths=0.0)
    assert extract_centreline(mask, 32, start_hint=(40, 100), config=off).ok
    # among several cables
    other = synth.render_tube(_line((100, 300), (400, 300)), 4.0)
    cables = extract_centrelines(mask | other, 32)
    p = pick_cable(cables, start_hint=(40, 100))
    assert p.status is Status.LOW_CONFIDENCE and "hint_widths" in p.message
    assert pick_cable(cables, start_hint=(95, 100)).ok
    # the closed loop's hint only orients: no location check
    tr = CentrelineTracker(32, start_hint=(40, 100), hint_locates=False)
    assert tr.update(mask | other).ok


def test_a_thin_cable_broken_by_the_mask_is_chained_or_refused() -> None:
    from shapeservo.perception.metrics import evaluate

    # a 3 px cable the segmenter broke: a 30 px hole (10 widths, but 4 of 8 px) on its line
    a, b = _line((60, 100), (300, 100)), _line((330, 100), (560, 100))
    mask = synth.render_tube(a, 3.0) | synth.render_tube(b, 3.0)
    cables = extract_centrelines(mask, 32)
    assert len(cables.cables) == 2
    p = pick_cable(cables, start_hint=(60, 100), bridge=True)
    assert p.status is Status.GAP and 25 < p.gap_px < 35 and "2 pieces chained" in p.message
    assert evaluate(p.points, np.vstack([a, b]), 3.0).ordered
    # without bridging (the default): a piece of the cable, refused
    p = pick_cable(cables, start_hint=(60, 100))
    assert p.status is Status.LOW_CONFIDENCE and "only a piece" in p.message
    # a piece off the line (60 degrees away) is no continuation: refused, not chained
    c = _line((320, 110), (420, 283))
    cables = extract_centrelines(synth.render_tube(a, 3.0) | synth.render_tube(c, 3.0), 32)
    p = pick_cable(cables, start_hint=(60, 100), bridge=True)
    assert p.status is Status.LOW_CONFIDENCE and "only a piece" in p.message
    # two pieces about as near on its line: which one continues it is unclear
    d = _line((325, 92), (560, 60))
    m = synth.render_tube(a, 3.0) | synth.render_tube(b, 3.0) | synth.render_tube(d, 3.0)
    p = pick_cable(extract_centrelines(m, 32), start_hint=(60, 100), bridge=True)
    assert p.status is Status.LOW_CONFIDENCE and "only a piece" in p.message
    # the tracker bridges on a mask of every cable (a first frame)
    rgb = np.full((*mask.shape, 3), 120, np.uint8)
    rgb[synth.render_tube(_line((60, 100), (560, 100)), 3.0)] = synth.ORANGE
    t = CentrelineTracker(32, _AllCables(mask), (60, 100)).update(rgb)
    assert t.status is Status.GAP and "pieces" in t.message, t.message


def test_a_convolutional_segmenter_sees_only_the_crop() -> None:
    seen = []

    class Conv:
        crops = True

        def __call__(self, rgb):
            seen.append(rgb.shape)
            return rgb[..., 0] > 100

    frame = np.zeros((100, 120, 3), np.uint8)
    frame[40:50, 30:90] = 200
    m = segment_region(Conv(), frame, (20, 30, 100, 60))
    assert seen == [(30, 80, 3)] and m.shape == (30, 80) and m[10:20, 10:70].all()
    seen.clear()
    Conv.crops = False
    segment_region(Conv(), frame, (20, 30, 100, 60))
    assert seen == [(100, 120, 3)]


def test_a_cable_whose_mask_goes_on_in_specks_is_only_a_piece() -> None:
    from shapeservo.perception.multi import loose_beyond

    a = _line((60, 100), (300, 100))
    mask = synth.render_tube(a, 4.0)
    rgb = np.full((*mask.shape, 3), 120, np.uint8)
    rgb[mask] = synth.ORANGE

    def track(m):
        return CentrelineTracker(32, _AllCables(m), (60, 100), colour_check=False).update(rgb)

    assert track(mask).ok
    # the segmenter lost the rest of a thin cable but for specks too small to keep
    broken = mask.copy()
    for x in range(310, 420, 10):
        broken[98:102, x : x + 4] = True
    r = track(broken)
    assert r.status is Status.LOW_CONFIDENCE and "goes on past its far end" in r.message
    assert loose_beyond(mask, r.points, 4.0) is None
    # specks off to the side (not ahead of the end) are clutter, not the cable
    side = mask.copy()
    for y in range(130, 240, 10):
        side[y : y + 4, 200:204] = True
    assert track(side).ok
    # a colour range's mask (pieces of its own cable cut by others) is not judged so
    assert CentrelineTracker(32, start_hint=(60, 100)).update(broken).ok


def test_colour_fraction_uses_the_range_not_its_clean_up() -> None:
    rgb, _mask, a, _b = _two_cables()
    cleaning = HSVSegmenter(min_blob_px=30, max_hole_px=64, open_px=1)
    assert colour_fraction(rgb, a, 8.0, cleaning) > 0.9


def test_a_path_stopping_where_the_cable_goes_on_in_the_image_is_refused() -> None:
    img = _frame(4)
    curve = _line((30, 120), (290, 120))
    _paint(img, curve, 5.0, ORANGE)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    lost = synth.render_tube(curve[: int(0.6 * len(curve))], 5.0, img.shape[:2])
    r = CentrelineTracker(32, _AllCables(lost), (30, 120)).update(rgb)
    assert r.status is Status.LOW_CONFIDENCE and "goes on" in r.message and "far end" in r.message
    # the whole cable in the mask: ok
    whole = synth.render_tube(curve, 5.0, img.shape[:2])
    assert CentrelineTracker(32, _AllCables(whole), (30, 120)).update(rgb).ok
    # a blob of the cable's colour past its real end is no cable going on
    img2 = img.copy()
    img2[100:140, 296:316] = ORANGE
    rgb2 = np.clip(img2, 0, 255).astype(np.uint8)
    assert CentrelineTracker(32, _AllCables(whole), (30, 120)).update(rgb2).ok
    # ... nor a cable running off the frame
    off = _frame(5)
    edge = _line((30, 120), (319.5, 120))
    _paint(off, edge, 5.0, ORANGE)
    m = synth.render_tube(edge, 5.0, off.shape[:2])
    rgb3 = np.clip(off, 0, 255).astype(np.uint8)
    assert CentrelineTracker(32, _AllCables(m), (30, 120)).update(rgb3).ok
    with pytest.raises(ConfigError):
        ColourCheck(beyond_widths=-1)


def test_pick_cable_refuses_bad_settings_at_the_door() -> None:
    rgb, mask, _a, _b = _two_cables()
    cables = extract_centrelines(mask, 32)
    for kw in (
        {"acquire_confidence": 1.5},
        {"acquire_confidence": float("nan")},
        {"hint_widths": -1.0},
        {"hint_widths": float("inf")},
        {"min_colour_fraction": 0.0},
        {"min_colour_fraction": True},
        {"colour": "orange"},
    ):
        with pytest.raises(ConfigError):
            pick_cable(cables, start_hint=(40, 60), image=rgb, **kw)
    with pytest.raises(ConfigError):
        ExtractorConfig(max_hint_widths=-1.0)
    # a path that cannot be judged (NaN, too short) raises no doubt
    assert colour_doubts(rgb, np.full((8, 2), np.nan), 8.0) == []
    assert colour_doubts(rgb, np.array([[10.0, 10.0], [11.0, 10.0]]), 8.0) == []


@pytest.mark.parametrize("width", [3.5, 5.0, 8.0])
def test_a_bending_cable_the_mask_lost_is_followed_in_the_image(width: float) -> None:
    # the image shows the cable bending on past where the mask stops (a thin cable the
    # network lost): followed as a tube from the path's end, it is a doubt; its real end
    # is not (the desk past it), however the cable bends before it
    img = _frame(6)
    ang = np.linspace(0.0, 1.6, 600)
    curve = np.column_stack([160 + 110 * np.sin(ang), 210 - 110 * np.cos(ang) - 60])
    curve = np.vstack([_line((30, 40), (160, 40), 300), curve[1:]])
    _paint(img, curve, width, ORANGE)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    lost = synth.render_tube(curve[: int(0.6 * len(curve))], width, img.shape[:2])
    r = CentrelineTracker(32, _AllCables(lost), (30, 40)).update(rgb)
    assert r.status is Status.LOW_CONFIDENCE and "goes on" in r.message and "far end" in r.message
    whole = synth.render_tube(curve, width, img.shape[:2])
    assert CentrelineTracker(32, _AllCables(whole), (30, 40)).update(rgb).ok


def test_a_piece_dropped_near_an_end_is_judged_on_masks_of_every_cable_only() -> None:
    # a mask of every cable that lost a stretch: the far piece is left out as clutter
    img = _frame(7)
    a, b = _line((30, 120), (220, 120)), _line((245, 120), (275, 120), 50)
    _paint(img, _line((30, 120), (275, 120)), 6.0, ORANGE)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    mask = synth.render_tube(a, 6.0, img.shape[:2]) | synth.render_tube(b, 6.0, img.shape[:2])
    r = CentrelineTracker(32, _AllCables(mask), (30, 120), colour_check=False).update(rgb)
    # (the single path leaves the piece out as clutter; among several cables it is too short
    # to keep, and the mask goes on past the end)
    assert r.status is Status.LOW_CONFIDENCE
    assert "left out as clutter" in r.message or "mask goes on past its far end" in r.message
    # a colour range's mask of one cable is cut wherever another crosses on top: not judged
    assert CentrelineTracker(32, lambda im: mask, (30, 120)).update(rgb).ok
