"""The [perception] section: segmenters you set or learn, and the run configuration."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import cv2
import numpy as np
import pytest

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception import Status, synth
from shapeservo.perception.config import PerceptionConfig, learn_colour_range, read_image
from shapeservo.perception.segment import (
    BackgroundSegmenter,
    HSVSegmenter,
    LabSegmenter,
    load_segmenter,
    segment_region,
)

GREEN = (40, 160, 60)


def _green(seed: int = 0):
    c = synth.make_case(np.random.default_rng(seed), "smooth", 9.0)
    rgb, mask = synth.rgb_scene(c.centreline, 9.0, GREEN, seed)
    return rgb, mask, c.centreline


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _roi_on(curve: np.ndarray, size: int = 60) -> tuple[int, int, int, int]:
    x, y = curve[len(curve) // 2]
    return int(x) - size // 2, int(y) - size // 2, size, size


@pytest.mark.parametrize("space", ["hsv", "lab"])
def test_learned_range_segments_a_green_cable(space: str) -> None:
    rgb, mask, curve = _green(1)
    lower, upper, rep = learn_colour_range(rgb, _roi_on(curve), space)
    assert rep["recall"] > 0.95
    seg = (HSVSegmenter if space == "hsv" else LabSegmenter)(lower, upper)
    assert _iou(seg(rgb), mask) > 0.9
    # the default (orange) range sees nothing of it
    assert HSVSegmenter()(rgb).sum() < 50


def test_learned_range_wraps_through_red() -> None:
    c = synth.make_case(np.random.default_rng(4), "smooth", 9.0)
    rgb, mask = synth.rgb_scene(c.centreline, 9.0, (200, 20, 30), 4)  # crimson: hue ~178
    rgb[mask & (np.arange(640)[None, :] % 2 == 0)] = (200, 30, 15)  # and hue ~3
    lower, upper, _ = learn_colour_range(rgb, _roi_on(c.centreline), "hsv")
    assert lower[0] > upper[0]  # wraps
    assert _iou(HSVSegmenter(lower, upper, 0, 0)(rgb), mask) > 0.9


def test_calibrate_needs_a_region_that_stands_out() -> None:
    flat = np.full((100, 100, 3), 120, np.uint8)
    with pytest.raises(ConfigError, match="stands out"):
        learn_colour_range(flat, (10, 10, 40, 40))
    with pytest.raises(ConfigError, match="roi"):
        learn_colour_range(flat, (90, 90, 40, 40))
    with pytest.raises(ConfigError, match="space"):
        learn_colour_range(flat, (10, 10, 40, 40), "rgb")


def test_background_subtraction_and_regions() -> None:
    rgb, mask, _ = _green(2)
    bg = rgb.copy()
    bg[mask] = synth.rgb_scene(np.array([[0.0, 0.0], [1.0, 0.0]]), 1.0, GREEN, 2)[0][mask]
    seg = BackgroundSegmenter(bg, threshold=40)
    assert _iou(seg(rgb), mask) > 0.9
    box = (100, 50, 400, 300)
    assert np.array_equal(segment_region(seg, rgb, box), seg(rgb)[50:300, 100:400])
    with pytest.raises(ShapeError, match="background"):
        seg.segment_roi(rgb[:10, :10], (635, 475))
    with pytest.raises(ConfigError, match="threshold"):
        BackgroundSegmenter(bg, threshold=300)


def test_user_segmenter_from_module_function(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "my_seg.py").write_text(
        textwrap.dedent(
            """
            import numpy as np
            def green(rgb):
                return (rgb[..., 1].astype(int) - rgb[..., 0] > 60).astype(np.uint8)
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    rgb, mask, curve = _green(3)
    cfg = PerceptionConfig(segmenter="my_seg:green")
    assert _iou(cfg.make_segmenter()(rgb), mask) > 0.8  # (misses the cable's highlight)
    tr = cfg.make_tracker(32, curve[0])
    assert tr.update(rgb).ok
    with pytest.raises(ConfigError, match="import"):
        load_segmenter("no_such_module_xyz:f")
    with pytest.raises(ConfigError, match="callable"):
        load_segmenter("my_seg:nothing")
    with pytest.raises(ConfigError, match="module:function"):
        PerceptionConfig(segmenter="my_seg").make_segmenter()
    sys.modules.pop("my_seg", None)


