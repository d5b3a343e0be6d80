"""Real photographs with per-cable labels, run through the user's path and scored.

The user's path, for every labelled cable of a photograph:

1. **calibrate** on a 60 px box drawn on one stretch of the cable (or on the point at its
   centre, ``--point``), as ``shapeservo perception calibrate`` does;
2. **perceive** the whole photograph with the learned colour range (or another segmenter),
   as the first frame of ``shapeservo track``: a fresh
   :class:`~shapeservo.perception.CentrelineTracker`, with the gripper-end hint at one end
   of the cable or without it;
3. **score** the result against the cable's label mask.

Outcomes (the controller acts only on ``ok`` and ``gap``, so only those can be wrong):

* **right**: usable, the path's points lie on the cable (RMS distance to its mask
  <= ``max(3, w / 4)`` px, ``w`` its width) and it covers >= 80 % of the cable's skeleton;
* **near miss**: usable and on the cable (RMS <= ``w`` px) but covering 50-80 % of it, or a
  little off it (RMS <= ``w``, coverage >= 50 %);
* **usable but wrong**: usable and anything else (another cable, background, a short
  piece of the right one);
* **refused**: the calibration refused, or the status is not usable (``low_confidence``,
  ``several_objects``, ``bad_input``, ``no_object``).

The data set layout is mBEST's (``S*/images/imgK.jpg`` with ``S*/labels/imgK.png``, label
``k`` = cable ``k``, 0 = background): the photographs are read where they lie and never
copied. This module decides nothing about the data's licence: it only reads files.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.perception import _core
from shapeservo.perception.types import CentrelineResult, Status

__all__ = [
    "OUTCOMES",
    "CableTruth",
    "Photo",
    "box_on_cable",
    "classify",
    "iter_photos",
    "score_path",
    "truth_of",
]

OUTCOMES = ("right", "near miss", "usable but wrong", "refused")
USABLE = (Status.OK, Status.GAP)


@dataclass(frozen=True)
class Photo:
    """One labelled photograph: ``rgb`` (H, W, 3) uint8 and ``labels`` (H, W) uint8.

    Each cable's truth, box and hint are computed once (:meth:`truth`, :meth:`box`,
    :meth:`hint`) and kept for every run over the photograph.
    """

    name: str
    rgb: NDArray[np.uint8]
    labels: NDArray[np.uint8]
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def cables(self) -> list[int]:
        """The label values of the cables in the photograph."""
        return [int(k) for k in np.unique(self.labels) if k > 0]

    def truth(self, k: int) -> CableTruth:
        """Cable ``k``'s truth (:func:`truth_of`), computed once."""
        key = ("truth", k)
        if key not in self._cache:
            self._cache[key] = truth_of(self.labels, k)
        return self._cache[key]

    def box(self, k: int) -> tuple[int, int, int, int] | None:
        """The calibration box on cable ``k`` (:func:`box_on_cable`), computed once."""
        key = ("box", k)
        if key not in self._cache:
            self._cache[key] = box_on_cable(self.labels, k, truth=self.truth(k))
        return self._cache[key]

    def hint(self, k: int) -> NDArray[np.float64]:
        """The gripper-end hint of cable ``k`` (:func:`hint_for`; it needs a box), computed
        once."""
        key = ("hint", k)
        if key not in self._cache:
            box = self.box(k)
            if box is None:
                raise ConfigError(f"{self.name}: cable {k} has no box, hence no hint")
            self._cache[key] = hint_for(self.truth(k), box)
        return self._cache[key]


def iter_photos(root: str | Path, limit: int | None = None, every: int = 1) -> Iterator[Photo]:
    """The photographs under ``root`` in mBEST's layout, in set and image order: every
    ``every``-th one, at most ``limit`` (only those are read and decoded).

    Raises
    ------
    ConfigError
        ``root`` holds no ``*/images/*.jpg`` with a matching ``*/labels/*.png``.
    """
    root = Path(root)
    pairs = []
    for img in sorted(root.glob("*/images/*.jpg")):
        lab = img.parent.parent / "labels" / (img.stem + ".png")
        if lab.is_file():
            num = re.findall(r"\d+", img.stem)
            pairs.append(((img.parent.parent.name, int(num[-1]) if num else 0), img, lab))
    if not pairs:
        raise ConfigError(
            f"{root} holds no photographs with labels (expected SET/images/NAME.jpg and "
            "SET/labels/NAME.png, as in mBEST's data set)"
        )
    pairs.sort(key=lambda p: p[0])
    for n, (key, img, lab) in enumerate(pairs[:: max(1, int(every))]):
        if limit is not None and n >= limit:
            return
        bgr = cv2.imread(str(img), cv2.IMREAD_COLOR)  # applies the EXIF orientation
        labels = cv2.imread(str(lab), cv2.IMREAD_UNCHANGED)
        if bgr is None or labels is None or bgr.shape[:2] != labels.shape[:2]:
            raise ConfigError(f"cannot read {img} with its labels {lab} (or sizes differ)")
        yield Photo(f"{key[0]}/{img.stem}", np.ascontiguousarray(bgr[..., ::-1]), labels)


