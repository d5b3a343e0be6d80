"""The generator: masks match their ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import synth
from shapeservo.perception.metrics import evaluate, point_to_curve


@pytest.mark.parametrize(
    "kind, n_cross", [("smooth", 0), ("loop", 1), ("shallow", 1), ("double", 2)]
)
def test_kinds_have_their_crossings(kind: str, n_cross: int) -> None:
    rng = np.random.default_rng(1)
    c = synth.make_case(rng, kind, 9.0)
    assert c.mask.shape == (480, 640) and c.mask.dtype == np.bool_
    assert c.n_crossings == n_cross
    if kind == "shallow":
        assert 8.0 <= c.crossing_angles_deg[0] <= 32.0
    if kind in ("loop", "double"):
        assert all(a >= 30.0 for a in c.crossing_angles_deg)


def test_mask_is_the_tube_around_the_curve() -> None:
    rng = np.random.default_rng(2)
    c = synth.make_case(rng, "smooth", 7.0)
    ys, xs = np.nonzero(c.mask)
    d = point_to_curve(np.stack([xs, ys], 1).astype(float), c.centreline)
    assert d.max() <= 3.5 + 1e-9
    # and every pixel within the tube is set
    bg_y, bg_x = np.nonzero(~c.mask)
    sel = (abs(bg_x - c.centreline[100, 0]) < 20) & (abs(bg_y - c.centreline[100, 1]) < 20)
    d_bg = point_to_curve(np.stack([bg_x[sel], bg_y[sel]], 1).astype(float), c.centreline)
    assert d_bg.min() > 3.5


def test_seeded_generator_is_deterministic() -> None:
    a = synth.make_case(np.random.default_rng(7), "loop")
    b = synth.make_case(np.random.default_rng(7), "loop")
    assert np.array_equal(a.mask, b.mask) and np.array_equal(a.centreline, b.centreline)


def test_occlusion_cuts_the_mask() -> None:
    import cv2

    c = synth.make_case(np.random.default_rng(3), "smooth", 6.0, occlusion=30.0)
    n, _ = cv2.connectedComponents(c.mask.astype(np.uint8))
    assert c.occluded and n - 1 == 2


def test_unknown_kind_is_refused() -> None:
    with pytest.raises(ConfigError, match="kind must be one of"):
        synth.random_curve(np.random.default_rng(0), "spiral")


def test_metric_detects_reversal_and_jumps() -> None:
    c = synth.make_case(np.random.default_rng(4), "smooth", 5.0)
    idx = np.linspace(0, len(c.centreline) - 1, 32).astype(int)
    good = c.centreline[idx]
    assert evaluate(good, c.centreline, 5.0).ordered
    assert evaluate(good, c.centreline, 5.0).mean_error_px < 1e-9
    assert not evaluate(good[::-1], c.centreline, 5.0).ordered
    jumped = good.copy()
    jumped[10:20] = jumped[10:20][::-1]
    assert not evaluate(jumped, c.centreline, 5.0).ordered
    assert not evaluate(good[:20], c.centreline, 5.0).ordered  # truncated
    assert not evaluate(np.full((32, 2), np.nan), c.centreline, 5.0).ordered
