"""The real-photograph evaluation: its scoring on known cases, and a few real photographs.

The photographs (mBEST, GPL-3.0) are read from ``../shared`` where it exists; those tests
skip cleanly elsewhere (as on a user's machine).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from shapeservo.errors import ConfigError
from shapeservo.perception import Status, extract_centreline, synth
from shapeservo.perception import real_eval as rev
from shapeservo.perception.multi import extract_centrelines, pick_cable

MBEST = Path(__file__).parents[2] / ".." / "shared" / "data" / "real-cables" / "mbest"


def _two_cables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.linspace((60, 100), (580, 120), 300)
    b = np.linspace((80, 380), (560, 330), 300)
    labels = np.zeros((480, 640), np.uint8)
    labels[synth.render_tube(a, 8.0)] = 1
    labels[synth.render_tube(b, 8.0)] = 2
    return labels, a, b


def test_classify_right_wrong_and_refused() -> None:
    labels, a, _ = _two_cables()
    t = rev.truth_of(labels, 1)
    assert 7.0 < t.width < 9.5
    r = extract_centreline(labels == 1, 32)
    assert rev.classify(r, t)[0] == "right"
    other = extract_centreline(labels == 2, 32)
    assert rev.classify(other, t)[0] == "usable but wrong"
    half = extract_centreline(synth.render_tube(a[:200], 8.0), 32)
    assert rev.classify(half, t)[0] == "near miss"
    assert rev.classify(replace(r, status=Status.LOW_CONFIDENCE), t)[0] == "refused"
    assert rev.classify(None, t)[0] == "refused"


def test_box_lies_on_the_cable_away_from_the_other() -> None:
    labels, _, _ = _two_cables()
    x, y, w, h = rev.box_on_cable(labels, 1)
    assert (w, h) == (60, 60)
    assert (labels[y : y + h, x : x + w] == 1).any()
    assert not (labels[y : y + h, x : x + w] == 2).any()


def test_oracle_run_on_generated_labels() -> None:
    labels, _, _ = _two_cables()
    photo = rev.Photo("gen/0", np.zeros((480, 640, 3), np.uint8), labels)
    rows = rev.run_photo(photo, rev.oracle_all_cables, hint=True)
    assert [r["outcome"] for r in rows] == ["right", "right"], rows


def test_a_piece_of_a_cable_cut_by_a_crossing_is_not_ok() -> None:
    # the cable's colour mask is cut where another crosses on top: picking the piece at
    # the hint is only part of the cable
    a = np.linspace((60, 240), (580, 240), 400)
    m = synth.render_tube(a, 8.0)
    m[:, 300:316] = False
    cs = extract_centrelines(m)
    assert len(cs.cables) == 2
    p = pick_cable(cs, start_hint=a[0])
    assert p is not None and p.status is Status.LOW_CONFIDENCE and "piece" in p.message
    # bridged across the cut (on its line, same width): the whole cable, as a gap
    p = pick_cable(cs, start_hint=a[0], bridge=True)
    assert p.status is Status.GAP and 15 < p.gap_px < 30
    assert np.hypot(*(p.points[-1] - a[-1])) < 8.0


def test_no_data_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no photographs"):
        next(rev.iter_photos(tmp_path))


@pytest.mark.skipif(not MBEST.is_dir(), reason="../shared/data/real-cables/mbest is absent")
def test_real_photographs_oracle_and_colour_are_never_wrong_here() -> None:
    photos = list(rev.iter_photos(MBEST, limit=3))  # S1 img0..img2: one cable each
    assert [p.name for p in photos] == ["S1/img0", "S1/img1", "S1/img2"]
    rows = [r for p in photos for r in rev.run_photo(p, rev.oracle_all_cables, hint=True)]
    assert rev.tally(rows)["right"] == 3, rows
    rows = [r for p in photos for r in rev.run_photo(p, rev.colour_segmenter(), hint=True)]
    t = rev.tally(rows)
    assert t["usable but wrong"] == 0 and t["right"] >= 1, rows
    assert all(r["message"] for r in rows if r["outcome"] == "refused")


def test_perf_real_cli_on_a_generated_data_set(tmp_path: Path, capsys) -> None:
    import cv2

    from shapeservo.cli import main

    for k in range(2):
        c = synth.make_case(np.random.default_rng(10 + k), "smooth", 9.0)
        rgb, mask = synth.rgb_scene(c.centreline, 9.0, (40, 160, 60), k)
        (tmp_path / "S1" / "images").mkdir(parents=True, exist_ok=True)
        (tmp_path / "S1" / "labels").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(tmp_path / "S1" / "images" / f"img{k}.jpg"), rgb[..., ::-1])
        cv2.imwrite(str(tmp_path / "S1" / "labels" / f"img{k}.png"), mask.astype(np.uint8))
    js = tmp_path / "r.json"
    assert main(["perf", "perception", "--real", str(tmp_path), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "colour, with hint" in out and "oracle, with hint" in out and "ms" in out
    import json

    runs = json.loads(js.read_text())["runs"]
    assert runs["oracle, with hint"]["counts"]["right"] == 2
    assert runs["colour, with hint"]["counts"]["usable but wrong"] == 0
    with pytest.raises(SystemExit) as exc:  # refused by the parser, before any work
        main(["perf", "perception", "--real", str(tmp_path / "none")])
    assert exc.value.code == 2


def _data_set(root: Path, n: int) -> None:
    import cv2

    (root / "S1" / "images").mkdir(parents=True, exist_ok=True)
    (root / "S1" / "labels").mkdir(parents=True, exist_ok=True)
    for k in range(n):
        c = synth.make_case(np.random.default_rng(10 + k), "smooth", 9.0)
        rgb, mask = synth.rgb_scene(c.centreline, 9.0, (40, 160, 60), k)
        cv2.imwrite(str(root / "S1" / "images" / f"img{k}.jpg"), rgb[..., ::-1])
        cv2.imwrite(str(root / "S1" / "labels" / f"img{k}.png"), mask.astype(np.uint8))


def test_every_and_limit_decode_only_the_photographs_taken(tmp_path: Path, monkeypatch) -> None:
    import cv2

    _data_set(tmp_path, 7)
    read = []
    real_imread = cv2.imread
    monkeypatch.setattr(rev.cv2, "imread", lambda p, *a: read.append(p) or real_imread(p, *a))
    photos = list(rev.iter_photos(tmp_path, limit=2, every=3))
    assert [p.name for p in photos] == ["S1/img0", "S1/img3"]
    assert len(read) == 4  # two photographs and their labels, nothing else decoded


def test_a_cables_truth_is_computed_once_per_photograph(monkeypatch) -> None:
    labels, _, _ = _two_cables()
    rgb = np.zeros((*labels.shape, 3), np.uint8)
    photo = rev.Photo("x", rgb, labels)
    calls = []
    real = rev.truth_of
    monkeypatch.setattr(rev, "truth_of", lambda lab, k: calls.append(k) or real(lab, k))
    for hint in (True, False, True):
        rows = rev.run_photo(photo, rev.oracle_all_cables, hint=hint)
        assert [r["outcome"] for r in rows] == (
            ["right", "right"] if hint else rows and [r["outcome"] for r in rows]
        )
    assert sorted(calls) == [1, 2]


def test_learned_with_the_calibrated_colour(tmp_path: Path) -> None:
    from shapeservo.perception.config import PerceptionConfig

    _data_set(tmp_path, 1)
    photo = next(rev.iter_photos(tmp_path))
    make = rev.colour_segmenter(learned=True)
    cfg = make(photo, 1, photo.box(1))
    assert isinstance(cfg, PerceptionConfig) and cfg.segmenter == "learned"
    assert cfg.lower is not None and cfg.make_tracker().pick_colour is not None
    rows = rev.run_photo(photo, make, hint=True)
    assert rows[0]["outcome"] == "right", rows
    # a calibration that refuses leaves the learned segmenter alone, as for the user
    grey = replace(photo, rgb=np.full_like(photo.rgb, 128))
    cfg = make(grey, 1, photo.box(1))
    assert cfg.segmenter == "learned" and cfg.lower is None
    with pytest.raises(ConfigError):
        rev.colour_segmenter()(grey, 1, photo.box(1))
