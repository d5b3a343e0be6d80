"""Randomised desk scenes (training and validation data of the learned segmenter)."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import synth
from shapeservo.perception.desk import desk_scene


def test_a_scene_is_an_image_with_the_mask_of_its_cables() -> None:
    sc = desk_scene(np.random.default_rng(0), (120, 160), n_cables=3)
    assert sc.rgb.shape == (120, 160, 3) and sc.rgb.dtype == np.uint8
    assert sc.mask.shape == (120, 160) and sc.mask.dtype == np.bool_
    assert len(sc.centrelines) == len(sc.widths) <= 3
    assert sc.mask.any()
    # each visible cable pixel lies within half a width of some centreline
    ys, xs = np.nonzero(sc.mask)
    q = np.stack([xs, ys], axis=1).astype(float)
    d = np.full(len(q), np.inf)
    for c, w in zip(sc.centrelines, sc.widths, strict=True):
        dc = np.min(np.hypot(*(q[:, None, :] - c[None, ::2, :]).transpose(2, 0, 1)), axis=1)
        d = np.minimum(d, dc - w / 2)
    assert d.max() < 1.5


def test_scenes_are_reproducible_and_differ() -> None:
    a = desk_scene(np.random.default_rng(4), (64, 96))
    b = desk_scene(np.random.default_rng(4), (64, 96))
    c = desk_scene(np.random.default_rng(5), (64, 96))
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.mask, b.mask)
    assert not np.array_equal(a.rgb, c.rgb)


def test_no_cable_means_an_empty_mask() -> None:
    assert not desk_scene(np.random.default_rng(1), (64, 64), n_cables=0).mask.any()


def test_bad_arguments_are_refused() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="shape"):
        desk_scene(rng, (10, 64))
    with pytest.raises(ConfigError, match="width_range"):
        desk_scene(rng, (64, 64), width_range=(5.0, 2.0))
    with pytest.raises(ConfigError, match="n_cables"):
        desk_scene(rng, (64, 64), n_cables=-1)


def test_the_clutter_scene_keeps_its_cable_whole_and_on_top() -> None:
    rng = np.random.default_rng(9)
    for _ in range(3):
        sc = synth.make_scene(rng, "clutter")
        assert sc.kind == "clutter" and sc.colour == "orange"
        tube = synth.render_tube(sc.centreline, sc.width - 2)
        # the cable is drawn last: its core is orange-ish (red channel dominant) everywhere
        core = sc.rgb[tube].astype(int)
        assert np.mean(core[:, 0] > core[:, 2]) > 0.7
