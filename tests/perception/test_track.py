"""`shapeservo track` on an image folder and a video; the tracker's region of interest."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from shapeservo.cameras import open_source
from shapeservo.errors import ConfigError
from shapeservo.perception import CentrelineTracker, HSVSegmenter, Status, synth
from shapeservo.perception.track import track

ORANGE = (242, 89, 25)


def _moving(n: int = 6, seed: int = 11):
    curve, _ = synth.random_curve(np.random.default_rng(seed), "smooth", 8.0)
    for k in range(n):
        cur = curve + np.array([2.0 * k, 1.0 * k])
        yield synth.rgb_scene(cur, 8.0, ORANGE, seed + k)[0], cur


def test_track_an_image_folder(tmp_path: Path, capsys) -> None:
    from shapeservo.cli import main

    frames = list(_moving())
    src = tmp_path / "frames"
    src.mkdir()
    for i, (rgb, _) in enumerate(frames):
        cv2.imwrite(str(src / f"{i:03d}.png"), rgb[..., ::-1])
    blank = np.full_like(frames[0][0], 128)
    cv2.imwrite(str(src / "999.png"), blank)  # a frame without the cable
    x, y = frames[0][1][0]
    out = tmp_path / "out"
    argv = [
        "track",
        str(src),
        "--out",
        str(out),
        "--no-progress",
        "--start-hint",
        f"{x:.0f},{y:.0f}",
    ]
    assert main(argv) == 0
    assert "usable" in capsys.readouterr().out
    t = pd.read_csv(out / "track.csv")
    assert list(t["frame"]) == list(range(len(frames) + 1))
    assert {"t", "status", "confidence", "usable", "message"} <= set(t.columns)
    assert (t["status"][:-1] == "ok").all() and t["status"].iloc[-1] == "no_object"
    z = np.load(out / "centrelines.npz")
    assert z["points"].shape == (len(frames) + 1, 32, 2) and np.isnan(z["points"][-1]).all()
    for p, (_, curve) in zip(z["points"], frames, strict=False):
        assert np.hypot(*(p[0] - curve[0])) < 4.0  # gripper end first, every frame
    video = next(out.glob("overlay.*"))
    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames) + 1
    cap.release()


def test_track_a_video_with_max_frames(tmp_path: Path) -> None:
    frames = list(_moving(5))
    path = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    for rgb, _ in frames:
        vw.write(rgb[..., ::-1])
    vw.release()
    t = track(str(path), tmp_path / "o", max_frames=3, overlay=False, progress=False)
    assert len(t) == 3 and (t["status"] == "ok").all()
    assert np.allclose(np.diff(t["t"]), 0.1, atol=0.02)


def test_bad_sources_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a camera source"):
        open_source(str(tmp_path / "missing.mp4"))
    with pytest.raises(ConfigError, match="no images"):
        open_source(str(tmp_path))
    with pytest.raises(ConfigError, match="max_frames"):
        track(str(tmp_path), tmp_path / "o", max_frames=0)


def test_region_of_interest_matches_the_whole_frame_and_falls_back() -> None:
    frames = list(_moving(6))
    hint = frames[0][1][0]
    fast = CentrelineTracker(32, start_hint=hint)  # roi_margin_px = 30
    whole = CentrelineTracker(32, start_hint=hint, roi_margin_px=0.0)
    for rgb, _ in frames:
        a, b = fast.update(rgb), whole.update(rgb)
        assert a.ok and b.ok
        assert np.array_equal(a.points, b.points)  # bit-identical
    # the cable jumps far out of the region: the whole frame is searched again
    rgb = frames[0][0]
    shifted = np.roll(rgb, 120, axis=0)
    r = fast.update(shifted)
    assert r.has_points and np.median(r.points[:, 1] - whole.update(shifted).points[:, 1]) == 0.0


def test_clutter_far_from_the_cable_is_ignored_in_rgb() -> None:
    rgb, curve = next(_moving(1))
    tr = CentrelineTracker(
        32, start_hint=curve[0], segmenter=HSVSegmenter(min_blob_px=0, max_hole_px=0)
    )
    far = [
        p
        for p in [(15, 15), (615, 15), (15, 455), (615, 455)]
        if np.min(np.hypot(*(curve - p).T)) > 150
    ]
    for x, y in far:
        rgb[y : y + 7, x : x + 8] = ORANGE  # red-orange specks elsewhere on the table
    r = tr.update(rgb)
    assert r.status is Status.OK, r.message
