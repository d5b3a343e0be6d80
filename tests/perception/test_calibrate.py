"""Calibration that learns the cable and never writes a range that leaks (issue 20 item 1)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import synth
from shapeservo.perception.calibrate import CalibrationRefused, learn_colour_range
from shapeservo.perception.config import PerceptionConfig

GREEN = (40, 160, 60)


def _scene(seed: int = 1, colour=GREEN):
    c = synth.make_case(np.random.default_rng(seed), "smooth", 9.0)
    rgb, mask = synth.rgb_scene(c.centreline, 9.0, colour, seed)
    return rgb, mask, c.centreline


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _mid(curve: np.ndarray) -> tuple[int, int]:
    x, y = curve[len(curve) // 2]
    return int(x), int(y)


@pytest.mark.parametrize("space", ["auto", "hsv", "lab"])
def test_a_point_on_the_cable_is_enough(space: str) -> None:
    rgb, mask, curve = _scene(1)
    lower, upper, rep = learn_colour_range(rgb, space=space, point=_mid(curve))
    seg = PerceptionConfig().with_colour(rep["space"], lower, upper).make_segmenter()
    assert _iou(seg(rgb), mask) > 0.85, rep
    assert rep["image_fraction"] < 0.05 and rep["border_leak"] < 0.1


def test_a_grey_frame_is_refused() -> None:
    rng = np.random.default_rng(0)
    grey = np.clip(128 + rng.normal(0, 6, (480, 640, 1)), 0, 255).astype(np.uint8)
    grey = np.repeat(grey, 3, axis=2)
    with pytest.raises(ConfigError):
        learn_colour_range(grey, (200, 200, 60, 60), "auto")
    with pytest.raises(ConfigError):
        learn_colour_range(grey, space="auto", point=(230, 230))


def test_a_range_holding_much_of_the_image_is_refused() -> None:
    # the cable's colour also covers the left half of the desk: any range keeping the
    # cable keeps that half too
    rgb, mask, curve = _scene(2)
    cable_rgb = np.median(rgb[mask], axis=0).astype(np.uint8)
    x, y = _mid(curve)
    if x >= 320:  # paint the half away from the box
        rgb[:, : x - 60] = cable_rgb
    else:
        rgb[:, x + 60 :] = cable_rgb
    with pytest.raises(CalibrationRefused, match="of the image") as exc:
        learn_colour_range(rgb, (x - 30, y - 30, 60, 60), "auto")
    assert "--point" in str(exc.value) and exc.value.candidate is not None


def test_a_shadow_band_beside_the_cable_stays_out() -> None:
    # a soft shadow band beside the cable is rarer on the box's border than the desk: the
    # cable under the box's centre is still the one learned
    rgb, mask, curve = _scene(3)
    shadow = cv2.dilate(mask.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool) & ~mask
    shadow &= np.roll(mask, 8, axis=1) | np.roll(mask, 5, axis=0)
    rgb[shadow] = (rgb[shadow] * 0.55).astype(np.uint8)
    x, y = _mid(curve)
    lower, upper, rep = learn_colour_range(rgb, (x - 30, y - 30, 60, 60), "auto")
    seg = PerceptionConfig().with_colour(rep["space"], lower, upper).make_segmenter()
    m = seg(rgb)
    assert _iou(m, mask) > 0.8 and (m & shadow).sum() < 0.1 * shadow.sum()


def test_calibrate_cli_point_refusal_and_preview(tmp_path: Path, capsys) -> None:
    from shapeservo.cli import main

    rgb, _, curve = _scene(5)
    img = tmp_path / "sample.png"
    cv2.imwrite(str(img), rgb[..., ::-1])
    out = tmp_path / "c.toml"
    x, y = _mid(curve)
    args = ["perception", "calibrate", str(img), "--out", str(out)]
    assert main([*args, "--point", f"{x},{y}", "--preview", str(tmp_path / "p.png")]) == 0
    assert out.is_file() and (tmp_path / "p.png").is_file()
    assert "--point" in out.read_text()
    grey = np.full((120, 160, 3), 128, np.uint8)
    grey[::2] = 131
    cv2.imwrite(str(img), grey)
    out2 = tmp_path / "grey.toml"
    code = main(["perception", "calibrate", str(img), "--out", str(out2), "--roi", "40,30,60,60"])
    assert code == 2 and not out2.exists()
    assert "error" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # one or the other, refused by the parser
        main([*args, "--point", "5,5", "--roi", "0,0,20,20"])
    assert exc.value.code == 2
