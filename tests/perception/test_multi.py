"""Several cables in one mask: each ordered, the manipulated one picked and followed."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import (
    CentrelineTracker,
    Status,
    extract_centreline,
    extract_centrelines,
    pick_cable,
    synth,
)
from shapeservo.perception.metrics import evaluate


def _best(cables, truth, width):
    out = None
    for c in cables:
        for p in (c.points, c.points[::-1]):
            a = evaluate(p, truth, width)
            if out is None or (a.ordered, -a.mean_error_px) > (out.ordered, -out.mean_error_px):
                out = a
    return out


@pytest.mark.parametrize("n", [2, 4, 6])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_cable_ordered(n: int, seed: int) -> None:
    c = synth.make_multi(np.random.default_rng(100 * n + seed), n)
    r = extract_centrelines(c.mask, 32)
    assert r.status is Status.OK and len(r.cables) == n, r.message
    for truth in c.centrelines:
        a = _best(r.cables, truth, c.width)
        assert a.ordered and a.mean_error_px < 0.5
    assert all(x.has_points and np.isfinite(x.points).all() for x in r.cables)


def test_a_single_mask_gives_the_same_cable() -> None:
    c = synth.make_case(np.random.default_rng(3), "loop", 8.0)
    r = extract_centrelines(c.mask)
    assert len(r.cables) == 1 and r.cables[0].n_crossings == 1
    assert _best(r.cables, c.centreline, 8.0).ordered


def test_crossing_cables_are_separated_not_merged() -> None:
    m = np.zeros((480, 640), np.uint8)
    cv2.line(m, (100, 100), (500, 400), 1, 7)
    cv2.line(m, (100, 400), (500, 100), 1, 7)
    assert extract_centreline(m).status is not Status.OK
    r = extract_centrelines(m)
    assert len(r.cables) == 2 and all(x.ok for x in r.cables)
    for x in r.cables:  # each one straight, end to end
        assert abs(x.length_px - np.hypot(400, 300)) < 8.0


def test_pick_by_hint_then_previous() -> None:
    c = synth.make_multi(np.random.default_rng(7), 3)
    r = extract_centrelines(c.mask)
    for truth in c.centrelines:
        p = pick_cable(r, start_hint=truth[-1] + 3.0)
        assert p is not None and evaluate(p.points, truth[::-1], c.width).ordered
        assert "hint" in p.message
        q = pick_cable(r, start_hint=(0.0, 0.0), previous=p.points + 2.0)
        assert q is not None and np.allclose(q.points, p.points) and "previous" in q.message
    assert pick_cable(r, start_hint=(-500.0, -500.0)) is None
    assert pick_cable(r) is None


def test_tracker_follows_the_manipulated_cable_among_others() -> None:
    rng = np.random.default_rng(12)
    c = synth.make_multi(rng, 3)
    mine = c.centrelines[1]
    tr = CentrelineTracker(32, start_hint=mine[0])
    whole = CentrelineTracker(32, start_hint=mine[0], roi_margin_px=0.0)
    for k in range(4):  # the manipulated cable moves, the others stay
        cur = mine + np.array([1.5 * k, -1.0 * k])
        mask = synth.render_tube(cur, c.width)
        for i, other in enumerate(c.centrelines):
            if i != 1:
                mask |= synth.render_tube(other, c.width)
        r = tr.update(mask)
        assert r.status is Status.OK, r.message
        assert evaluate(r.points, cur, c.width).ordered
        # in the region of interest (other cables cut at its border) about as in the whole
        # frame (a crossing with a cut branch has slightly different anchors)
        assert np.max(np.hypot(*(r.points - whole.update(mask).points).T)) < 0.5
    off = CentrelineTracker(32, start_hint=mine[0], several_cables=False)
    assert off.update(mask).status is not Status.OK


def test_multi_hostile_and_bad_arguments() -> None:
    noise = np.random.default_rng(2).random((480, 640)) < 0.5
    r = extract_centrelines(noise)
    assert r.status is Status.BAD_INPUT and r.cables == ()
    assert extract_centrelines(np.zeros((20, 20), bool)).status is Status.NO_OBJECT
    with pytest.raises(ShapeError):
        extract_centrelines(np.zeros((20, 20), float))
    with pytest.raises(ConfigError):
        extract_centrelines(np.zeros((20, 20), bool), n_points=1)
    with pytest.raises(ConfigError, match="n_cables"):
        synth.make_multi(np.random.default_rng(0), 0)


def test_touching_pairs_mostly_separated() -> None:
    rng = np.random.default_rng(21)
    ordered = []
    for n in (2, 3, 4):
        for _ in range(3):
            c = synth.make_multi(rng, n, touching=True)
            assert c.n_touching == 1
            r = extract_centrelines(c.mask)
            ordered += [_best(r.cables, t, c.width).ordered for t in c.centrelines]
    assert np.mean(ordered) >= 0.75  # benchmark: ~89 % (docs/perception.md)
    with pytest.raises(ConfigError, match="touching"):
        synth.make_multi(rng, 1, touching=True)
