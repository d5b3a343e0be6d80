"""Frame-to-frame centreline tracking: orientation kept, flips and jumps rejected."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError, ShapeError
from shapeservo.perception.centreline import (
    DEFAULT_CONFIG,
    ExtractorConfig,
    _as_points,
    extract_centreline,
)
from shapeservo.perception.colour_path import check_colours, colour_fraction
from shapeservo.perception.multi import extract_centrelines, loose_beyond, pick_cable
from shapeservo.perception.segment import HSVSegmenter, Segmenter, segment_region
from shapeservo.perception.types import CentrelineResult, Status, doubted, empty_result
from shapeservo.roi import clip_roi


def _arclen(p: NDArray) -> NDArray:
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))))


def slide_along(points: NDArray, previous: NDArray) -> float:
    """Median shift (px) of ``points`` along ``previous`` (signed, + towards its far end).

    Each point is projected onto the previous polyline; the shift is the median of the
    projected arc position minus the previous point's own arc position. A value of several
    point spacings means the indices jumped along the cable.
    """
    s_prev = _arclen(previous)
    a, b = previous[:-1], previous[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    q = np.asarray(points, np.float64)
    t = np.clip(np.einsum("nij,ij->ni", q[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    dist = np.hypot(*np.moveaxis(q[:, None, :] - foot, -1, 0))
    # nearest foot within a window around the expected index (crossings make it ambiguous)
    i = np.arange(len(q))
    expect = i * (len(a) / max(len(q) - 1, 1))
    k = np.argmin(dist + 0.05 * np.abs(np.arange(len(a))[None] - expect[:, None]), axis=1)
    shifts = s_prev[k] + t[i, k] * np.sqrt(dd[k]) - s_prev[np.minimum(i, len(s_prev) - 1)]
    return float(np.median(shifts))


class CentrelineTracker:
    """Extract the centreline frame after frame, consistently.

    Each :meth:`update` passes the previous good result to :func:`extract_centreline` (which
    keeps the orientation and breaks near-ties at crossings), then checks the new result
    against it:

    * flip: the reversed order fits the previous points better than the given order;
    * jump: the points slid along the cable by more than ``max_slide_px``;
    * motion: the mean displacement exceeds ``max_motion_px``;
    * length: the path is shorter than ``min_length_fraction`` of the previous one (a
      fragment of the cable, e.g. the rest hidden or out of the segmentation).

    Any of these turns an ``OK`` result into ``LOW_CONFIDENCE`` (the message says which);
    the last good result is kept as reference until ``max_misses`` bad frames in a row,
    after which the tracker re-acquires from scratch.

    Parameters
    ----------
    n_points : int
        Points per centreline.
    segmenter : Segmenter or None
        Turns RGB frames into masks (default: :class:`HSVSegmenter` for the orange cable).
        Frames that are already masks (2-D) skip it.
    start_hint : (2,) array_like or None
        Pixel of the gripper end; can be updated per frame in :meth:`update`.
    max_slide_px, max_motion_px : float
        Jump and motion thresholds, px.
    max_misses : int
        Bad frames in a row before the reference is dropped.
    min_length_fraction : float
        In [0, 1]; see the length check above (0: off).
    several_cables : bool
        When the frame is not one clean cable (``SEVERAL_OBJECTS`` or ``LOW_CONFIDENCE``),
        separate every cable in it (:func:`~shapeservo.perception.multi.extract_centrelines`)
        and follow the manipulated one: nearest the previous frame, else with an end at the
        gripper-end hint (:func:`~shapeservo.perception.multi.pick_cable`). Needs a hint or a
        previous frame.
    roi_margin_px : float
        With a reference, only the previous centreline's bounding box grown by this margin
        plus two cable widths is segmented and searched (a pixelwise segmenter sees only
        that region, see :func:`~shapeservo.perception.segment.segment_region`); the whole
        frame is used when the cable touches the region's border or the result there is not
        ``OK``/``GAP``. 0: always the whole frame.
    config : ExtractorConfig
        Passed to :func:`extract_centreline`.
    hint_locates : bool
        Whether the start hint says where the cable is (``True``: a first frame with no
        cable end within ``config.max_hint_px`` of it is ``low_confidence``), or only which
        end is the gripper's (``False``: the closed loop's hint is the gripper end of the
        *target* shape, which may lie far from where the gripper is now).
    colour_check : bool or None
        On RGB frames without a previous result (acquiring the cable), make a usable
        result ``low_confidence`` when the image's colours
        along it say it ran onto another object at an end, or that the cable goes on past
        an end (:func:`~shapeservo.perception.colour_path.check_colours`). ``None``: on for
        a segmenter that marks every cable whatever its colour (``all_cables = True``, as
        :class:`~shapeservo.perception.LearnedSegmenter`), off for a colour range. With such
        a segmenter the first frame's path is also refused when the mask goes on past an
        end in loose pieces (:func:`~shapeservo.perception.multi.loose_beyond`: a thin cable
        the network broke up).
    pick_colour : callable or None
        A pixelwise segmenter of the calibrated cable's colour range (``[perception]``
        ``lower``/``upper`` with ``segmenter = "learned"``): on RGB frames, only a cable of
        mostly that colour is picked among several
        (:func:`~shapeservo.perception.multi.pick_cable`), also without a hint, and a usable
        result of which less than ``min_colour_fraction`` is of that colour is
        ``low_confidence``.
    min_colour_fraction : float
        In (0, 1]; see ``pick_colour``.
    acquire_confidence : float
        In [0, 1]. Acquiring the cable (no previous result), an ``ok`` path of lower
        confidence is ``low_confidence``: an end hidden in a crossing (0.6: the end lies on
        another stretch of cable, so where the cable stops is known to about a width only)
        or a crossing paired with a small margin. (A ``gap`` path's confidence holds the
        bridged fraction too, which ``max_bridge_widths`` judges: an occluder across the
        cable is no doubt about it.) The same limit applies to the cable picked among
        several (:func:`~shapeservo.perception.multi.pick_cable`). Once the cable is
        tracked, the previous frame's checks take over. 0: off.
    """

    def __init__(
        self,
        n_points: int = 32,
        segmenter: Segmenter | None = None,
        start_hint: ArrayLike | None = None,
        max_slide_px: float = 25.0,
        max_motion_px: float = 60.0,
        max_misses: int = 5,
        config: ExtractorConfig = DEFAULT_CONFIG,
        min_length_fraction: float = 0.5,
        roi_margin_px: float = 30.0,
        several_cables: bool = True,
        hint_locates: bool = True,
        colour_check: bool | None = None,
        pick_colour: Segmenter | None = None,
        min_colour_fraction: float = 0.6,
        acquire_confidence: float = 0.7,
    ) -> None:
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 2:
            raise ConfigError(f"n_points must be an integer >= 2, got {n_points!r}")
        for name, v in (("max_slide_px", max_slide_px), ("max_motion_px", max_motion_px)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
        if not isinstance(max_misses, int) or max_misses < 1:
            raise ConfigError(f"max_misses must be an integer >= 1, got {max_misses!r}")
        if not (isinstance(min_length_fraction, int | float) and 0 <= min_length_fraction <= 1):
            raise ConfigError(f"min_length_fraction must be in [0, 1], got {min_length_fraction!r}")
        if not (isinstance(roi_margin_px, int | float) and 0 <= roi_margin_px < math.inf):
            raise ConfigError(f"roi_margin_px must be a finite number >= 0, got {roi_margin_px!r}")
        if segmenter is not None and not callable(segmenter):
            raise ConfigError(f"segmenter must be callable rgb -> mask, got {segmenter!r}")
        if pick_colour is not None and not getattr(pick_colour, "pixelwise", False):
            raise ConfigError(
                f"pick_colour must be a pixelwise colour segmenter (HSVSegmenter, "
                f"LabSegmenter), got {pick_colour!r}"
            )
        f = min_colour_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 < f <= 1:
            raise ConfigError(f"min_colour_fraction must be in (0, 1], got {f!r}")
        a = acquire_confidence
        if isinstance(a, bool) or not isinstance(a, int | float) or not 0 <= a <= 1:
            raise ConfigError(f"acquire_confidence must be in [0, 1], got {a!r}")
        if colour_check is not None and not isinstance(colour_check, bool):
            raise ConfigError(f"colour_check must be true, false or None, got {colour_check!r}")
        self.n_points = n_points
        # raw threshold: the extractor removes specks and fills holes itself
        self.segmenter: Segmenter = (
            segmenter if segmenter is not None else HSVSegmenter(min_blob_px=0, max_hole_px=0)
        )
        self.start_hint = _as_points(start_hint, "start_hint")
        self.max_slide_px = float(max_slide_px)
        self.max_motion_px = float(max_motion_px)
        self.max_misses = max_misses
        self.min_length_fraction = float(min_length_fraction)
        self.roi_margin_px = float(roi_margin_px)
        self.several_cables = bool(several_cables)
        self.config = config
        self.colour_check = (
            bool(getattr(self.segmenter, "all_cables", False))
            if colour_check is None
            else colour_check
        )
        self.pick_colour = pick_colour
        self._all_cables = bool(getattr(self.segmenter, "all_cables", False))
        self.min_colour_fraction = float(min_colour_fraction)
        self.acquire_confidence = float(acquire_confidence)
        # once the cable was found, the hint only orients a re-acquisition (the gripper end
        # has moved since the hint was given)
        # a piece dropped near an end (``max_dropped_widths``) means a lost stretch of the
        # cable in a mask of every cable; in a colour range's mask the cable's pieces beyond
        # a crossing (another cable on top) are the rule, and the path up to it is the cable
        self._whole = config if self._all_cables else replace(config, max_dropped_widths=0.0)
        self._orient_only = replace(self._whole, max_hint_px=1e9, max_hint_widths=0.0)
        self.hint_locates = bool(hint_locates)
        self._acquired = not self.hint_locates
        self.last_good: CentrelineResult | None = None
        self.last: CentrelineResult | None = None
        self.misses = 0

    def reset(self) -> None:
        """Forget the reference (the next frame is acquired from scratch)."""
        self.last_good = None
        self.last = None
        self.misses = 0

    def update(
        self,
        frame: NDArray,
        start_hint: ArrayLike | None = None,
        valid: tuple[int, int, int, int] | None = None,
    ) -> CentrelineResult:
        """Process one frame: an (H, W, 3) uint8 RGB image or an (H, W) bool/uint8 mask.

        ``start_hint`` (px) overrides the tracker's hint for this frame and is kept.
        ``valid = (x0, y0, x1, y1)`` says that the frame holds real pixels only there (a
        region-of-interest render, black elsewhere): where the whole frame would be needed,
        only that region is searched, and a cable that leaves it gives ``bad_input``.
        """
        if not isinstance(frame, np.ndarray):
            raise ShapeError(f"frame must be a numpy array, got {type(frame).__name__}")
        if start_hint is not None:
            self.start_hint = _as_points(start_hint, "start_hint")
            self._acquired = not self.hint_locates
        if frame.ndim not in (2, 3):
            raise ShapeError(f"frame must be (H, W, 3) RGB or (H, W) mask, got shape {frame.shape}")
        prev = self.last_good.points if self.last_good is not None else None
        t0 = time.perf_counter()
        try:
            res = None
            box = self.roi(frame.shape[:2]) if prev is not None else None
            if box is not None:
                res = self._extract_roi(frame, box, prev)
            part = None if valid is None else clip_roi(valid, frame.shape[1], frame.shape[0])
            if res is None and part is not None and prev is not None:
                res = self._extract_roi(frame, part, prev)
                if res is None:
                    res = empty_result(
                        self.n_points,
                        Status.BAD_INPUT,
                        "the cable leaves the rendered region of interest (the next frame is "
                        "looked at whole)",
                    )
            if res is None:
                mask = self.segmenter(frame) if frame.ndim == 3 else frame
                cfg = self._orient_only if self._acquired else self._whole
                res = extract_centreline(mask, self.n_points, self.start_hint, prev, cfg)
                colour = self.pick_colour if frame.ndim == 3 else None
                cables = None
                if (
                    self.several_cables
                    and res.status in (Status.SEVERAL_OBJECTS, Status.LOW_CONFIDENCE)
                    and (prev is not None or self.start_hint is not None or colour is not None)
                ):
                    cables = extract_centrelines(mask, self.n_points, self.config)
                    picked = pick_cable(
                        cables,
                        self.start_hint,
                        prev,
                        self.max_motion_px,
                        hint_widths=0.0 if self._acquired else self.config.max_hint_widths,
                        bridge=self._all_cables,
                        image=frame if colour is not None else None,
                        colour=colour,
                        min_colour_fraction=self.min_colour_fraction,
                        acquire_confidence=self.acquire_confidence,
                    )
                    if picked is not None and picked.status in (Status.OK, Status.GAP):
                        res = picked
                if (
                    prev is None
                    and res.status is Status.OK
                    and res.confidence < self.acquire_confidence
                ):
                    res = doubted(
                        res,
                        f"confidence {res.confidence:.2f} < acquire_confidence "
                        f"{self.acquire_confidence:g} on a first frame (an end hidden in a "
                        "crossing is placed to about a width only, a crossing paired with a "
                        f"small margin may turn onto another strand); {res.message}",
                        self.config.min_confidence,
                    )
                if self._all_cables and prev is None and res.status in (Status.OK, Status.GAP):
                    # acquiring from a mask of every cable (where a thin one comes in
                    # pieces): the mask must not go on past the path in loose pieces
                    others = [c.points for c in cables.cables] if cables is not None else []
                    why = loose_beyond(mask, res.points, res.width_px, others)
                    if why is not None:
                        res = doubted(res, f"{why}; {res.message}", self.config.min_confidence)
            if frame.ndim == 3:
                res = self._colour_checks(frame, res, acquiring=prev is None)
        except Exception as exc:  # a bad frame holds the arm, never crashes
            res = empty_result(
                self.n_points,
                Status.BAD_INPUT,
                f"perception failed on this frame ({type(exc).__name__}: {exc})",
            )
        res = replace(res, time_ms=(time.perf_counter() - t0) * 1e3)
        if res.has_points and prev is not None:
            res = self._check(res, prev, self.last_good.length_px)
        self.last = res
        if res.status in (Status.OK, Status.GAP):
            self.last_good = res
            self.misses = 0
            self._acquired = True
        else:
            self.misses += 1
            if self.misses >= self.max_misses:
                self.last_good = None
        return res

    def _colour_checks(
        self, rgb: NDArray, res: CentrelineResult, acquiring: bool
    ) -> CentrelineResult:
        """The image's colours against a usable result (see ``colour_check``, on acquiring
        only: later frames have the previous one's checks; ``pick_colour``)."""
        if res.status not in (Status.OK, Status.GAP):
            return res
        if self.colour_check and acquiring:
            res = check_colours(rgb, res, min_confidence=self.config.min_confidence)
        if self.pick_colour is not None and res.status in (Status.OK, Status.GAP):
            f = colour_fraction(rgb, res.points, res.width_px, self.pick_colour)
            if f < self.min_colour_fraction:
                res = doubted(
                    res,
                    f"only {f:.0%} of the path is of the calibrated colour (< "
                    f"min_colour_fraction {self.min_colour_fraction:g}): another cable?; "
                    + res.message,
                    self.config.min_confidence,
                )
        return res

    def roi(self, shape: tuple[int, int]) -> tuple[int, int, int, int] | None:
        """The region of interest ``(x0, y0, x1, y1)`` (px) of the next frame of ``shape =
        (H, W)`` around the reference, or ``None`` (the whole frame)."""
        if self.roi_margin_px <= 0 or self.last_good is None:
            return None
        p = self.last_good.points
        w = self.last_good.width_px
        m = self.roi_margin_px + 2.0 * (w if math.isfinite(w) else 10.0)
        h, wd = shape
        x0, y0 = max(0, int(p[:, 0].min() - m)), max(0, int(p[:, 1].min() - m))
        x1, y1 = min(wd, int(p[:, 0].max() + m) + 1), min(h, int(p[:, 1].max() + m) + 1)
        if (x1 - x0) * (y1 - y0) > 0.6 * h * wd or x1 - x0 < 8 or y1 - y0 < 8:
            return None
        return x0, y0, x1, y1

    def _extract_roi(
        self, frame: NDArray, box: tuple[int, int, int, int], prev: NDArray
    ) -> CentrelineResult | None:
        """The result within ``box`` in frame pixels, or None when the whole frame is needed."""
        x0, y0, x1, y1 = box
        if frame.ndim == 3:
            mask = np.asarray(segment_region(self.segmenter, frame, box))
        else:
            mask = frame[y0:y1, x0:x1]
        h, w = frame.shape[:2]
        # something leaves the region: the cable may continue outside (or another cable
        # crosses the region)
        touches = (
            (y0 > 0 and mask[0].any())
            or (y1 < h and mask[-1].any())
            or (x0 > 0 and mask[:, 0].any())
            or (x1 < w and mask[:, -1].any())
        )
        if not touches:
            res = extract_centreline(
                mask, self.n_points, self.start_hint, prev, self.config, offset=(x0, y0)
            )
            if res.status in (Status.OK, Status.GAP) or not self.several_cables:
                return res if res.status in (Status.OK, Status.GAP) else None
        elif not self.several_cables:
            return None
        # several cables in the region: follow the previous one if it lies wholly inside
        cables = extract_centrelines(mask, self.n_points, self.config, offset=(x0, y0))
        picked = pick_cable(cables, None, prev, self.max_motion_px)
        if picked is None or picked.status is not Status.OK:
            return None
        ends = picked.points[[0, -1]]
        m = 2.0 + (picked.width_px if math.isfinite(picked.width_px) else 4.0)
        inner = (
            (ends[:, 0] >= x0 + m if x0 > 0 else True)
            & (ends[:, 0] <= x1 - 1 - m if x1 < w else True)
            & (ends[:, 1] >= y0 + m if y0 > 0 else True)
            & (ends[:, 1] <= y1 - 1 - m if y1 < h else True)
        )
        return picked if bool(np.all(inner)) else None

    def _check(self, res: CentrelineResult, prev: NDArray, prev_len: float) -> CentrelineResult:
        pts = res.points
        d_f = float(np.mean(np.hypot(*(pts - prev).T)))
        d_r = float(np.mean(np.hypot(*(pts[::-1] - prev).T)))
        problems = []
        if d_r < 0.8 * d_f:
            problems.append(f"index flip (reversed fits {d_r:.1f} px vs {d_f:.1f} px)")
        if d_f > self.max_motion_px:
            problems.append(f"moved {d_f:.0f} px (> {self.max_motion_px:g})")
        slide = slide_along(pts, prev)
        if abs(slide) > self.max_slide_px:
            problems.append(f"slid {slide:+.0f} px along the cable (> {self.max_slide_px:g})")
        if res.length_px < self.min_length_fraction * prev_len:
            problems.append(
                f"length {res.length_px:.0f} px < {self.min_length_fraction:g} x the previous "
                f"{prev_len:.0f} px"
            )
        if not problems:
            return res
        msg = "; ".join(problems) + ("" if res.message == "ok" else "; " + res.message)
        return replace(
            res, status=Status.LOW_CONFIDENCE, confidence=min(res.confidence, 0.3), message=msg
        )