@dataclass(frozen=True)
class CableTruth:
    """What the label mask of one cable says: mask, skeleton pixels (x, y), width (px)."""

    mask: NDArray[np.bool_]
    skeleton: NDArray[np.float64]
    width: float
    ends: NDArray[np.float64]  # skeleton end points (x, y), possibly none (a closed loop)


def truth_of(labels: NDArray, k: int) -> CableTruth:
    """The truth of cable ``k`` in a label map (skeleton by the project's own thinning)."""
    mask = labels == k
    img = np.pad(mask.astype(np.uint8), 1)
    img = cv2.medianBlur(img, 3) | 0  # ragged label edges would grow spurs
    _core.thin(img)
    ys, xs = np.nonzero(img[1:-1, 1:-1])
    sk = np.column_stack([xs, ys]).astype(np.float64)
    width = float(mask.sum()) / max(len(sk), 1)
    nb = cv2.filter2D(img, -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT)
    ey, ex = np.nonzero((img == 1) & (nb == 2))  # a pixel and one neighbour
    ends = np.column_stack([ex - 1, ey - 1]).astype(np.float64)
    return CableTruth(mask, sk, width, ends)


def box_on_cable(
    labels: NDArray, k: int, size: int = 60, *, truth: CableTruth | None = None
) -> tuple[int, int, int, int] | None:
    """A ``size`` px box ``(x, y, w, h)`` centred on cable ``k``'s skeleton, as a user would
    draw it: inside the photograph, on a stretch with no other cable in it, as far from the
    other cables as possible. None when no such stretch exists. ``truth``: cable ``k``'s
    :func:`truth_of`, when already known."""
    h, w = labels.shape
    t = truth if truth is not None else truth_of(labels, k)
    half = size // 2
    sk = t.skeleton.astype(np.int64)
    inside = (sk[:, 0] >= half) & (sk[:, 0] < w - half) & (sk[:, 1] >= half) & (sk[:, 1] < h - half)
    sk = sk[inside]
    if not len(sk):
        return None
    others = ((labels > 0) & (labels != k)).astype(np.uint8)
    own = t.mask.astype(np.uint8)
    # distance to the nearest other cable (far when there is none), and the cable's own
    # share of the box (a box on a loop holds much of it: keep to plain stretches)
    d_other = cv2.distanceTransform(1 - others, cv2.DIST_L2, 3) if others.any() else None
    own_box = cv2.boxFilter(own.astype(np.float32), -1, (size, size), normalize=True)
    score = -own_box[sk[:, 1], sk[:, 0]]
    if d_other is not None:
        far = d_other[sk[:, 1], sk[:, 0]]
        score = np.where(far > half * math.sqrt(2), score, score - 10.0 + far / (10 * size))
    i = int(np.argmax(score))
    cx, cy = int(sk[i, 0]), int(sk[i, 1])
    return cx - half, cy - half, size, size


def hint_for(t: CableTruth, box: tuple[int, int, int, int]) -> NDArray[np.float64]:
    """The gripper-end hint: the end of the cable farthest from the box.

    The ends are those of the project's path through the cable's own label mask (pieces
    cut by crossings chained whatever the gap), else the skeleton's ends, else its pixels.
    """
    from shapeservo.perception.centreline import ExtractorConfig, extract_centreline

    c = np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
    loose = ExtractorConfig(max_gap_px=1e4, max_gap_bend_rad=3.2, max_components=12)
    r = extract_centreline(t.mask, 16, config=loose)
    if r.has_points:
        pts = np.asarray(r.points)[[0, -1]]
    else:
        pts = t.ends if len(t.ends) else t.skeleton
    return pts[int(np.argmax(np.hypot(*(pts - c).T)))].copy()