def test_config_validation_and_round_trip() -> None:
    with pytest.raises(ConfigError, match="segmenter"):
        PerceptionConfig(segmenter="magic")
    with pytest.raises(ConfigError, match="lab"):
        PerceptionConfig(segmenter="lab")
    with pytest.raises(ConfigError, match="together"):
        PerceptionConfig(lower=(1, 2, 3))
    with pytest.raises(ConfigError, match="background"):
        PerceptionConfig(segmenter="background")
    with pytest.raises(ConfigError, match="h in 0"):
        PerceptionConfig(lower=(200, 0, 0), upper=(10, 255, 255))
    with pytest.raises(ConfigError, match="unknown key"):
        PerceptionConfig.from_dict({"colour": "green"})
    with pytest.raises(ConfigError, match="min_confidence"):
        PerceptionConfig.from_dict({"min_confidence": 2.0})
    c = PerceptionConfig.from_dict(
        {
            "segmenter": "lab",
            "lower": [0, 0, 0],
            "upper": [255, 120, 255],
            "min_length_px": 50.0,
            "roi_margin_px": 0,
        }
    )
    assert c.extractor.min_length_px == 50.0 and c.lower == (0, 0, 0)
    assert PerceptionConfig.from_dict(c.to_dict()) == c
    import tomllib

    assert PerceptionConfig.from_dict(tomllib.loads(c.to_toml())["perception"]) == c


def test_run_config_has_a_perception_section(tmp_path: Path) -> None:
    from shapeservo.experiments.config import RunConfig, load_config

    p = tmp_path / "run.toml"
    p.write_text('[perception]\nsegmenter = "lab"\nlower = [0, 0, 0]\nupper = [255, 120, 255]\n')
    cfg = load_config(p)
    assert cfg.perception.segmenter == "lab" and isinstance(
        cfg.perception.make_segmenter(), LabSegmenter
    )
    assert RunConfig.from_dict(cfg.to_dict()).perception == cfg.perception
    p.write_text("[perception]\nmin_confidence = -1\n")
    with pytest.raises(ConfigError, match="min_confidence"):
        load_config(p)


def test_calibrate_cli_writes_a_usable_config(tmp_path: Path, capsys) -> None:
    from shapeservo.cli import main
    from shapeservo.experiments.config import load_config

    rgb, mask, curve = _green(5)
    img = tmp_path / "sample.png"
    cv2.imwrite(str(img), rgb[..., ::-1])
    out = tmp_path / "green.toml"
    x, y, w, h = _roi_on(curve)
    assert (
        main(
            [
                "perception",
                "calibrate",
                str(img),
                "--roi",
                f"{x},{y},{w},{h}",
                "--out",
                str(out),
                "--preview",
                str(tmp_path / "p.png"),
            ]
        )
        == 0
    )
    assert "wrote" in capsys.readouterr().out
    cfg = load_config(out).perception
    assert _iou(cfg.make_segmenter()(read_image(img)), mask) > 0.9
    assert (
        main(
            [
                "perception",
                "calibrate",
                str(tmp_path / "none.png"),
                "--roi",
                "0,0,9,9",
                "--out",
                str(out),
            ]
        )
        == 2
    )


def test_image_perception_takes_the_segmenter() -> None:
    from shapeservo.loop import ImagePerception

    rgb, mask, curve = _green(6)
    assert ImagePerception(32, curve[0])(rgb, None).status == "no_object"
    lower, upper, _ = learn_colour_range(rgb, _roi_on(curve))
    cfg = PerceptionConfig().with_colour("hsv", lower, upper)
    m = ImagePerception(32, curve[0], perception=cfg)(rgb, None)
    assert m.status == "ok" and m.centreline is not None
    m2 = ImagePerception(32, curve[0], segmenter=lambda im: mask)(rgb, None)
    assert m2.status == "ok"

    def broken(im):
        raise RecursionError("deep")

    m3 = ImagePerception(32, curve[0], segmenter=broken)(rgb, None)
    assert m3.centreline is None and m3.status == "bad_input"
    assert Status.BAD_INPUT.value == "bad_input"