def score_path(points: NDArray, t: CableTruth) -> tuple[float, float]:
    """RMS distance (px) of the path's points to the cable's mask, and the fraction of the
    cable's skeleton within ``w / 2 + 3`` px of the path."""
    p = np.asarray(points, np.float64)
    h, w = t.mask.shape
    dist = cv2.distanceTransform((~t.mask).astype(np.uint8), cv2.DIST_L2, 3)
    xi = np.clip(np.round(p[:, 0]).astype(int), 0, w - 1)
    yi = np.clip(np.round(p[:, 1]).astype(int), 0, h - 1)
    off = (p[:, 0] < 0) | (p[:, 0] > w - 1) | (p[:, 1] < 0) | (p[:, 1] > h - 1)
    d = np.where(off, 1e3, dist[yi, xi])
    rms = float(np.sqrt(np.mean(d**2)))
    band = np.zeros((h, w), np.uint8)
    thick = max(3, round(t.width + 6))
    pts = np.round(p * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(band, [pts], False, 1, thickness=thick, shift=4)
    sk = t.skeleton.astype(np.int64)
    cov = float(band[sk[:, 1], sk[:, 0]].mean()) if len(sk) else 0.0
    return rms, cov


def classify(res: CentrelineResult | None, t: CableTruth) -> tuple[str, float, float]:
    """``(outcome, rms px, coverage)`` of a result for the true cable ``t`` (see the module)."""
    if res is None or res.status not in USABLE:
        return "refused", math.nan, math.nan
    rms, cov = score_path(res.points, t)
    if rms <= max(3.0, 0.25 * t.width) and cov >= 0.8:
        return "right", rms, cov
    if rms <= t.width and cov >= 0.5:
        return "near miss", rms, cov
    return "usable but wrong", rms, cov


# ----------------------------------------------------------------------------- the runs
Calibrator = Callable[[NDArray[np.uint8], tuple[int, int, int, int]], Any]


def run_photo(
    photo: Photo,
    make_segmenter: Callable[[Photo, int, tuple[int, int, int, int]], Any],
    *,
    hint: bool,
    n_points: int = 64,
) -> list[dict[str, Any]]:
    """Run the user's path on every cable of ``photo``; one row per cable.

    ``make_segmenter(photo, k, box)`` returns the segmenter to use for cable ``k`` (a
    callable rgb -> mask, a mask itself for an oracle, or a whole ``[perception]``
    :class:`~shapeservo.perception.config.PerceptionConfig`), or raises
    :class:`~shapeservo.errors.ConfigError` when the calibration refuses.
    """
    from shapeservo.perception.config import PerceptionConfig
    from shapeservo.perception.tracker import CentrelineTracker

    rows = []
    for k in photo.cables:
        t = photo.truth(k)
        box = photo.box(k)
        row: dict[str, Any] = {"photo": photo.name, "cable": k, "width_px": round(t.width, 1)}
        if box is None:
            rows.append({**row, "outcome": "no box", "status": "", "message": "no box fits"})
            continue
        try:
            seg = make_segmenter(photo, k, box)
        except ConfigError as exc:
            rows.append({**row, "outcome": "refused", "status": "calibration", "message": str(exc)})
            continue
        start = photo.hint(k) if hint else None
        ext = PerceptionConfig().extractor
        if isinstance(seg, PerceptionConfig):
            tr = seg.make_tracker(n_points, start)
            frame = photo.rgb
        elif isinstance(seg, np.ndarray):
            tr = CentrelineTracker(n_points, None, start, config=ext)
            frame = seg
        else:
            tr = CentrelineTracker(n_points, seg, start, config=ext)
            frame = photo.rgb
        t0 = time.perf_counter()
        res = tr.update(frame)
        ms = (time.perf_counter() - t0) * 1e3
        outcome, rms, cov = classify(res, t)
        rows.append(
            {
                **row,
                "outcome": outcome,
                "status": res.status.value,
                "confidence": round(res.confidence, 3),
                "rms_px": round(rms, 2),
                "coverage": round(cov, 3),
                "ms": round(ms, 2),
                "message": res.message,
            }
        )
    return rows


def colour_segmenter(
    point: bool = False, space: str = "auto", learned: bool = False
) -> Callable[..., Any]:
    """``make_segmenter`` for :func:`run_photo`: calibrate on the box (or its centre point).

    ``learned``: the learned segmenter's mask of every cable, the cable picked among them by
    the calibrated colour too (``[perception] segmenter = "learned"`` with the range); where
    the calibration refuses, the learned segmenter alone (what the user then has).
    """
    from shapeservo.perception.config import PerceptionConfig, learn_colour_range

    def make(photo: Photo, k: int, box: tuple[int, int, int, int]) -> Any:
        x, y, w, h = box
        try:
            if point:
                centre = (x + w // 2, y + h // 2)
                lower, upper, rep = learn_colour_range(photo.rgb, None, space, point=centre)
            else:
                lower, upper, rep = learn_colour_range(photo.rgb, box, space)
        except ConfigError:
            if learned:
                return PerceptionConfig(segmenter="learned")
            raise
        cfg = PerceptionConfig().with_colour(rep["space"], lower, upper)
        if learned:
            return replace(cfg, segmenter="learned")
        return cfg.make_segmenter()

    return make


def oracle_all_cables(photo: Photo, k: int, box: tuple[int, int, int, int]) -> NDArray:
    """``make_segmenter`` giving the perfect mask of all the cables (no identities)."""
    return photo.labels > 0


def tally(rows: list[dict[str, Any]]) -> dict[str, int]:
    """Count of each outcome (cables with no box left out)."""
    out = dict.fromkeys(OUTCOMES, 0)
    for r in rows:
        if r["outcome"] in out:
            out[r["outcome"]] += 1
    return out
